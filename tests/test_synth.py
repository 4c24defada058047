"""The generator on a small subset (the full dataset is a command, not a test)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from model_export.dataset import load_meta, load_split
from model_export.synth.check import check_dataset
from model_export.synth.generator import HELDOUT_PAIRS, plan, synth


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    synth(out, seed=0, limit=24, workers=1)
    return out


def test_plan_covers_the_vocabulary_and_splits():
    items = plan(0)
    assert len(items) >= 2000
    pairs = {(i["intent"], i["object"]) for i in items}
    from service.vocabulary import PAIRS

    assert pairs == set(PAIRS)
    for it in items:
        assert it["split"] == {1: "val", 10: "test"}.get(it["subject"], "train")
        if (it["intent"], it["object"]) in HELDOUT_PAIRS:
            assert it["subject"] == 10
    # a prefix covers many intents and subjects
    head = items[:24]
    assert len({i["intent"] for i in head}) >= 10 and len({i["subject"] for i in head}) >= 8


def test_dataset_format(small):
    meta = load_meta(small)
    assert meta["source"] == "synthetic" and meta["seed"] == 0 and meta["limit"] == 24
    total = 0
    for split in ("train", "val", "test"):
        try:
            d = load_split(small, split)
        except FileNotFoundError:
            continue
        n = len(d["intent"])
        total += n
        assert d["rot6d"].shape == (n, 15, 53, 6) and d["contact"].shape == (n, 15, 2)
        assert np.isfinite(d["rot6d"]).all() and np.isfinite(d["obj_transl"]).all()
        # frame 0 is the grasp: the object upright, held by the grasping hand(s)
        up = d["obj_rot6d"][:, 0].reshape(n, 3, 2)[:, :, 1]
        assert np.allclose(up, [0, 1, 0], atol=1e-5)
        assert (d["contact"][:, 0].sum(1) >= 1).all()
        full = load_split(small, split, full=True)
        assert full["rot6d"].shape[1] == 53 and (full["fps"] == 30).all()
        # keyframes are samples of the full-rate motion (8 fps keys vs 30 fps frames: key 4 = 0.5 s = frame 15)
        assert np.allclose(d["root_transl"][:, 4], full["root_transl"][:, 15], atol=1e-5)
    assert total == 24


def test_same_seed_gives_identical_arrays(small, tmp_path):
    # two workers take the items in another order than the fixture's one: a take must not depend on
    # which takes its worker did before it
    synth(tmp_path, seed=0, limit=6, workers=2)
    a, b = load_split(small, "train"), load_split(tmp_path, "train")
    idx = {int(i): k for k, i in enumerate(a["index"])}
    for k, i in enumerate(b["index"]):
        assert np.array_equal(a["rot6d"][idx[int(i)]], b["rot6d"][k])
        assert np.array_equal(a["obj_transl"][idx[int(i)]], b["obj_transl"][k])


def test_check_reports_sound_motions(small):
    out = subprocess.run([sys.executable, "-m", "service.cli", "data", "check", str(small), "--json"],
                         capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    assert r["sequences"] == 24 and r["intents"] >= 10
    # the dataset targets, on the first 24 takes (two-handed and offhand ones among them)
    assert r["contact_ok_frac"] >= 0.98
    assert r["penetration_p95_mm"] <= 5
    assert r["foot_slide_p95_cm"] <= 1
    assert r["joint_limit_violations"] == 0
    assert r["semantic_ok_frac"] >= 0.98
    # the CLI checked with two processes; one process gives the same report
    assert json.loads(json.dumps(check_dataset(small, workers=1))) == r
