"""Files the service writes that other processes read while it runs (stored motions and objects,
metrics snapshots): written whole or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and one rename. The
    temporary name never ends in the target's suffix: a reader that globs "*.prom", "*.json" or
    "*.npz" while a write is in flight must not see the half-written file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
