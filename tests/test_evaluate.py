"""The evaluation: classifier, baselines, aggregation, report, and one tiny run through the service's
runtime (skipped without a model bundle). Tiny data only: a random dataset with full-rate splits."""

from __future__ import annotations

import json
import pickle
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from model_export import metrics as M
from model_export.classifier import BODY_JOINTS, RecognitionRNN, Recognizer, joint_positions, train_classifier
from model_export.dataset import load_meta, load_split, save_meta, save_split
from model_export.evaluate import (Context, EvalConfig, cache_folder, evaluate, find_bundles, generate,
                                   request_fields, row_key, run_sequences, serving_code_digest)
from model_export.train import data_id
from service.vocabulary import INTENTS, OBJECTS

DEFAULT_BUNDLE = Path(__file__).resolve().parents[1] / "service" / "models" / "default"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, body) -> Path:
    """Random keyframes (tests/helpers_dataset) plus full-rate splits (the keyframes themselves);
    the test split's objects stand where the service's default placement puts them, held in the right hand."""
    from service.grasp import LATERAL, default_placement
    from tests.helpers_dataset import write_random_dataset

    folder = write_random_dataset(tmp_path_factory.mktemp("evalds"), n=24, n_val=6)
    test = load_split(folder, "test")
    mug = OBJECTS.index("mug")
    for i in range(len(test["intent"])):
        rest = body.rest(torch.as_tensor(test["shape"][i]))
        pos = default_placement(rest, LATERAL["right"] * 0.1).position
        test["obj_transl"][i] += pos.numpy() - test["obj_transl"][i, 0]
        test["object"][i] = mug
        test["hands"][i] = [0.0, 1.0]
        test["contact"][i] = [0.0, 1.0]
    test["intent"][:2] = [INTENTS.index("drink"), INTENTS.index("lift")]
    save_split(folder, "test", test)
    for split in ("train", "val", "test"):
        d = load_split(folder, split)
        full = {k: d[k] for k in ("rot6d", "root_transl", "obj_transl", "obj_rot6d", "contact")}
        full["length"] = np.full(len(d["intent"]), d["rot6d"].shape[1])
        save_split(folder, split, full, full=True)
    meta = load_meta(folder)
    meta["heldout_pairs"] = [["lift", "mug"]]
    save_meta(folder, meta)
    return folder


@pytest.fixture(scope="module")
def classifier(dataset, body, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("clf") / "classifier.pt"
    summary = train_classifier(dataset, path, epochs=2, body=body)
    assert summary["n_train"] == 24 and summary["data_id"].startswith("sha256:")
    return path


def test_ground_truth_against_itself(dataset, body):
    d = load_split(dataset, "test")
    joints = joint_positions(body, d["rot6d"], d["root_transl"], d["shape"])
    assert joints.shape == (6, 15, len(BODY_JOINTS), 3)
    assert np.allclose(M.mpjpe(joints, joints), 0) and np.allclose(M.ave(joints, joints), 0)
    rec = Recognizer(RecognitionRNN(len(BODY_JOINTS) * 3, len(INTENTS)), list(INTENTS))
    feats, pred = rec(joints)
    assert feats.shape == (6, 64) and pred.shape == (6,)
    assert M.fid(feats, feats) == pytest.approx(0.0, abs=1e-8)
    # FK agrees with the body model on the Root: joint 0 is the root translation itself.
    assert np.allclose(joints[:, :, 0], d["root_transl"], atol=1e-5)


def test_classifier_round_trip(classifier, dataset, body):
    rec = Recognizer.load(classifier)
    d = load_split(dataset, "val")
    feats, pred = rec(joint_positions(body, d["rot6d"], d["root_transl"], d["shape"]))
    assert feats.shape == (6, 64) and ((pred >= 0) & (pred < len(INTENTS))).all()
    assert rec.intents == list(INTENTS) and rec.info["epochs"] == 2


def test_baselines(dataset, body):
    from model_export.baselines import Baselines, pose_matrix

    train, full = load_split(dataset, "train"), load_split(dataset, "train", full=True)
    b = Baselines(body, train, full)
    j = 3
    ranked = b.neighbours(train["intent"][j], train["object"][j], train["obj_transl"][j, 0], train["shape"][j],
                          train["hands"][j])
    assert ranked[0] == j  # a take is its own nearest neighbour
    take = b.retrieve(j, train["shape"][j])
    assert np.allclose(take["rot6d"], train["rot6d"][j]) and np.allclose(take["root_transl"], train["root_transl"][j])
    # On its own body the carried object is the take's own object.
    assert np.allclose(pose_matrix(take["obj_transl"], take["obj_rot6d"]),
                       pose_matrix(train["obj_transl"][j], train["obj_rot6d"][j]), atol=1e-4)
    other = b.retrieve(j, np.full(6, 0.5, np.float32), full=True)
    assert other["rot6d"].shape == full["rot6d"][j].shape and np.isfinite(other["obj_transl"]).all()
    mean = b.intent_mean(train["intent"][j], train["hands"][j], train["shape"][j], j)
    assert mean["rot6d"].shape == train["rot6d"][j].shape and mean["contact"].shape == (15, 2)


def test_report_from_ground_truth_and_baselines(dataset, classifier, tmp_path):
    cfg = EvalConfig(data=dataset, repeats=3, physical_repeats=1, frame_step=5, limit=4,
                     rows=("gt", "nn-retrieval", "intent-mean"))
    out = tmp_path / "eval"
    report = evaluate(cfg, {}, out, classifier=classifier, workers=1, cache=tmp_path / "cache")
    res = json.loads((out / "results.json").read_text())
    assert set(res["sets"]) == {"test_subject", "heldout_pairs"}
    assert res["sets"]["heldout_pairs"]["n_sequences"] == 1 and res["sets"]["test_subject"]["n_sequences"] == 3
    rows = res["rows"]
    assert set(rows) == {"gt", "nn-retrieval", "intent-mean"}
    for row in rows.values():
        assert {"mpjpe", "ave", "fid", "accuracy", "diversity", "multimodality", "contact", "penetration_p95_mm",
                "skating_ratio", "jitter", "semantic_ok_frac"} <= set(row)
        assert set(row["mpjpe"]) >= {"mean", "ci95"}
    assert rows["gt"]["mpjpe"]["mean"] == 0.0 and rows["gt"]["ave"]["mean"] == 0.0
    assert rows["nn-retrieval"]["mpjpe"]["mean"] > 0
    assert rows["gt"]["fid"]["mean"] >= 0 and rows["gt"]["fid"]["mean"] < rows["intent-mean"]["fid"]["mean"] + 1e-9
    readme = (out / "README.md").read_text()
    assert "Held-out test subject" in readme and "| ground truth |" in readme
    for name in ("metrics_test_subject.png", "per_intent_accuracy_test_subject.png", "hand_mouth_test_subject.png"):
        assert (out / name).stat().st_size > 1000
    # Cached per row and sequence: read back without computing (no context is built), same arrays.
    folder = cache_folder(tmp_path / "cache", cfg, data_id(dataset))
    assert len(list((folder / "nn-retrieval").glob("*.pkl"))) == 4
    again = run_sequences(replace(cfg, rows=("gt", "nn-retrieval")), {}, [0, 1, 2, 3], cache=folder)
    assert set(again[0]["rows"]) == {"gt", "nn-retrieval"} and "worker" not in again[0]
    assert np.array_equal(again[2]["rows"]["nn-retrieval"]["joints"],
                          pickle.loads((folder / "nn-retrieval" / "2.pkl").read_bytes())["row"]["joints"])
    assert report["rows"]["nn-retrieval"]["mpjpe"]["n"] == 3


def test_generated_rows_are_cached_by_their_bundle_and_the_serving_code(tmp_path, monkeypatch):
    """A cached generated row is reused only for the same bundle and the same serving code: a
    change to the runtime (the two-hand grip) recomputes it; HTTP-only code does not count."""
    tree = tmp_path / "service"
    for rel in ("runtime/rollout.py", "api/app.py"):
        (tree / rel).parent.mkdir(parents=True, exist_ok=True)
        (tree / rel).write_text("x = 1\n")
    before = serving_code_digest(tree)
    (tree / "api/app.py").write_text("x = 2\n")
    assert serving_code_digest.__wrapped__(tree) == before
    (tree / "runtime/rollout.py").write_text("x = 2\n")
    assert serving_code_digest.__wrapped__(tree) != before
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "manifest.json").write_text(json.dumps({"manifest_sha256": "ab" * 32}))
    bundles = {"ours": str(tmp_path / "b")}
    key = row_key("ours", bundles)
    assert key.startswith("ours-abababababab-") and row_key("gt", bundles) == "gt"
    import model_export.evaluate as ev

    monkeypatch.setattr(ev, "serving_code_digest", lambda: "0" * 64)
    assert row_key("ours", bundles) != key


def test_bundles_are_found_by_their_manifest(tmp_path):
    for name, ablation in (("main", "none"), ("abl1", "no-attention"), ("abl2", "random-text")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "manifest.json").write_text(json.dumps({"training": {"ablation": ablation}}))
    found = find_bundles(tmp_path / "main")
    assert found == {"ours": tmp_path / "main", "no-attention": tmp_path / "abl1", "random-text": tmp_path / "abl2"}
    assert find_bundles(tmp_path)["ours"] == tmp_path / "main"
    assert find_bundles(tmp_path / "main", [f"no-decoupling={tmp_path / 'abl1'}"])["no-decoupling"] == tmp_path / "abl1"
    with pytest.raises(SystemExit):
        find_bundles(tmp_path / "main", ["typo=x"])


def test_an_offhand_take_is_requested_with_the_hand_it_starts_in():
    """Both hands hold over an offhand take, one at its grasp frame: the request names that one
    (the service refuses `both` for offhand)."""
    contact = np.zeros((2, 15, 2), np.float32)
    contact[0, :8, 0] = contact[0, 7:, 1] = 1.0  # offhand: left, then right
    contact[1, :, :] = 1.0  # two-handed throughout
    key = {"contact": contact, "hands": np.ones((2, 2), np.float32), "intent": np.array([1, 0]),
           "object": np.array([0, 0]), "shape": np.zeros((2, 6), np.float32), "obj_transl": np.zeros((2, 15, 3)),
           "rot6d": np.zeros((2, 15, 22, 6), np.float32)}
    ctx = SimpleNamespace(key=key, meta={"intents": ["lift", "offhand"], "objects": ["mug"]}, fps=30.0)
    assert request_fields(ctx, 0)["hands"] == "left"
    assert request_fields(ctx, 1)["hands"] == "both"


@pytest.mark.skipif(not (DEFAULT_BUNDLE / "manifest.json").is_file(), reason="no model bundle")
def test_generation_goes_through_the_runtime_on_the_sequence_conditions(dataset, classifier, tmp_path):
    cfg = EvalConfig(data=dataset, repeats=2, physical_repeats=1, frame_step=4, limit=2, rows=("gt", "ours"))
    ctx = Context(cfg, {"ours": str(DEFAULT_BUNDLE)})
    test = load_split(dataset, "test")
    fields = request_fields(ctx, 0)
    assert fields["intent"] == "drink" and fields["object"] == "mug" and fields["hands"] == "right"
    keys, fulls, flags = generate(ctx, ctx.synths["ours"], 0)
    assert len(keys) == 2 and len(fulls) == 2 and "placement_fallback" not in flags
    assert keys[0]["rot6d"].shape == test["rot6d"][0].shape
    # Frame 0 is the grasp at the sequence's own placement, in the data's frame.
    assert np.allclose(keys[0]["obj_transl"][0], test["obj_transl"][0, 0], atol=1e-4)
    assert not np.allclose(keys[0]["rot6d"], keys[1]["rot6d"])  # two samples
    results = run_sequences(cfg, {"ours": str(DEFAULT_BUNDLE)}, [0, 1])
    r = results[0]["rows"]["ours"]
    assert r["joints"].shape == (2, 15, len(BODY_JOINTS), 3) and len(r["phys"]) == 1
    assert {"contact_frames", "penetration_mm", "skate", "jitter", "drift_m", "semantic_ok"} <= set(r["phys"][0])


def test_chained_takes_are_left_out_of_the_evaluation_and_the_baselines(dataset, classifier, tmp_path, body):
    """A chained take (lead >= 0) starts mid-hold: the evaluation does not request it and
    nearest-neighbour retrieval never returns one."""
    import shutil

    from model_export.baselines import Baselines

    folder = tmp_path / "chained"
    shutil.copytree(dataset, folder)
    for split, chained in (("test", [1, 3]), ("train", [5])):
        d = load_split(folder, split)
        d["lead"] = np.full(len(d["intent"]), -1, np.int64)
        d["lead"][chained] = INTENTS.index("drink")
        save_split(folder, split, d)
    cfg = EvalConfig(data=folder, repeats=2, physical_repeats=1, frame_step=5, limit=4, rows=("gt", "nn-retrieval"))
    res = evaluate(cfg, {}, tmp_path / "eval", classifier=classifier, workers=1, cache=tmp_path / "cache")
    assert res["config"]["sequences"] == 4 and res["config"]["chained_left_out"] == 2
    assert sum(s["n_sequences"] for s in res["sets"].values()) == 4
    ran = cache_folder(tmp_path / "cache", cfg, data_id(folder)) / "gt"
    assert sorted(int(p.stem) for p in ran.glob("*.pkl")) == [0, 2, 4, 5]  # the first 4 not chained
    train = load_split(folder, "train")
    b = Baselines(body, train, load_split(folder, "train", full=True))
    ranked = b.neighbours(train["intent"][5], train["object"][5], train["obj_transl"][5, 0], train["shape"][5],
                          train["hands"][5])
    assert 5 not in ranked and len(ranked) > 0
