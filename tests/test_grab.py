"""GRAB -> keyframe dataset -> check -> train -> export -> served on SMPL-X, on fabricated files in
GRAB's and SMPL-X's exact formats (tests/fixtures_grab.py, tests/fixtures_smplx.py; the real
data and models are never used).

The loader: names, the contact window, the keyframe rate, the fitted shape, the public frame, the
object frame, the split, skipped takes, `--no-lift`, and format errors that name the file and the
key. The chain: `imos data grab`, `imos data check`, `imos train` (tiny, one epoch), `imos export`,
then the app with IMOS_BODY_BACKEND=smplx and IMOS_MODEL_DIR (in process, and `imos serve` over HTTP)
answers POST /v1/motions with a glb
the Khronos validator accepts, the evaluation generates a test take through the same runtime, and
an Anny service refuses the bundle.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from model_export.dataset import KEYFRAME_ARRAYS, load_meta, load_split
from model_export.grab import GrabFormatError, parse_name, read_sequence
from imos_cli import main as imos
from tests.fixtures_grab import (
    GRASP_FRAME,
    SHORT_TAKE,
    SUBJECT_BETAS,
    TAKES,
    sequence_arrays,
    write_sequence,
    write_tiny_grab,
)
from tests.fixtures_smplx import fabricate_smplx_arrays

pytest.importorskip("smplx")
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def grab(tmp_path_factory):
    """(grab folder, SMPL-X model file) of the fabricated copy."""
    return write_tiny_grab(tmp_path_factory.mktemp("grab_root"))


@pytest.fixture(scope="module")
def dataset(grab, tmp_path_factory):
    out = tmp_path_factory.mktemp("grab_data")
    assert imos(["data", "grab", "--grab-dir", str(grab[0]), "--smplx-model", str(grab[1]), "--out", str(out)]) == 0
    return out


@pytest.fixture
def smplx_env(monkeypatch, grab):
    monkeypatch.setenv("IMOS_SMPLX_MODEL", str(grab[1]))


# ---- the loader --------------------------------------------------------------------------------


def test_names_map_onto_the_vocabulary(tmp_path):
    assert parse_name(tmp_path / "mug_drink_1.npz") == ("mug", "drink")
    assert parse_name(tmp_path / "mug_lift.npz") == ("mug", "lift")
    assert parse_name(tmp_path / "flashlight_switchON_2.npz") == ("flashlight", "on")
    assert parse_name(tmp_path / "camera_takepicture_3.npz") == ("camera", "takepicture")
    with pytest.raises(GrabFormatError, match="mug-drink.npz"):
        parse_name(tmp_path / "mug-drink.npz")


def test_dataset_format_split_and_contents(dataset, grab):
    meta = load_meta(dataset)
    assert meta["source"] == "grab" and meta["body_model"] == "smplx" and len(meta["joint_names"]) == 53
    assert meta["keyframes"] == 15 and meta["keyframe_fps"] == 8.0 and meta["full_fps"] == 30.0
    assert meta["counts"] == {"train": 4, "val": 2, "test": 2}
    assert [s["file"] for s in meta["skipped"]] == [f"s{SHORT_TAKE[0]}/{SHORT_TAKE[2]}.npz"]
    assert "fewer than 1.75 s" in meta["skipped"][0]["reason"]
    for split, subjects in (("train", {2, 3}), ("val", {1}), ("test", {10})):
        key, full = load_split(dataset, split), load_split(dataset, split, full=True)
        n = len(key["intent"])
        assert set(KEYFRAME_ARRAYS) <= set(key) and set(key["subject"]) == subjects
        assert key["rot6d"].shape == (n, 15, 53, 6) and key["rot6d"].dtype == np.float32
        assert full["rot6d"].shape == (n, 53, 53, 6) and (full["length"] == 53).all()
        np.testing.assert_array_equal(key["rot6d"][:, 0], full["rot6d"][:, 0])  # both start at the grasp
        np.testing.assert_allclose(key["rot6d"][:, 4], full["rot6d"][:, 15], atol=1e-6)  # 0.5 s in
        assert not np.allclose(key["rot6d"][:, 4], key["rot6d"][:, 0], atol=1e-3)  # and the body moved
        assert (key["grasp_frame"] == GRASP_FRAME).all()
        assert (key["contact"][:, :, 1] == 1).all() and (key["hands"] == [0, 1]).all()  # the right hand holds
        words = {(meta["intents"][i], meta["objects"][o]) for i, o in zip(key["intent"], key["object"])}
        stems = {tuple(t[2].split("_")[:2]) for t in TAKES if t[0] in subjects}
        assert words == {(a, o) for o, a in stems}
        # The fitted shape is the subject's (the fixture's subject meshes are the shaped template).
        for s, b in zip(key["subject"], key["shape"]):
            np.testing.assert_allclose(b, SUBJECT_BETAS[int(s)], atol=1e-3)
        # The public frame: the Root over the origin at the grasp, on the floor; the object on the
        # table in front (+Z), upright, and lifted 20 cm over the take.
        np.testing.assert_allclose(key["root_transl"][:, 0, [0, 2]], 0.0, atol=1e-5)
        assert np.abs(key["root_transl"][:, 0, 1]).max() < 0.02
        assert (key["obj_transl"][:, 0, 2] > 0.4).all() and np.abs(key["obj_transl"][:, 0, 0]).max() < 0.05
        np.testing.assert_allclose(key["obj_transl"][:, 0, 1], 0.8, atol=1e-4)  # the base on the table top
        np.testing.assert_allclose(key["obj_transl"][:, -1, 1] - key["obj_transl"][:, 0, 1], 0.2, atol=0.01)


def test_body_faces_plus_z_at_the_grasp(dataset, grab):
    from service.body.landmarks import compute_landmarks
    from service.body.smplx_backend import load_smplx_body

    body = load_smplx_body(grab[1])
    key = load_split(dataset, "train")
    rest = body.rest(torch.as_tensor(key["shape"][0]))
    world = body.forward_kinematics(rest, torch.as_tensor(key["rot6d"][0]), torch.as_tensor(key["root_transl"][0]))
    nose = compute_landmarks(body).position("nose", body.skin(rest, world[:1])[0])
    head = world[0, body.joint("head"), :3, 3]
    assert nose[2] > head[2] + 0.05 and abs(float(nose[0] - head[0])) < 0.02
    assert float(body.skin(rest, world[:1])[0, :, 1].min()) > -0.02  # standing on the floor


def test_no_lift_drops_lift(grab, tmp_path):
    assert imos(["data", "grab", "--grab-dir", str(grab[0]), "--smplx-model", str(grab[1]), "--out",
                 str(tmp_path), "--no-lift"]) == 0
    meta = load_meta(tmp_path)
    assert sum(meta["counts"].values()) == 7
    assert any(s["file"] == "s2/mug_lift.npz" and "--no-lift" in s["reason"] for s in meta["skipped"])


def _broken(tmp_path, edit) -> str:
    data = sequence_arrays(2, "female", "mug_drink_1", fabricate_smplx_arrays(), n_frames=40)
    edit(data)
    return str(write_sequence(tmp_path / "s2" / "mug_drink_1.npz", data))


def test_format_errors_name_the_file_and_the_key(tmp_path):
    path = _broken(tmp_path, lambda d: d["body"]["params"].pop("body_pose"))
    with pytest.raises(GrabFormatError, match=r"mug_drink_1\.npz: missing key 'body\.params\.body_pose'"):
        read_sequence(tmp_path / "s2" / "mug_drink_1.npz")
    path = _broken(tmp_path, lambda d: d["object"]["params"].update(transl=np.zeros((40, 2), np.float32)))
    with pytest.raises(GrabFormatError) as e:
        read_sequence(tmp_path / "s2" / "mug_drink_1.npz")
    assert path in str(e.value) and "'object.params.transl'" in str(e.value) and "(40, 2)" in str(e.value)
    assert "(n_frames, 3)" in str(e.value)
    _broken(tmp_path, lambda d: d.pop("contact"))
    with pytest.raises(GrabFormatError, match=r"missing key 'contact'"):
        read_sequence(tmp_path / "s2" / "mug_drink_1.npz")
    (tmp_path / "s2" / "bad_drink_1.npz").write_bytes(b"not an npz")
    with pytest.raises(GrabFormatError, match=r"bad_drink_1\.npz: not a readable GRAB \.npz"):
        read_sequence(tmp_path / "s2" / "bad_drink_1.npz")


def test_cli_reports_format_error_with_file(tmp_path, grab):
    _broken(tmp_path / "grab", lambda d: d["body"]["params"].pop("transl"))
    with pytest.raises(SystemExit) as e:
        imos(["data", "grab", "--grab-dir", str(tmp_path / "grab"), "--smplx-model", str(grab[1]),
              "--out", str(tmp_path / "out")])
    assert "mug_drink_1.npz" in str(e.value) and "'body.params.transl'" in str(e.value)


# ---- the chain ---------------------------------------------------------------------------------


def serve_once(tmp_path, body: dict) -> bytes:
    """`imos serve` in its own process (this environment: IMOS_BODY_BACKEND=smplx, IMOS_MODEL_DIR,
    the fixture's SMPL-X file), one POST /v1/motions over HTTP, the server stopped."""
    import httpx

    from tests.helpers_http import imos_serve

    with imos_serve({"IMOS_STORE_DIR": str(tmp_path / "s2")}, timeout=300) as (url, _):
        r = httpx.post(url + "/v1/motions", json=body, timeout=120)
    assert r.status_code == 200, r.text
    return r.content


def test_check_train_export_serve_on_smplx(dataset, grab, tmp_path, monkeypatch, smplx_env, capsys):
    from fastapi.testclient import TestClient

    from service.api.app import create_app
    from service.config import get_settings

    try:
        from tests.test_api import validate
    except ImportError:  # pragma: no cover
        from test_api import validate

    assert imos(["data", "check", str(dataset), "--json", "--workers", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["sequences"] == 8 and report["subjects"] == {"train": [2, 3], "val": [1], "test": [10]}
    run, bundle = tmp_path / "run", tmp_path / "bundle"
    assert imos(["train", "--data", str(dataset), "--out", str(run), "--epochs", "1", "--size", "tiny",
                 "--text-encoder", "random", "--batch-size", "16", "--val-every", "0", "--no-progress"]) == 0
    assert imos(["export", "--checkpoint", str(run / "best.pt"), "--out", str(bundle)]) == 0
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["body_model"]["name"] == "smplx"

    monkeypatch.setenv("IMOS_BODY_BACKEND", "smplx")
    monkeypatch.setenv("IMOS_MODEL_DIR", str(bundle))
    monkeypatch.setenv("IMOS_WORKERS", "1")
    monkeypatch.setenv("IMOS_STORE_DIR", str(tmp_path / "store"))
    monkeypatch.setenv("IMOS_OBJECT_DIR", str(dataset / "objects"))  # GRAB's own meshes, prepared by data grab
    app = create_app(get_settings(), load="sync")
    assert app.state.engine.ready, app.state.engine.error
    with TestClient(app, raise_server_exceptions=False) as client:
        r = client.post("/v1/motions", json={"intent": "drink", "object": "mug", "seed": 3, "keyframes": 8,
                                             "format": "glb"})
        assert r.status_code == 200, r.text
        assert r.content[:4] == b"glTF"
        d = client.post("/v1/motions", json={"intent": "drink", "object": "mug", "seed": 3, "keyframes": 8}).json()
        # GRAB's own mesh of the cup, by its id (decimated, grasp sites inferred as for an upload).
        cup = load_meta(dataset)["grab_objects"]["cup"]
        assert cup["id"].startswith("obj_") and cup["grasp_sites"] >= 1
        own = client.post("/v1/motions", json={"intent": "pass", "object": cup["id"], "seed": 1, "keyframes": 4})
        assert own.status_code == 200, own.text
        assert own.json()["samples"][0]["num_frames"] > 1
        # The API's shape names Anny's phenotypes: on SMPL-X only their defaults (the body's default shape).
        bad = client.post("/v1/motions", json={"intent": "drink", "object": "mug", "keyframes": 8,
                                               "shape": {"height": 0.8}})
        assert bad.status_code == 422 and "its own shape parameters" in bad.text, bad.text
    assert d["model"]["body_model"] == "smplx" and len(d["skeleton"]["joints"]) == 53
    served = serve_once(tmp_path, {"intent": "drink", "object": "mug", "seed": 3, "keyframes": 8, "format": "glb"})
    assert served == r.content  # `imos serve` over real HTTP gives the in-process app's bytes
    (tmp_path / "smplx.glb").write_bytes(served)
    (rep,) = validate(tmp_path / "smplx.glb")
    assert rep["errors"] == 0, rep["messages"]
    assert b"left_wrist" in r.content  # the glTF nodes carry SMPL-X's joint names

    # The evaluation's generation path (the service's Synthesizer on each test take's conditions).
    from model_export.evaluate import Context, EvalConfig, generate

    ctx = Context(EvalConfig(data=dataset, repeats=1, physical_repeats=1, limit=1, rows=("gt", "ours")),
                  {"ours": str(bundle)})
    assert ctx.body.name == "smplx"
    keys, _fulls, flags = generate(ctx, ctx.synths["ours"], 0)
    test = load_split(dataset, "test")
    assert keys[0]["rot6d"].shape == test["rot6d"][0].shape and "placement_fallback" not in flags
    np.testing.assert_allclose(keys[0]["obj_transl"][0], test["obj_transl"][0, 0], atol=1e-4)


def test_anny_service_refuses_a_smplx_bundle(tmp_path):
    from service.runtime.bundle import BundleError, check_body

    class AnnyLike:
        name = "anny"
        joint_names = tuple(json.loads('["x"]'))

    with pytest.raises(BundleError, match=r"trained on the 'smplx' body model.*IMOS_BODY_BACKEND=smplx"):
        check_body({"body_model": {"name": "smplx"}, "joint_names": ["x"]}, AnnyLike(), tmp_path)
