"""The generator on a small subset (the full dataset is a command, not a test)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from model_export.dataset import load_meta, load_split
from model_export.synth.check import JUMP_DEG, check_dataset, max_joint_step_deg
from model_export.synth.generator import HELDOUT_PAIRS, TAKES_PER_PAIR, generate_one, plan, synth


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
    # every (subject, pair) TAKES_PER_PAIR times, each take with its own seed; the first takes first
    per = {}
    for it in items:
        per.setdefault((it["subject"], it["intent"], it["object"]), []).append(it["take"])
    assert all(sorted(t) == list(range(TAKES_PER_PAIR)) for t in per.values())
    assert len({it["seed"] for it in items}) == len(items)
    n = len(items) // TAKES_PER_PAIR
    assert all(it["take"] == k // n for k, it in enumerate(items))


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
        # 1.5 adds the take, its holding hand and its variation beside the arrays training reads
        assert set(d["take"]) <= set(range(TAKES_PER_PAIR)) and set(d["hand"]) <= {0, 1, 2}
        assert d["tempo"].shape == (n,) and d["table"].shape == (n, 3)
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
    out = subprocess.run([sys.executable, "-m", "imos_cli", "data", "check", str(small), "--json"],
                         capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    assert r["sequences"] == 24 and r["intents"] >= 10
    # the dataset targets, on the first 24 takes (two-handed and offhand ones among them)
    assert r["contact_ok_frac"] >= 0.98
    assert r["penetration_p95_mm"] <= 5
    assert r["foot_slide_p95_cm"] <= 1
    assert r["joint_limit_violations"] == 0
    assert r["semantic_ok_frac"] >= 0.98
    assert set(r["max_joint_deg_per_frame"]) == {"p99", "max"} and 0 <= r["takes_with_jumps"] <= r["sequences"]
    # the CLI checked with two processes; one process gives the same report
    assert json.loads(json.dumps(check_dataset(small, workers=1))) == r


def _item(intent: str, obj: str, subject: int, take: int) -> dict:
    return next(it for it in plan(0) if (it["intent"], it["object"], it["subject"], it["take"]) == (intent, obj, subject, take))


def _step(out: dict) -> float:
    from service.body.rotations import rot6d_to_matrix

    return max_joint_step_deg(rot6d_to_matrix(torch.as_tensor(out["full"]["rot6d"])))


@pytest.mark.parametrize("intent,obj,subject", [("call", "phone", 7), ("offhand", "alarmclock", 1), ("call", "phone", 8)])
def test_takes_are_continuous(intent, obj, subject):
    """Takes that jumped in 1.4 (every right-hand call flipped its elbow, an offhand take snapped
    its fingers by 90 degrees): now no joint turns past the check's 30 degrees in a 1/30 s frame.
    s7 calls with the right hand, s8 (left-handed) with the left."""
    out = generate_one(_item(intent, obj, subject, 0), 0)
    assert out["hand"] == (0 if subject == 8 else 1)
    assert _step(out) < JUMP_DEG


def test_takes_of_a_pair_differ():
    """Two takes of one (subject, pair): the other hand holds a one-handed object, tempo,
    amplitude and table differ, and both start from their own grasp (object upright)."""
    a, b = (generate_one(_item("drink", "cup", 5, k), 0) for k in range(2))
    assert (a["hand"], b["hand"]) == (1, 0)  # s5 is right-handed: take 1 with the left
    assert a["variation"]["tempo"] != b["variation"]["tempo"]
    assert a["variation"]["amplitude"] != b["variation"]["amplitude"]
    assert np.abs(a["variation"]["table"] - b["variation"]["table"]).max() > 1e-3
    assert np.abs(a["full"]["obj_transl"] - b["full"]["obj_transl"]).max() > 0.02
    for out in (a, b):
        up = out["key"]["obj_rot6d"][0].reshape(3, 2)[:, 1]
        assert np.allclose(up, [0, 1, 0], atol=1e-5)


def test_strokes_stay_below_the_keyframe_nyquist():
    """Every oscillation of every pair, at the fastest tempo a take may have, stays at or below
    MAX_STROKE_HZ, half of the 4 Hz the 8 fps keyframes can represent."""
    from model_export.synth.choreography import MAX_STROKE_HZ, make_take
    from model_export.synth.generator import VARIATION
    from model_export.synth.sequence import KEY_FPS
    from service.objects import get_object
    from service.vocabulary import PAIRS

    assert MAX_STROKE_HZ <= KEY_FPS / 4
    fastest = 1.1 * VARIATION["tempo"][1]  # the subject's speed at most 1.1
    for seed in range(3):
        rng = np.random.default_rng(seed)
        for intent, obj in PAIRS:
            take = make_take(intent, obj, rng, 1.15, "right", get_object(obj).two_handed, fastest)
            assert all(w.hz <= MAX_STROKE_HZ for w in take.wiggles), (intent, obj)


def test_check_counts_a_jump(small, tmp_path):
    """The continuity measure can fail: one take whose forearm turns 60 degrees between two
    frames is counted, and the largest step reports it."""
    import shutil

    from service.body.rotations import matrix_to_rot6d, rot6d_to_matrix
    from service.body.skeleton import JOINT_INDEX
    from service.ik import axis_rotation

    before = check_dataset(small, workers=1)
    shutil.copytree(small, tmp_path / "d")
    full = load_split(tmp_path / "d", "train", full=True)
    rot = rot6d_to_matrix(torch.as_tensor(full["rot6d"][0]))
    j = JOINT_INDEX["lowerarm_r"]
    turn = axis_rotation(torch.tensor([1.0, 0.0, 0.0]), torch.tensor(np.radians(60.0), dtype=torch.float32))
    rot[20:, j] = turn @ rot[20:, j]
    full["rot6d"][0] = matrix_to_rot6d(rot).numpy()
    np.savez_compressed(tmp_path / "d" / "train_full.npz", **full)
    after = check_dataset(tmp_path / "d", workers=1)
    assert after["takes_with_jumps"] == before["takes_with_jumps"] + (before_step(small) <= JUMP_DEG)
    assert after["max_joint_deg_per_frame"]["max"] >= 59.0


def before_step(folder) -> float:
    """The largest step of the first train take as stored."""
    from service.body.rotations import rot6d_to_matrix

    return max_joint_step_deg(rot6d_to_matrix(torch.as_tensor(load_split(folder, "train", full=True)["rot6d"][0])))
