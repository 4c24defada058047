"""ONNX export: single-file graphs with a dynamic batch, the manifest, parity with torch over a whole
rollout (repeated here), the failure path, the CLI hooks, and the committed default bundle."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from model_export.export import (
    WEIGHTS_FILE,
    ExportError,
    add_export_arguments,
    build_manifest,
    onnx_rollout,
    export_bundle,
    load_weights,
    parity,
    parity_inputs,
    run_export,
)
from model_export.model import build_model
from model_export.train import TrainConfig, bundle_meta
from service.runtime.bundle import FORMAT_VERSION, file_sha256, load_bundle, verify_bundle
from service.vocabulary import INTENTS, OBJECTS

DEFAULT_BUNDLE = Path(__file__).resolve().parents[1] / "service" / "models" / "default"
T = 15  # the whole sequence of the real data


def random_model(size: str = "tiny", ablation: str | None = None, seed: int = 0):
    """A model with random weights and non-trivial BatchNorm statistics, and its checkpoint meta."""
    torch.manual_seed(seed)
    model = build_model(size, ablation)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_(0, 0.3)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
    model.body.root_scale.fill_(0.03)
    table = torch.nn.functional.normalize(torch.randn(len(INTENTS), 384), dim=-1)
    meta = bundle_meta(TrainConfig(size=size, ablation=ablation or "none"), model, "random:sha256:384", table,
                       {"T": T, "data_id": "sha256:0123456789abcdef"})
    meta["metrics"] = {"val": {"loss": 1.0}, "best_epoch": 0}
    return model.eval(), meta


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    model, meta = random_model()
    out = tmp_path_factory.mktemp("bundle") / "tiny"
    manifest = export_bundle(model, meta, out, keyframe_fps=8.0)
    return model, meta, out, manifest


def test_single_file_graphs_with_a_dynamic_batch(exported):
    _, _, out, manifest = exported
    assert set(manifest["graphs"]) == {"condition_encoder", "arm_step", "body_step"}
    for name, spec in manifest["graphs"].items():
        proto = onnx.load(str(out / spec["file"]), load_external_data=False)
        assert all(t.data_location == onnx.TensorProto.DEFAULT for t in proto.graph.initializer), name
        assert [i.name for i in proto.graph.input] == list(spec["inputs"])
        assert "z" in spec["inputs"] or name == "condition_encoder"  # the noise is an input
        assert all(i.type.tensor_type.shape.dim[0].dim_param == "B" for i in proto.graph.input)
    # Nothing in the folder but the graphs, the weights and the manifest (no external data files).
    assert {p.name for p in out.iterdir()} == {s["file"] for s in manifest["graphs"].values()} | {
        WEIGHTS_FILE, "manifest.json"}
    bundle = load_bundle(out)
    sess = bundle.sessions["body_step"]
    for batch in (1, 5):
        feeds = {i.name: np.zeros([batch if isinstance(d, str) else d for d in i.shape], np.float32)
                 for i in sess.get_inputs()}
        body, root, contact = sess.run(None, feeds)
        assert body.shape == (batch, 16, 6) and root.shape == (batch, 3) and contact.shape == (batch, 2)


def test_manifest_holds_the_contract(exported):
    model, meta, out, manifest = exported
    assert manifest["format_version"] == FORMAT_VERSION and manifest["body_model"]["rig"] == "game_engine"
    assert manifest["T"] == T and manifest["k"] == model.cfg.k and manifest["keyframe_fps"] == 8.0
    assert manifest["latent"] == {"arm": model.cfg.arm_latent, "body": model.cfg.body_latent}
    assert manifest["dims"]["phi_dim"] == model.cfg.phi_dim and len(manifest["joint_names"]) == 53
    assert len(manifest["joint_groups"]["arms"]) == 6 and len(manifest["joint_groups"]["body"]) == 16
    assert len(manifest["joint_groups"]["fingers"]) == 30
    assert manifest["intents"] == list(INTENTS) and manifest["objects"] == list(OBJECTS)
    assert manifest["text_encoder"] == "random:sha256:384"
    np.testing.assert_array_equal(np.asarray(manifest["intent_embeddings"], np.float32),
                                  np.asarray(meta["intent_embeddings"], np.float32))
    assert manifest["training"]["data_id"] == "sha256:0123456789abcdef"
    assert manifest["metrics"]["val"] == {"loss": 1.0} and manifest["metrics"]["parity_max_abs"] <= 1e-4
    for name, info in manifest["files"].items():
        assert info["sha256"] == file_sha256(out / name)
    assert verify_bundle(out) == json.loads((out / "manifest.json").read_text())


def test_the_manifest_records_how_the_training_data_was_made(exported):
    model, meta, _, _ = exported
    data_meta = {"source": "synthetic", "generator_version": "1.5", "seed": 0, "limit": None, "counts": {"train": 8},
                 "heldout_pairs": [], "takes_per_pair": 2, "chained_fraction": 0.3, "chained": 3, "joint_names": []}
    manifest = build_manifest(model, meta, {}, name="m", keyframe_fps=8.0, data_meta=data_meta)
    assert manifest["training"]["data_source"] == {k: v for k, v in data_meta.items() if k != "joint_names"}


def test_a_noise_scale_feeds_that_multiple_of_the_noise(exported, tmp_path):
    from service.runtime.networks import Networks

    model, meta, out, _ = exported
    scaled = tmp_path / "scaled"
    manifest = export_bundle(model, meta, scaled, keyframe_fps=8.0, noise_scale=0.5)
    assert manifest["noise_scale"]["scale"] == 0.5
    x = parity_inputs(model.cfg, np.asarray(meta["intent_embeddings"], np.float32), T, batch=3)
    half, unit = Networks(load_bundle(scaled)), Networks(load_bundle(out))
    assert unit.noise_scale == 1.0
    fed = []

    class Recording:  # the body step session, recording the noise it is fed
        def __init__(self, session):
            self.session = session

        def run(self, outputs, feeds):
            fed.append(feeds["z"].copy())
            return self.session.run(outputs, feeds)

    half._body, unit._body = Recording(half._body), Recording(unit._body)
    onnx_rollout(half, x)
    fed_half, fed[:] = list(fed), []
    onnx_rollout(unit, x)
    assert len(fed_half) == len(fed) == T - 1
    for a, b in zip(fed_half, fed):
        np.testing.assert_array_equal(a, (b * np.float32(0.5)).astype(np.float32))
    np.testing.assert_array_equal(onnx_rollout(half, x)["pose"], onnx_rollout(unit, {**x, "noise": x["noise"] * 0.5})["pose"])


def test_parity_over_a_whole_rollout(exported):
    model, _, out, _ = exported
    diffs = parity(model, out, n_frames=T, batch=6, seed=3)  # other conditions and noise than at export
    assert diffs["max_abs"] <= 1e-4, diffs
    assert set(diffs) >= {"phi", "pose", "root", "contact", "batch1"}


def test_weights_round_trip(exported):
    model, _, out, manifest = exported
    again = load_weights(out / WEIGHTS_FILE, manifest["model_config"])
    for name, tensor in model.state_dict().items():
        assert torch.equal(tensor, again.state_dict()[name]), name


def test_no_decoupling_ablation_exports_a_whole_step(tmp_path):
    model, meta = random_model(ablation="no-decoupling")
    manifest = export_bundle(model, meta, tmp_path / "whole", keyframe_fps=8.0)
    assert set(manifest["graphs"]) == {"condition_encoder", "whole_step"} and manifest["latent"]["arm"] == 0
    assert parity(model, tmp_path / "whole", n_frames=T)["max_abs"] <= 1e-4


def test_export_fails_beyond_the_tolerance_and_keeps_the_old_bundle(exported, tmp_path):
    model, meta, _, _ = exported
    out = tmp_path / "b"
    out.mkdir()
    (out / "old.txt").write_text("previous bundle")
    with pytest.raises(ExportError, match="parity failed"):
        export_bundle(model, meta, out, keyframe_fps=8.0, tolerance=0.0)
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["b"]  # no temporary folder left behind


def test_cli_exports_a_checkpoint(tmp_path, capsys):
    model, meta = random_model(seed=1)
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"model": model.state_dict(), "meta": meta}, run / "best.pt")
    parser = argparse.ArgumentParser()
    add_export_arguments(parser)
    args = parser.parse_args(["--checkpoint", str(run / "best.pt"), "--out", str(tmp_path / "out"),
                              "--name", "tiny", "--keyframe-fps", "10"])
    assert run_export(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["name"] == "tiny" and printed["parity_max_abs"] <= 1e-4
    assert verify_bundle(tmp_path / "out")["keyframe_fps"] == 10.0
    missing = parser.parse_args(["--checkpoint", str(run / "nope.pt"), "--out", str(tmp_path / "x")])
    assert run_export(missing) == 1 and "checkpoint not found" in capsys.readouterr().err


def test_the_committed_default_bundle_verifies_and_keeps_parity():
    manifest = verify_bundle(DEFAULT_BUNDLE)
    assert manifest["metrics"]["parity_max_abs"] <= 1e-4
    assert sum(f["bytes"] for f in manifest["files"].values()) < 50e6
    model = load_weights(DEFAULT_BUNDLE / WEIGHTS_FILE, manifest["model_config"])
    assert parity(model, DEFAULT_BUNDLE, n_frames=manifest["T"])["max_abs"] <= 1e-4


def test_classifier_free_guidance_mixes_the_intent_and_the_no_intent_step(tmp_path):
    """A bundle exported with guidance w serves none + w * (intent - none) of its step graphs."""
    from model_export.model import SkipMLP
    from service.body.rotations import matrix_to_rot6d_np, rot6d_to_matrix_np
    from service.runtime.networks import Networks

    model, meta = random_model(seed=3)
    for m in model.modules():  # zero-initialised decoders ignore the condition: give them weights
        if isinstance(m, SkipMLP):
            torch.nn.init.normal_(m.out.weight, 0.0, 0.05)
    manifest = export_bundle(model, meta, tmp_path / "guided", keyframe_fps=8.0, guidance=2.5)
    assert manifest["guidance"]["scale"] == 2.5
    net = Networks(load_bundle(tmp_path / "guided", ort_threads=1))
    assert net.guidance == 2.5
    x = parity_inputs(model.cfg, np.asarray(meta["intent_embeddings"], np.float32), T, batch=3)
    cond = (x["onehot"], x["text"], x["shape"], x["hands"])
    phi = net.encode(*cond)
    assert phi.shape == (3, 2, model.cfg.phi_dim)
    net.guidance = 1.0
    phi_c, phi_u = net.encode(*cond), net.encode(x["onehot"], 0 * x["text"], x["shape"], x["hands"])
    assert np.allclose(phi[:, 0], phi_c, atol=1e-6) and np.allclose(phi[:, 1], phi_u, atol=1e-6)
    assert not np.allclose(phi_c, phi_u)

    def first_arm(p, scale):
        net.guidance = scale
        out = net.rollout(p, x["pose0"], x["root0"], x["obj"][:, 0], x["noise"][:, :1], 2, obj_traj=x["obj"])
        return out["pose"][:, 1, :6]

    arm_c, arm_u = first_arm(phi_c, 1.0), first_arm(phi_u, 1.0)
    expected = matrix_to_rot6d_np(rot6d_to_matrix_np(arm_u + 2.5 * (arm_c - arm_u)))
    assert np.allclose(first_arm(phi, 2.5), expected, atol=1e-5)
    assert np.abs(expected - arm_c).max() > 1e-3  # guidance changed the frame
