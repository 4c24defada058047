"""The shared motion store (service/api/shared_store.py): what one process writes, another reads;
its bounds hold after a prune. Small generated motions, no model."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from service.api import shared_store
from service.api.shared_store import SharedDirStore
from service.api.store import DiskStore, StoredMotion
from service.motion import Motion

REPO = Path(__file__).resolve().parents[1]


def _item(motion_id: str, frames: int = 5, seed: int = 0) -> StoredMotion:
    rng = np.random.default_rng(seed)
    m = Motion(fps=30.0, rotations=rng.standard_normal((frames, 3, 4)).astype(np.float32),
               root_translation=rng.standard_normal((frames, 3)).astype(np.float32), object_name="mug",
               object_translation=rng.standard_normal((frames, 3)).astype(np.float32),
               object_rotation=rng.standard_normal((frames, 4)).astype(np.float32),
               holding=np.zeros(frames, np.int8), shape=np.zeros(4, np.float32), flags=["f"])
    return StoredMotion(id=motion_id, spec={"intent": "drink"}, seed=seed, model={"name": "m"}, motions=[m])


def _id(i: int) -> str:
    return f"{i:032x}"


def test_what_one_store_writes_another_reads_bit_for_bit(tmp_path):
    a, b = SharedDirStore(tmp_path), SharedDirStore(tmp_path)
    assert not b.has_record(_id(1)) and b.get(_id(1)) is None
    a.put(_item(_id(1), seed=7))
    assert b.has_record(_id(1)) and b.get_record(_id(1))["seed"] == 7
    got, want = b.get(_id(1)).motions[0], _item(_id(1), seed=7).motions[0]
    for name in ("rotations", "root_translation", "object_translation", "object_rotation", "holding", "shape"):
        assert getattr(got, name).tobytes() == getattr(want, name).tobytes()
    b.evict(_id(1))
    assert a.get(_id(1)) is None and a.get_record(_id(1)) is not None  # the record outlives the motion


def test_another_process_sees_a_write_at_once(tmp_path):
    SharedDirStore(tmp_path).put(_item(_id(2), seed=3))
    code = ("import sys; from service.api.shared_store import SharedDirStore; "
            f"s = SharedDirStore(sys.argv[1]); i = s.get('{_id(2)}'); print(i.seed, i.motions[0].num_frames)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, cwd=REPO,
                         timeout=60)
    assert out.stdout.split() == ["3", "5"], out.stderr


def test_a_prune_holds_the_bounds_least_recently_used_out(tmp_path, monkeypatch):
    monkeypatch.setattr(shared_store, "PRUNE_EVERY_PUTS", 10**6)
    store = SharedDirStore(tmp_path, max_items=2)
    for i in range(4):
        store.put(_item(_id(i)))
        past = time.time() - 100 + i  # older first, deterministically
        os.utime(store._motion_path(_id(i)), (past, past))
    store.get(_id(0))  # used last
    assert store.prune()
    assert store.stats()["items"] == 2 and store.stats()["records"] == 4
    assert store.get(_id(0)) is not None and store.get(_id(3)) is not None and store.get(_id(1)) is None


def test_the_bounds_on_bytes_age_and_records(tmp_path, monkeypatch):
    tiny = SharedDirStore(tmp_path / "bytes", max_bytes=1)
    tiny.put(_item(_id(1)))
    assert tiny.prune() and tiny.stats()["items"] == 0
    old = SharedDirStore(tmp_path / "age", max_age_s=0.0)
    old.put(replace(_item(_id(2)), created=0.0))
    assert old.get(_id(2)) is None and old.get_record(_id(2)) is not None
    monkeypatch.setattr(shared_store, "PRUNE_EVERY_PUTS", 3)
    few = SharedDirStore(tmp_path / "records", max_items=1)  # at most RECORDS_PER_ITEM x 1 records
    for i in range(40):
        few.put(_item(_id(i)))
    assert few.stats()["records"] <= shared_store.RECORDS_PER_ITEM + 3 and few.has_record(_id(39))


def test_a_prune_in_progress_elsewhere_is_not_waited_for(tmp_path):
    import fcntl

    store = SharedDirStore(tmp_path)
    with open(tmp_path / ".prune.lock", "a+b") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        code = "import sys; from service.api.shared_store import SharedDirStore as S; print(S(sys.argv[1]).prune())"
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path)],
                             capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.stdout.strip() == "False", out.stderr
    assert store.prune()


def test_the_disk_and_shared_stores_read_one_folder(tmp_path):
    SharedDirStore(tmp_path).put(_item(_id(5), seed=9))
    assert DiskStore(tmp_path).get(_id(5)).seed == 9
    DiskStore(tmp_path).put(_item(_id(6), seed=4))
    assert SharedDirStore(tmp_path).get(_id(6)).seed == 4


def test_make_store_names_the_backends(tmp_path):
    from service.api.store import make_store
    from service.config import get_settings

    settings = get_settings().replace(store_dir=tmp_path, store_backend="shared")
    assert isinstance(make_store(settings), SharedDirStore)
    with pytest.raises(ValueError, match="disk, memory, shared"):
        make_store(settings.replace(store_backend="s3"))


def test_atomic_write_in_flight_never_matches_the_target_suffix(tmp_path, monkeypatch):
    """A reader globbing "*.prom" (cluster metrics) or "*.json" while a write is in flight must not
    see the temporary file (Ray's shutdown test once counted one as a third replica)."""
    import os

    from service.files import atomic_write

    names, replace = [], os.replace

    def spy(src, dst):
        names.append(os.path.basename(src))
        replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    atomic_write(tmp_path / "r1.prom", b"metrics")
    assert names and not names[0].endswith(".prom")
    assert (tmp_path / "r1.prom").read_bytes() == b"metrics" and list(tmp_path.glob("*.prom")) == [tmp_path / "r1.prom"]
