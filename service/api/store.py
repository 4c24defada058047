"""The motion store: generated motions kept for fetching by id, bounded in count, bytes and age.

Two kinds of entry per motion id:
  record   the normalised request, seed, model identity and generation timings (a few hundred
           bytes). Records outlive their motions (at most RECORDS_PER_ITEM x max_items are kept),
           so that a fetch of an evicted motion can regenerate it bit for bit.
  motion   the synthesised samples (arrays). Bounded by max_items, max_bytes (least recently
           fetched out first) and max_age_s (since it was stored).

Backends: `DiskStore` (the default, a local folder with its index in memory: O(1) writes, no
folder scans after it opens; writes are atomic renames), `MemoryStore` (per process), and
`SharedDirStore` (service/api/shared_store.py: one folder for many server processes, the Ray Serve
replicas). Each belongs to a server process; the generation workers never touch them.
"""

from __future__ import annotations

import io
import json
import os
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from service.files import atomic_write
from service.motion import Motion

RECORDS_PER_ITEM = 16
_ARRAYS = ("rotations", "root_translation", "object_translation", "object_rotation", "holding", "shape")


@dataclass
class StoredMotion:
    id: str
    spec: dict  # MotionSpec.model_dump()
    seed: int
    model: dict  # ModelInfo fields
    motions: list[Motion]
    timings_ms: dict[str, float] = field(default_factory=dict)
    keyframe_fps: float | None = None
    created: float = field(default_factory=time.time)

    def record(self) -> dict:
        return {"id": self.id, "spec": self.spec, "seed": self.seed, "model": self.model,
                "timings_ms": self.timings_ms, "keyframe_fps": self.keyframe_fps, "created": self.created,
                "samples": [{"fps": float(m.fps), "object_name": m.object_name, "flags": list(m.flags)}
                            for m in self.motions]}

    @property
    def nbytes(self) -> int:
        return sum(np.asarray(getattr(m, a)).nbytes for m in self.motions for a in _ARRAYS)


class MotionStore(Protocol):
    def get(self, motion_id: str) -> StoredMotion | None: ...
    def has_record(self, motion_id: str) -> bool: ...
    def get_record(self, motion_id: str) -> dict | None: ...
    def put(self, item: StoredMotion) -> None: ...
    def stats(self) -> dict: ...


def _motions_from(record: dict, arrays: dict[str, np.ndarray]) -> list[Motion]:
    out = []
    for i, s in enumerate(record["samples"]):
        a = {k: arrays[f"s{i}_{k}"] for k in _ARRAYS}
        out.append(Motion(fps=float(s["fps"]), object_name=s["object_name"], flags=list(s["flags"]), **a))
    return out


def _item_from(record: dict, motions: list[Motion]) -> StoredMotion:
    return StoredMotion(id=record["id"], spec=record["spec"], seed=int(record["seed"]), model=record["model"],
                        motions=motions, timings_ms=dict(record.get("timings_ms") or {}),
                        keyframe_fps=record.get("keyframe_fps"), created=float(record["created"]))


def motions_npz(item: StoredMotion) -> bytes:
    """The samples' arrays as one .npz file (what a motion file on disk holds)."""
    buf = io.BytesIO()
    np.savez(buf, **{f"s{i}_{k}": np.asarray(getattr(m, k)) for i, m in enumerate(item.motions) for k in _ARRAYS})
    return buf.getvalue()


def read_item(record: dict, npz_path: Path) -> StoredMotion | None:
    """The stored motion from its record and its .npz file; None when the file is gone or torn."""
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        return _item_from(record, _motions_from(record, arrays))
    except (FileNotFoundError, OSError, ValueError, KeyError):
        return None


# ---- memory ---------------------------------------------------------------------------------
class MemoryStore:
    """Per process; O(1) per write (the byte total is kept, the age is checked when read)."""

    def __init__(self, max_items: int = 512, max_bytes: int = 256 * 2**20, max_age_s: float = 86400.0) -> None:
        self.max_items, self.max_bytes, self.max_age_s = max_items, max_bytes, max_age_s
        self._items: OrderedDict[str, StoredMotion] = OrderedDict()
        self._records: OrderedDict[str, dict] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, motion_id: str) -> StoredMotion | None:
        with self._lock:
            item = self._items.get(motion_id)
            if item is None:
                return None
            if time.time() - item.created > self.max_age_s:
                self._drop_locked(motion_id)
                return None
            self._items.move_to_end(motion_id)
            return item

    def has_record(self, motion_id: str) -> bool:
        with self._lock:
            return motion_id in self._records

    def get_record(self, motion_id: str) -> dict | None:
        with self._lock:
            return self._records.get(motion_id)

    def put(self, item: StoredMotion) -> None:
        with self._lock:
            self._drop_locked(item.id)
            self._items[item.id] = item
            self._bytes += item.nbytes
            self._records.pop(item.id, None)
            self._records[item.id] = item.record()
            while self._items and (len(self._items) > self.max_items or self._bytes > self.max_bytes):
                self._drop_locked(next(iter(self._items)))
            while len(self._records) > RECORDS_PER_ITEM * max(self.max_items, 1):
                motion_id, _ = self._records.popitem(last=False)
                self._drop_locked(motion_id)

    def _drop_locked(self, motion_id: str) -> None:
        old = self._items.pop(motion_id, None)
        if old is not None:
            self._bytes -= old.nbytes

    def evict(self, motion_id: str) -> None:
        """Drop the motion (keep its record): the next fetch regenerates it."""
        with self._lock:
            self._drop_locked(motion_id)

    def stats(self) -> dict:
        with self._lock:
            return {"backend": "memory", "items": len(self._items), "records": len(self._records),
                    "bytes": self._bytes}


# ---- disk -----------------------------------------------------------------------------------
def _scan(folder: Path, suffix: str) -> list[tuple[float, int, str]]:
    """(mtime, size, id) of the entries of one folder; only when a store opens."""
    out = []
    with os.scandir(folder) as it:
        for e in it:
            if e.name.endswith(suffix) and not e.name.startswith("."):
                try:
                    st = e.stat()
                except FileNotFoundError:
                    continue
                out.append((st.st_mtime, st.st_size, e.name[: -len(suffix)]))
    return sorted(out)


class StoreFolder:
    """The on-disk layout both folder stores share (DiskStore here, SharedDirStore in
    service/api/shared_store.py, which can read each other's folders): `root/records/<id>.json`
    and `root/motions/<id>.npz`, and the store's bounds."""

    def __init__(self, root: Path, max_items: int = 512, max_bytes: int = 256 * 2**20,
                 max_age_s: float = 86400.0) -> None:
        self.root = Path(root)
        self.max_items, self.max_bytes, self.max_age_s = max_items, max_bytes, max_age_s
        self.records_dir, self.motions_dir = self.root / "records", self.root / "motions"
        self.records_dir.mkdir(parents=True, exist_ok=True)
        self.motions_dir.mkdir(parents=True, exist_ok=True)

    def _record_path(self, motion_id: str) -> Path:
        return self.records_dir / f"{motion_id}.json"

    def _motion_path(self, motion_id: str) -> Path:
        return self.motions_dir / f"{motion_id}.npz"


class DiskStore(StoreFolder):
    """`root/records/<id>.json` and `root/motions/<id>.npz`, with the index in memory.

    The folder is read once, when the store opens (oldest first); after that a write is two
    atomic file writes and O(1) index updates, and an eviction unlinks the files it drops: no
    write scans the folder. The index belongs to this process: give each server process its own
    IMOS_STORE_DIR (one server process with IMOS_WORKERS generation workers is the intended set-up).
    """

    def __init__(self, root: Path, max_items: int = 512, max_bytes: int = 256 * 2**20,
                 max_age_s: float = 86400.0) -> None:
        super().__init__(root, max_items, max_bytes, max_age_s)
        self._lock = threading.Lock()
        self._motions: OrderedDict[str, int] = OrderedDict()  # id -> file bytes, least recently used first
        self._records: OrderedDict[str, float] = OrderedDict()  # id -> created (time.time), oldest first
        self._bytes = 0
        self._open()

    def _open(self) -> None:
        for mtime, _, motion_id in _scan(self.records_dir, ".json"):
            self._records[motion_id] = mtime
        for _, size, motion_id in _scan(self.motions_dir, ".npz"):
            if motion_id in self._records:
                self._motions[motion_id] = size
                self._bytes += size
            else:
                self._motion_path(motion_id).unlink(missing_ok=True)
        with self._lock:
            self._prune_locked()

    def has_record(self, motion_id: str) -> bool:
        with self._lock:
            return motion_id in self._records

    def get_record(self, motion_id: str) -> dict | None:
        if not self.has_record(motion_id):
            return None
        try:
            return json.loads(self._record_path(motion_id).read_text())
        except (FileNotFoundError, ValueError, OSError):
            return None

    def get(self, motion_id: str) -> StoredMotion | None:
        with self._lock:
            if motion_id not in self._motions:
                return None
            if time.time() - self._records.get(motion_id, 0.0) > self.max_age_s:
                self._drop_motion_locked(motion_id)
                return None
            self._motions.move_to_end(motion_id)
        record = self.get_record(motion_id)
        if record is None:
            return None
        return read_item(record, self._motion_path(motion_id))

    def put(self, item: StoredMotion) -> None:
        data = motions_npz(item)
        atomic_write(self._motion_path(item.id), data)
        atomic_write(self._record_path(item.id), json.dumps(item.record()).encode())
        with self._lock:
            self._bytes -= self._motions.pop(item.id, 0)
            self._motions[item.id] = len(data)
            self._bytes += len(data)
            self._records.pop(item.id, None)
            self._records[item.id] = float(item.created)
            self._prune_locked()

    def evict(self, motion_id: str) -> None:
        """Drop the motion (keep its record): the next fetch regenerates it."""
        with self._lock:
            self._drop_motion_locked(motion_id)

    def _drop_motion_locked(self, motion_id: str) -> None:
        size = self._motions.pop(motion_id, None)
        if size is not None:
            self._bytes -= size
            self._motion_path(motion_id).unlink(missing_ok=True)

    def _prune_locked(self) -> None:
        """Least recently used motions out beyond max_items / max_bytes, oldest records beyond
        RECORDS_PER_ITEM x max_items; each step O(1)."""
        while self._motions and (len(self._motions) > self.max_items or self._bytes > self.max_bytes):
            self._drop_motion_locked(next(iter(self._motions)))
        max_records = RECORDS_PER_ITEM * max(self.max_items, 1)
        while len(self._records) > max_records:
            motion_id, _ = self._records.popitem(last=False)
            self._drop_motion_locked(motion_id)
            self._record_path(motion_id).unlink(missing_ok=True)

    def stats(self) -> dict:
        with self._lock:
            return {"backend": "disk", "items": len(self._motions), "records": len(self._records),
                    "bytes": self._bytes}


def make_store(settings) -> MotionStore:
    if settings.store_backend == "memory":
        return MemoryStore(settings.store_max_items, settings.store_max_bytes, settings.store_max_age_s)
    if settings.store_backend == "disk":
        return DiskStore(settings.store_dir, settings.store_max_items, settings.store_max_bytes,
                         settings.store_max_age_s)
    if settings.store_backend == "shared":  # many processes or hosts on one folder (service/api/shared_store.py)
        from service.api.shared_store import SharedDirStore

        return SharedDirStore(settings.store_dir, settings.store_max_items, settings.store_max_bytes,
                              settings.store_max_age_s)
    raise ValueError(f"IMOS_STORE_BACKEND={settings.store_backend!r}; accepted: disk, memory, shared")
