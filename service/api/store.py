"""The motion store: generated motions kept for fetching by id, bounded in count, bytes and age.

Two kinds of entry per motion id:
  record   the normalised request, seed, model identity and generation timings (a few hundred
           bytes). Records outlive their motions (at most RECORDS_PER_ITEM x max_items are kept),
           so that a fetch of an evicted motion can regenerate it bit for bit.
  motion   the synthesised samples (arrays). Bounded by max_items, max_bytes (least recently
           fetched out first) and max_age_s (since it was stored).

Backends: `DiskStore` (the default, a local folder; safe to share between worker processes:
writes are atomic renames) and `MemoryStore` (per process).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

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


# ---- memory ---------------------------------------------------------------------------------
class MemoryStore:
    def __init__(self, max_items: int = 512, max_bytes: int = 256 * 2**20, max_age_s: float = 86400.0) -> None:
        self.max_items, self.max_bytes, self.max_age_s = max_items, max_bytes, max_age_s
        self._items: OrderedDict[str, StoredMotion] = OrderedDict()
        self._records: OrderedDict[str, dict] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, motion_id: str) -> StoredMotion | None:
        with self._lock:
            item = self._items.get(motion_id)
            if item is None:
                return None
            if time.time() - item.created > self.max_age_s:
                del self._items[motion_id]
                return None
            self._items.move_to_end(motion_id)
            return item

    def get_record(self, motion_id: str) -> dict | None:
        with self._lock:
            return self._records.get(motion_id)

    def put(self, item: StoredMotion) -> None:
        with self._lock:
            self._items[item.id] = item
            self._items.move_to_end(item.id)
            self._records[item.id] = item.record()
            self._records.move_to_end(item.id)
            now = time.time()
            for k in [k for k, v in self._items.items() if now - v.created > self.max_age_s]:
                del self._items[k]
            total = sum(v.nbytes for v in self._items.values())
            while self._items and (len(self._items) > self.max_items or total > self.max_bytes):
                _, old = self._items.popitem(last=False)
                total -= old.nbytes
            while len(self._records) > RECORDS_PER_ITEM * max(self.max_items, 1):
                self._records.popitem(last=False)

    def evict(self, motion_id: str) -> None:
        """Drop the motion (keep its record): the next fetch regenerates it."""
        with self._lock:
            self._items.pop(motion_id, None)

    def stats(self) -> dict:
        with self._lock:
            return {"backend": "memory", "items": len(self._items), "records": len(self._records),
                    "bytes": sum(v.nbytes for v in self._items.values())}


# ---- disk -----------------------------------------------------------------------------------
def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


class DiskStore:
    """`root/records/<id>.json` and `root/motions/<id>.npz`. A motion file's mtime is its last
    fetch (LRU order); its record's mtime is when it was stored (the age limit)."""

    def __init__(self, root: Path, max_items: int = 512, max_bytes: int = 256 * 2**20,
                 max_age_s: float = 86400.0) -> None:
        self.root = Path(root)
        self.max_items, self.max_bytes, self.max_age_s = max_items, max_bytes, max_age_s
        self.records_dir, self.motions_dir = self.root / "records", self.root / "motions"
        self.records_dir.mkdir(parents=True, exist_ok=True)
        self.motions_dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def _record_path(self, motion_id: str) -> Path:
        return self.records_dir / f"{motion_id}.json"

    def _motion_path(self, motion_id: str) -> Path:
        return self.motions_dir / f"{motion_id}.npz"

    def get_record(self, motion_id: str) -> dict | None:
        try:
            return json.loads(self._record_path(motion_id).read_text())
        except (FileNotFoundError, ValueError, OSError):
            return None

    def get(self, motion_id: str) -> StoredMotion | None:
        record = self.get_record(motion_id)
        path = self._motion_path(motion_id)
        if record is None:
            return None
        if time.time() - float(record.get("created", 0)) > self.max_age_s:
            self._unlink(path)
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            motions = _motions_from(record, arrays)
        except (FileNotFoundError, OSError, ValueError, KeyError):
            return None
        try:
            os.utime(path)
        except OSError:
            pass
        return _item_from(record, motions)

    def put(self, item: StoredMotion) -> None:
        buf = io.BytesIO()
        np.savez(buf, **{f"s{i}_{k}": np.asarray(getattr(m, k)) for i, m in enumerate(item.motions) for k in _ARRAYS})
        with self._lock:
            _atomic_write(self._motion_path(item.id), buf.getvalue())
            _atomic_write(self._record_path(item.id), json.dumps(item.record()).encode())
            self._prune()

    def evict(self, motion_id: str) -> None:
        self._unlink(self._motion_path(motion_id))

    @staticmethod
    def _unlink(path: Path) -> None:
        try:
            path.unlink()
        except FileNotFoundError:
            pass

    @staticmethod
    def _scan(folder: Path, suffix: str) -> list[tuple[float, int, Path]]:
        out = []
        with os.scandir(folder) as it:
            for e in it:
                if e.name.endswith(suffix) and not e.name.startswith("."):
                    try:
                        st = e.stat()
                    except FileNotFoundError:
                        continue
                    out.append((st.st_mtime, st.st_size, Path(e.path)))
        return out

    def _prune(self) -> None:
        now = time.time()
        records = self._scan(self.records_dir, ".json")
        created = {p.stem: t for t, _, p in records}
        motions = sorted(self._scan(self.motions_dir, ".npz"), reverse=True)  # most recently fetched first
        kept, total = 0, 0
        for t, size, path in motions:
            expired = now - created.get(path.stem, 0.0) > self.max_age_s
            if expired or kept + 1 > self.max_items or total + size > self.max_bytes:
                self._unlink(path)
                continue
            kept, total = kept + 1, total + size
        max_records = RECORDS_PER_ITEM * max(self.max_items, 1)
        if len(records) > max_records:
            for _, _, path in sorted(records)[: len(records) - max_records]:
                self._unlink(path)
                self._unlink(self._motion_path(path.stem))

    def stats(self) -> dict:
        motions = self._scan(self.motions_dir, ".npz")
        return {"backend": "disk", "items": len(motions), "records": len(self._scan(self.records_dir, ".json")),
                "bytes": sum(s for _, s, _ in motions)}


def make_store(settings) -> MotionStore:
    if settings.store_backend == "memory":
        return MemoryStore(settings.store_max_items, settings.store_max_bytes, settings.store_max_age_s)
    if settings.store_backend == "disk":
        return DiskStore(settings.store_dir, settings.store_max_items, settings.store_max_bytes,
                         settings.store_max_age_s)
    raise ValueError(f"IMOS_STORE_BACKEND={settings.store_backend!r}; accepted: disk, memory")
