"""Settings, from the environment, in one place. Every variable is documented in the README."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _env(name: str, default: str) -> str:
    return os.environ.get(name, default)


@dataclass(frozen=True)
class Settings:
    # Where the Anny body model cache lives (built once on first start, ~50 MB kept).
    cache_dir: Path = field(
        default_factory=lambda: Path(_env("IMOS_CACHE_DIR", str(Path.home() / ".cache" / "imos")))
    )
    # The model bundle the service serves.
    model_dir: Path = field(
        default_factory=lambda: Path(_env("IMOS_MODEL_DIR", str(PACKAGE_DIR / "models" / "default")))
    )
    # Intra-op threads: 1 by default, since 2 OpenMP threads ran 10-20x slower on small VMs.
    torch_threads: int = field(default_factory=lambda: int(_env("IMOS_TORCH_THREADS", "1")))
    ort_threads: int = field(default_factory=lambda: int(_env("IMOS_ORT_THREADS", "1")))
    # Optional SMPL-X model file (.npz); the service never needs it, Anny is the default body.
    smplx_model_path: Path | None = field(
        default_factory=lambda: Path(p) if (p := os.environ.get("IMOS_SMPLX_MODEL")) else None
    )
    body_backend: str = field(default_factory=lambda: _env("IMOS_BODY_BACKEND", "anny"))
    # Motion store: where generated motions are kept, and its bounds.
    store_dir: Path = field(
        default_factory=lambda: Path(_env("IMOS_STORE_DIR", str(Path.home() / ".cache" / "imos" / "motions")))
    )
    store_max_items: int = field(default_factory=lambda: int(_env("IMOS_STORE_MAX_ITEMS", "512")))
    store_max_age_s: float = field(default_factory=lambda: float(_env("IMOS_STORE_MAX_AGE_S", "86400")))
    # Total bytes of stored motions; `disk` (default) or `memory` (per process, lost on restart).
    store_max_bytes: int = field(default_factory=lambda: int(_env("IMOS_STORE_MAX_BYTES", str(256 * 2**20))))
    store_backend: str = field(default_factory=lambda: _env("IMOS_STORE_BACKEND", "disk"))
    # Uploaded objects (POST /v1/objects): their folder (shared by the server and its workers),
    # bounds, and the largest upload accepted (413 above).
    object_dir: Path = field(
        default_factory=lambda: Path(_env("IMOS_OBJECT_DIR", str(Path.home() / ".cache" / "imos" / "objects")))
    )
    object_max_items: int = field(default_factory=lambda: int(_env("IMOS_OBJECT_MAX_ITEMS", "256")))
    object_max_bytes: int = field(default_factory=lambda: int(_env("IMOS_OBJECT_MAX_BYTES", str(2 * 2**30))))
    object_max_upload_bytes: int = field(default_factory=lambda: int(_env("IMOS_OBJECT_MAX_UPLOAD_BYTES",
                                                                          str(64 * 2**20))))
    # HTTP API limits and behaviour.
    max_body_bytes: int = field(default_factory=lambda: int(_env("IMOS_MAX_BODY_BYTES", "16384")))
    cache_max_age_s: int = field(default_factory=lambda: int(_env("IMOS_CACHE_MAX_AGE_S", "3600")))
    cors_origins: str = field(default_factory=lambda: _env("IMOS_CORS_ORIGINS", "*"))
    # Load the model (and warm it) at start-up; readiness (/readyz) turns true after that.
    warmup: bool = field(default_factory=lambda: _env("IMOS_WARMUP", "1").strip().lower() not in ("0", "false", "no"))
    # Generation workers: `process` (default: each its own model, one intra-op thread) or `thread`
    # (in the server process; the GIL serialises their Python and numpy work).
    workers: int = field(default_factory=lambda: int(_env("IMOS_WORKERS", str(default_workers()))))
    worker_mode: str = field(default_factory=lambda: _env("IMOS_WORKER_MODE", "process"))
    # Admission: requests waiting for a worker beyond the busy ones (503 + Retry-After when full),
    # and each request's deadline (work that cannot start before it is not started: 503).
    queue_size: int = field(default_factory=lambda: int(_env("IMOS_QUEUE_SIZE", "32")))
    deadline_s: float = field(default_factory=lambda: float(_env("IMOS_DEADLINE_S", "10")))
    # Output bound: frames x samples of one response (422 above, before any work).
    max_output_frames: int = field(default_factory=lambda: int(_env("IMOS_MAX_OUTPUT_FRAMES", "1000")))
    # Connections: complete request headers within this after connecting (or after the first byte
    # of a request), each body chunk within body_timeout_s, idle keep-alive closed after keep_alive_s.
    header_timeout_s: float = field(default_factory=lambda: float(_env("IMOS_HEADER_TIMEOUT_S", "5")))
    body_timeout_s: float = field(default_factory=lambda: float(_env("IMOS_BODY_TIMEOUT_S", "10")))
    keep_alive_s: float = field(default_factory=lambda: float(_env("IMOS_KEEP_ALIVE_S", "5")))
    max_connections: int = field(default_factory=lambda: int(_env("IMOS_MAX_CONNECTIONS", "1024")))
    # Free-text intents (service.intents): the shipped sentence encoder, and the least cosine
    # similarity to an intent's phrasings for a text to be taken as that intent (else 422).
    text_encoder_dir: Path = field(
        default_factory=lambda: Path(_env("IMOS_TEXT_ENCODER_DIR", str(PACKAGE_DIR / "models" / "text_encoder")))
    )
    intent_min_similarity: float = field(default_factory=lambda: float(_env("IMOS_INTENT_MIN_SIMILARITY", "0.40")))

    def __post_init__(self) -> None:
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

    @property
    def anny_cache_dir(self) -> Path:
        return self.cache_dir / "anny"


def default_workers() -> int:
    """One generation worker per CPU core this process may use, at most 4."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover (not Linux)
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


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
