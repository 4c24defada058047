"""The store of uploaded objects: one file per object, content-addressed, bounded.

`root/<id>.npz` holds the full mesh, the decimated mesh and a JSON record (sites, points, kind,
intents, the library distances, what was inferred), written to a temporary name and renamed, so
that no reader ever sees half an object. The server process's `DiskObjectStore` keeps the index
(least recently used first) and evicts beyond `max_items` or `max_bytes`; the generation workers
read the folder by id (`uploaded_object`), so every process sees the same objects. The id pattern
(`service.objects.upload.ID_PATTERN`) is checked before any path is made from an id.
"""

from __future__ import annotations

import io
import json
import os
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Protocol

import numpy as np
import trimesh

from service.files import atomic_write
from service.objects import library as L
from service.objects.upload import UploadedObject, is_upload_id

FORMAT_VERSION = 1
READ_CACHE = 64  # objects each process keeps loaded


class ObjectStore(Protocol):
    def get(self, object_id: str) -> UploadedObject | None: ...
    def has(self, object_id: str) -> bool: ...
    def put(self, obj: UploadedObject) -> bool: ...  # True when it was new
    def stats(self) -> dict: ...


def to_bytes(obj: UploadedObject) -> bytes:
    spec = obj.spec
    record = {"format_version": FORMAT_VERSION, "id": obj.id, "name": obj.name, "kind": obj.kind,
              "intents": list(obj.intents), "library_distances": obj.library_distances, "inferred": obj.inferred,
              "source": obj.source, "category": spec.category, "grasp_type": spec.grasp_type,
              "two_handed": spec.two_handed, "sites": [s.to_dict() for s in spec.sites],
              "points": {k: np.asarray(v).tolist() for k, v in spec.points.items()}}
    buf = io.BytesIO()
    np.savez(buf, record=np.frombuffer(json.dumps(record).encode(), np.uint8),
             vertices=np.asarray(spec.mesh.vertices, np.float64), faces=np.asarray(spec.mesh.faces, np.int32),
             full_vertices=np.asarray(obj.full_mesh.vertices, np.float32),
             full_faces=np.asarray(obj.full_mesh.faces, np.int32))
    return buf.getvalue()


def from_bytes(data: bytes | Path) -> UploadedObject:
    with np.load(io.BytesIO(data) if isinstance(data, bytes) else data, allow_pickle=False) as z:
        record = json.loads(bytes(z["record"]).decode())
        small = trimesh.Trimesh(z["vertices"], z["faces"].astype(np.int64), process=False)
        full = trimesh.Trimesh(z["full_vertices"].astype(np.float64), z["full_faces"].astype(np.int64), process=False)
    sites = tuple(L.GraspSite(s["name"], s["hand"], L._frozen(s["position"]), L._frozen(s["palm_normal"]),
                              L._frozen(s["thumb_dir"])) for s in record["sites"])
    spec = L.ObjectSpec(name=record["id"], category=record["category"], grasp_type=record["grasp_type"],
                        two_handed=bool(record["two_handed"]), extents=tuple(float(e) for e in small.extents),
                        mesh=small, sites=sites, points={k: L._frozen(v) for k, v in record["points"].items()})
    return UploadedObject(id=record["id"], name=record["name"], spec=spec, full_mesh=full, kind=record["kind"],
                          intents=tuple(record["intents"]), library_distances=dict(record["library_distances"]),
                          inferred=record["inferred"], source=record["source"])


class DiskObjectStore:
    """`root/<id>.npz`, the index in memory (least recently used first), bounded in count and bytes."""

    def __init__(self, root: Path, max_items: int = 256, max_bytes: int = 2 * 2**30) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.max_items, self.max_bytes = int(max_items), int(max_bytes)
        self._index: OrderedDict[str, int] = OrderedDict()  # id -> file bytes
        self._bytes = 0
        self._lock = threading.Lock()
        entries = []
        for e in os.scandir(self.root):
            if e.name.endswith(".npz") and is_upload_id(e.name[:-4]):
                st = e.stat()
                entries.append((st.st_mtime, st.st_size, e.name[:-4]))
        for _, size, oid in sorted(entries):
            self._index[oid] = size
            self._bytes += size
        with self._lock:
            self._prune_locked()

    def path(self, object_id: str) -> Path:
        if not is_upload_id(object_id):  # never a path from anything else
            raise ValueError(f"not an object id: {object_id[:40]!r}")
        return self.root / f"{object_id}.npz"

    def has(self, object_id: str) -> bool:
        with self._lock:
            return object_id in self._index

    def get(self, object_id: str) -> UploadedObject | None:
        with self._lock:
            if object_id not in self._index:
                return None
            self._index.move_to_end(object_id)
        try:
            return from_bytes(self.path(object_id))
        except (OSError, ValueError, KeyError):
            return None

    def put(self, obj: UploadedObject) -> bool:
        if self.has(obj.id):
            with self._lock:
                self._index.move_to_end(obj.id)
            return False
        data = to_bytes(obj)
        atomic_write(self.path(obj.id), data)
        with self._lock:
            self._index[obj.id] = len(data)
            self._bytes += len(data)
            self._prune_locked(keep=obj.id)
        return True

    def _prune_locked(self, keep: str | None = None) -> None:
        while self._index and (len(self._index) > self.max_items or self._bytes > self.max_bytes):
            oid = next(iter(self._index))
            if oid == keep:
                break
            self._bytes -= self._index.pop(oid)
            self.path(oid).unlink(missing_ok=True)

    def stats(self) -> dict:
        with self._lock:
            return {"backend": "disk", "items": len(self._index), "bytes": self._bytes,
                    "max_items": self.max_items, "max_bytes": self.max_bytes}


_READ: OrderedDict[tuple[str, str], UploadedObject] = OrderedDict()
_READ_LOCK = threading.Lock()


_DIR: list[Path] = []  # set by the process that serves (use_object_dir), else the environment's


def use_object_dir(root: Path) -> None:
    """Where this process reads uploads by id (an engine's settings.object_dir; the server's store)."""
    _DIR[:] = [Path(root)]


def object_dir() -> Path:
    from service.config import get_settings

    return _DIR[0] if _DIR else get_settings().object_dir


def uploaded_object(object_id: str, root: Path | None = None) -> UploadedObject | None:
    """An uploaded object by id from the folder (IMOS_OBJECT_DIR), kept loaded (READ_CACHE per
    process); None when it is not there (never uploaded, or evicted)."""
    if not is_upload_id(object_id):
        return None
    root = Path(root) if root is not None else object_dir()
    key = (str(root), object_id)
    with _READ_LOCK:
        if key in _READ:
            _READ.move_to_end(key)
            return _READ[key]
    try:
        obj = from_bytes(root / f"{object_id}.npz")
    except (OSError, ValueError, KeyError):
        return None
    with _READ_LOCK:
        _READ[key] = obj
        while len(_READ) > READ_CACHE:
            _READ.popitem(last=False)
    return obj
