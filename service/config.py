"""Settings, from the environment, in one place. Every variable is documented in the README.

`Settings()` reads the IMOS_* environment (pydantic-settings; a field's variable is IMOS_ and its
name in capitals, except IMOS_SMPLX_MODEL); keyword arguments take precedence over it, so
`Settings(body_backend="smplx")` is that whatever the environment says. Whoever gets a Settings
uses it and does not read the environment again (`create_app(settings)`, `Engine(settings)`,
`load_body_model(settings=...)`); `settings.replace(**changes)` is a validated copy."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PACKAGE_DIR = Path(__file__).resolve().parent


def default_workers() -> int:
    """One generation worker per CPU core this process may use, at most 4."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover (not Linux)
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


def _home_cache(*parts: str) -> Path:
    return Path.home().joinpath(".cache", "imos", *parts)


class Settings(BaseSettings):
    # An empty variable counts as unset (its default), as `IMOS_SMPLX_MODEL=` always did.
    model_config = SettingsConfigDict(env_prefix="IMOS_", env_ignore_empty=True, frozen=True, extra="forbid",
                                      validate_by_name=True, validate_by_alias=True)

    # Where the Anny body model cache lives (built once on first start, ~50 MB kept).
    cache_dir: Path = Field(default_factory=_home_cache)
    # The model bundle the service serves.
    model_dir: Path = PACKAGE_DIR / "models" / "default"
    # Intra-op threads: 1 by default, since 2 OpenMP threads ran 10-20x slower on small VMs.
    torch_threads: int = 1
    ort_threads: int = 1
    # Optional SMPL-X model file (.npz); the service never needs it, Anny is the default body.
    smplx_model_path: Path | None = Field(None, validation_alias="IMOS_SMPLX_MODEL")
    body_backend: str = "anny"
    # Motion store: where generated motions are kept, and its bounds.
    store_dir: Path = Field(default_factory=lambda: _home_cache("motions"))
    store_max_items: int = 512
    store_max_age_s: float = 86400.0
    # Total bytes of stored motions; `disk` (default) or `memory` (per process, lost on restart).
    store_max_bytes: int = 256 * 2**20
    store_backend: str = "disk"
    # Uploaded objects (POST /v1/objects): their folder (shared by the server and its workers),
    # bounds, and the largest upload accepted (413 above).
    object_dir: Path = Field(default_factory=lambda: _home_cache("objects"))
    object_max_items: int = 256
    object_max_bytes: int = 2 * 2**30
    object_max_upload_bytes: int = 64 * 2**20
    # HTTP API limits and behaviour.
    max_body_bytes: int = 16384
    cache_max_age_s: int = 3600
    cors_origins: str = "*"
    # Load the model (and warm it) at start-up; readiness (/readyz) turns true after that.
    warmup: bool = True
    # Generation workers: `process` (default: each its own model, one intra-op thread) or `thread`
    # (in the server process; the GIL serialises their Python and numpy work).
    workers: int = Field(default_factory=default_workers)
    worker_mode: str = "process"
    # Admission, the output bound and connections (README "Serving under load").
    queue_size: int = Field(32, description="requests waiting for a worker beyond the busy ones; 503 + Retry-After "
                            "when full")
    deadline_s: float = Field(10.0, description="work that cannot start within this of arriving is not started: 503")
    max_output_frames: int = Field(1000, description="frames x samples of one response (422 above, before any work)")
    header_timeout_s: float = Field(5.0, description="complete request headers within this after connecting, or "
                                    "after the first byte of the next request on a keep-alive connection (408)")
    body_timeout_s: float = Field(10.0, description="the most time between two chunks of a request body (408)")
    keep_alive_s: float = Field(5.0, description="an idle keep-alive connection is closed after this")
    max_connections: int = Field(1024, description="connections at once (beyond: 503 from uvicorn)")
    # Free-text intents (service.intents): the shipped sentence encoder, and the least cosine
    # similarity to an intent's phrasings for a text to be taken as that intent (else 422).
    text_encoder_dir: Path = PACKAGE_DIR / "models" / "text_encoder"
    intent_min_similarity: float = 0.40

    @field_validator("warmup", mode="before")
    @classmethod
    def _warmup(cls, v: Any) -> Any:
        """IMOS_WARMUP: off only for 0, false or no (any case), as documented; anything else is on."""
        return v.strip().lower() not in ("0", "false", "no") if isinstance(v, str) else v

    @model_validator(mode="after")
    def _bounds(self) -> Settings:
        problems = [f"{name} = {value!r} must be {what}" for name, value, what in (
            ("IMOS_WORKERS", self.workers, ">= 1"), ("IMOS_QUEUE_SIZE", self.queue_size, ">= 0"),
            ("IMOS_DEADLINE_S", self.deadline_s, "> 0"), ("IMOS_MAX_OUTPUT_FRAMES", self.max_output_frames, ">= 1"),
            ("IMOS_HEADER_TIMEOUT_S", self.header_timeout_s, "> 0"), ("IMOS_BODY_TIMEOUT_S", self.body_timeout_s, "> 0"),
            ("IMOS_KEEP_ALIVE_S", self.keep_alive_s, "> 0"), ("IMOS_MAX_CONNECTIONS", self.max_connections, ">= 1"))
            if not _ok(value, what)]
        if self.worker_mode not in ("process", "thread"):
            problems.append(f"IMOS_WORKER_MODE = {self.worker_mode!r} must be process or thread")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def anny_cache_dir(self) -> Path:
        return self.cache_dir / "anny"

    def replace(self, **changes: Any) -> Settings:
        """A copy with `changes`, validated like the original (the environment is not read again)."""
        return type(self).model_validate({**self.model_dump(), **changes})


def _ok(value: float, what: str) -> bool:
    op, bound = what.split()
    return value > float(bound) if op == ">" else value >= float(bound)


def get_settings() -> Settings:
    return Settings()


def apply_thread_settings(settings: Settings | None = None) -> None:
    """Pin torch's intra-op threads (call once at process start)."""
    import torch

    settings = settings or get_settings()
    if torch.get_num_threads() != settings.torch_threads:
        torch.set_num_threads(settings.torch_threads)
