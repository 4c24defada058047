"""The body model: skeleton facts, shape, rotations, the public frame, FK and skinning, landmarks."""

from __future__ import annotations

from functools import lru_cache

from service.body.model import BodyModel, RestBody
from service.config import get_settings


@lru_cache(maxsize=2)
def load_body_model(backend: str | None = None, progress: bool = True) -> BodyModel:
    """The configured body model, loaded once per process (`IMOS_BODY_BACKEND`: anny | smplx)."""
    settings = get_settings()
    backend = backend or settings.body_backend
    if backend == "anny":
        from service.body.anny_backend import load_anny_body

        return load_anny_body(settings.anny_cache_dir, progress=progress)
    if backend == "smplx":
        from service.body.smplx_backend import load_smplx_body

        if settings.smplx_model_path is None:
            raise RuntimeError("IMOS_BODY_BACKEND=smplx needs IMOS_SMPLX_MODEL (path to an SMPL-X .npz)")
        return load_smplx_body(settings.smplx_model_path)
    raise ValueError(f"unknown body backend {backend!r}; accepted: anny, smplx")


__all__ = ["BodyModel", "RestBody", "load_body_model"]
