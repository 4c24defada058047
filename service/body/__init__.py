"""The body model: skeleton facts, shape, rotations, the public frame, FK and skinning, landmarks."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from service.body.model import BodyModel, RestBody
from service.config import Settings, get_settings


def load_body_model(backend: str | None = None, progress: bool = True, *,
                    settings: Settings | None = None) -> BodyModel:
    """The body model, loaded once per process for each (backend, model files): `backend` (anny |
    smplx), else `settings.body_backend`; the files from `settings` (IMOS_CACHE_DIR,
    IMOS_SMPLX_MODEL). Without `settings`, the environment's (get_settings())."""
    settings = settings or get_settings()
    backend = backend or settings.body_backend
    if backend == "smplx" and settings.smplx_model_path is None:
        raise RuntimeError("IMOS_BODY_BACKEND=smplx needs IMOS_SMPLX_MODEL (path to an SMPL-X .npz)")
    if backend not in ("anny", "smplx"):
        raise ValueError(f"unknown body backend {backend!r}; accepted: anny, smplx")
    files = settings.anny_cache_dir if backend == "anny" else settings.smplx_model_path
    return _load(backend, files, progress)


@lru_cache(maxsize=2)
def _load(backend: str, files: Path, progress: bool) -> BodyModel:
    if backend == "anny":
        from service.body.anny_backend import load_anny_body

        return load_anny_body(files, progress=progress)
    from service.body.smplx_backend import load_smplx_body

    return load_smplx_body(files)


__all__ = ["BodyModel", "RestBody", "load_body_model"]
