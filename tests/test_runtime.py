"""The runtime: bundle verification (checksums, versions, clear errors), the per-frame synthesiser
(reproducible by seed, the Motion contract, request validation) and the interpolation."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from service.body.rotations import matrix_to_quat_np, rot6d_to_matrix_np, slerp_np
from service.motion import HOLD_BOTH, HOLD_RIGHT, Motion
from service.runtime import (
    BundleError,
    MotionRequest,
    RequestError,
    Synthesizer,
    UnknownIntentError,
    UnknownObjectError,
    UnreachableError,
    check_bundle,
    load_bundle,
)
from service.runtime.bundle import write_manifest
from service.runtime.interpolate import interpolate_motion, sample_times
from service.runtime.networks import sample_noise
from service.runtime.tracking import RigidCarry

DEFAULT_BUNDLE = Path(__file__).resolve().parents[1] / "service" / "models" / "default"


@pytest.fixture(scope="module")
def synth(body, landmarks):
    return Synthesizer(DEFAULT_BUNDLE, body, landmarks)


@pytest.fixture
def bundle_copy(tmp_path) -> Path:
    out = tmp_path / "bundle"
    shutil.copytree(DEFAULT_BUNDLE, out)
    return out


def assert_same_motion(a: Motion, b: Motion) -> None:
    for name in ("rotations", "root_translation", "object_translation", "object_rotation", "holding", "shape"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert a.flags == b.flags and a.fps == b.fps and a.object_name == b.object_name


# ---- the bundle -------------------------------------------------------------------------------------


def test_missing_bundle_is_a_clear_error(tmp_path, body, landmarks):
    with pytest.raises(BundleError, match="not found"):
        Synthesizer(tmp_path / "nowhere", body, landmarks)
    (tmp_path / "empty").mkdir()
    with pytest.raises(BundleError, match="no manifest.json"):
        load_bundle(tmp_path / "empty")
    ok, message = check_bundle(tmp_path / "empty")
    assert not ok and "manifest.json" in message


def test_checksum_failure_stops_the_start(bundle_copy, body, landmarks):
    path = bundle_copy / "body_step.onnx"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit, same size
    path.write_bytes(bytes(data))
    with pytest.raises(BundleError, match="checksum mismatch for body_step.onnx"):
        Synthesizer(bundle_copy, body, landmarks)
    assert not check_bundle(bundle_copy)[0]


def test_truncated_or_missing_files(bundle_copy):
    path = bundle_copy / "arm_step.onnx"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(BundleError, match="arm_step.onnx has 1000 bytes"):
        load_bundle(bundle_copy)
    path.unlink()
    with pytest.raises(BundleError, match="arm_step.onnx is missing"):
        load_bundle(bundle_copy)


def test_manifest_edits_and_versions_are_caught(bundle_copy):
    path = bundle_copy / "manifest.json"
    original = json.loads(path.read_text())
    path.write_text(json.dumps({**original, "T": 99}))
    with pytest.raises(BundleError, match="modified after export"):
        load_bundle(bundle_copy)
    write_manifest(bundle_copy, {**original, "format_version": 99})  # a consistent manifest, other version
    with pytest.raises(BundleError, match="format version 99"):
        load_bundle(bundle_copy)
    path.write_text("{not json")
    with pytest.raises(BundleError, match="not valid JSON"):
        load_bundle(bundle_copy)


def test_sessions_are_created_once_with_one_thread():
    bundle = load_bundle(DEFAULT_BUNDLE)
    assert set(bundle.sessions) == {"condition_encoder", "arm_step", "body_step"}
    for sess in bundle.sessions.values():
        assert sess.get_session_options().intra_op_num_threads == 1
    two = load_bundle(DEFAULT_BUNDLE, ort_threads=2).sessions["arm_step"]
    assert two.get_session_options().intra_op_num_threads == 2


# ---- reproducibility ----------------------------------------------------------------------------------


def test_same_request_and_seed_give_the_same_output_bit_for_bit(synth):
    req = MotionRequest(intent="drink", object="mug", seed=1234, num_samples=2)
    a, b = synth.generate(req), synth.generate(req)
    assert a.seed == b.seed == 1234 and len(a.motions) == 2
    for x, y in zip(a.motions + a.keyframes, b.motions + b.keyframes):
        assert_same_motion(x, y)
    c = synth.generate(replace(req, seed=1235))
    assert not np.array_equal(a.motions[0].rotations, c.motions[0].rotations)
    # The samples of one request differ from each other (diverse variants in one batch).
    assert not np.array_equal(a.motions[0].rotations, a.motions[1].rotations)


def test_a_sample_does_not_depend_on_how_many_were_asked_for(synth):
    noise = sample_noise(7, 3, 14, 132)
    assert noise.dtype == np.float32 and np.array_equal(noise[:2], sample_noise(7, 2, 14, 132))
    one = synth.generate(MotionRequest(intent="lift", object="apple", seed=7)).keyframes[0]
    three = synth.generate(MotionRequest(intent="lift", object="apple", seed=7, num_samples=3)).keyframes[0]
    # Equal up to rounding that depends on the batch size (the GEMMs, the optimizer's thresholds).
    np.testing.assert_allclose(one.rotations, three.rotations, atol=2e-3)
    np.testing.assert_allclose(one.object_translation, three.object_translation, atol=1e-3)


# ---- the motion -----------------------------------------------------------------------------------------


def test_motion_contract(synth):
    res = synth.generate(MotionRequest(intent="drink", object="mug", fps=30.0))
    m, key = res.motions[0], res.keyframes[0]
    m.validate()
    assert res.keyframe_fps == synth.manifest["keyframe_fps"] and key.num_frames == 15 and key.fps == res.keyframe_fps
    assert m.fps == 30.0 and m.num_frames == math.floor(14 / res.keyframe_fps * 30 + 1e-6) + 1
    assert m.rotations.shape == (m.num_frames, 53, 4) and m.rotations.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(m.rotations, axis=-1), 1.0, atol=1e-5)

    from dataclasses import replace

    from service.motion import InvalidMotion

    broken = m.object_translation.copy()
    broken[3, 1] = np.nan
    with pytest.raises(InvalidMotion, match="object_translation"):  # an exception, not an assert: kept under -O
        replace(m, object_translation=broken).validate()
    with pytest.raises(InvalidMotion, match="holding has shape"):
        replace(m, holding=m.holding[:-1]).validate()
    np.testing.assert_allclose(m.rotations[:, 0], np.tile([0, 0, 0, 1], (m.num_frames, 1)), atol=1e-6)  # Root
    assert m.holding[0] == HOLD_RIGHT and m.object_name == "mug" and m.shape.shape == (6,)
    # Frame 0 is the grasp: the object on the table in front of the character, the right hand on it.
    assert 0.5 < m.object_translation[0, 1] < 1.1 and m.object_translation[0, 2] > 0.15
    np.testing.assert_array_equal(m.rotations[0], key.rotations[0])
    assert set(res.timings) >= {"grasp_ms", "networks_ms", "optimizer_ms", "interpolate_ms", "total_ms"}
    assert isinstance(m.flags, list)


def test_frame_zero_is_the_grasp(synth, body, landmarks):
    from service.body.shape import shape_vector
    from service.grasp import LATERAL, GraspInitialiser, default_placement
    from service.objects import get_object

    shape = {"height": 0.7, "weight": 0.3}
    key = synth.generate(MotionRequest(intent="pour", object="teapot", shape=shape)).keyframes[0]
    rest = body.rest(shape_vector(shape))
    g = GraspInitialiser(body, landmarks)(rest, get_object("teapot"), default_placement(rest, LATERAL["right"] * 0.1))
    np.testing.assert_allclose(key.root_translation[0], g.root.numpy(), atol=1e-6)
    np.testing.assert_allclose(key.object_translation[0], g.object_pose[:3, 3].numpy(), atol=1e-6)
    from service.body.skeleton import FINGER_JOINTS_R, JOINT_INDEX

    ids = [JOINT_INDEX[n] for n in FINGER_JOINTS_R]
    np.testing.assert_allclose(key.rotations[0, ids], matrix_to_quat_np(g.rotations[ids].numpy()), atol=1e-5)
    np.testing.assert_allclose(key.shape, shape_vector(shape).numpy())


def test_in_place_removes_horizontal_root_motion(synth):
    req = MotionRequest(intent="pass", object="apple", seed=3)
    free, fixed = synth.generate(req).keyframes[0], synth.generate(replace(req, in_place=True)).keyframes[0]
    assert not fixed.root_translation[:, [0, 2]].any()  # both horizontal axes zero, every frame
    np.testing.assert_array_equal(fixed.root_translation[:, 1], free.root_translation[:, 1])
    # The object moves with the character: its offset from the root is unchanged.
    np.testing.assert_allclose(fixed.object_translation - fixed.root_translation,
                               free.object_translation - free.root_translation, atol=1e-6)
    np.testing.assert_array_equal(fixed.rotations, free.rotations)


def test_hands(synth):
    both = synth.generate(MotionRequest(intent="lift", object="binoculars", keyframes=4)).keyframes[0]
    assert both.holding[0] == HOLD_BOTH
    left = synth.generate(MotionRequest(intent="lift", object="apple", hands="left", keyframes=4)).keyframes[0]
    assert left.holding[0] == 1 and left.object_translation[0, 0] > 0  # the character's left is +X


def test_object_position_is_honoured(synth):
    pos = (-0.12, 0.8, 0.33)
    key = synth.generate(MotionRequest(intent="lift", object="apple", object_position=pos, keyframes=3)).keyframes[0]
    np.testing.assert_allclose(key.object_translation[0], pos, atol=1e-6)


@pytest.mark.parametrize("req, error, words", [
    (MotionRequest(intent="drnk", object="mug"), UnknownIntentError, ["drink"]),
    (MotionRequest(intent="drink", object="mugg"), UnknownObjectError, ["mug"]),
    (MotionRequest(intent="lift", object="mug", object_position=(0.0, 0.8, 2.0)), UnreachableError,
     ["accepted", "z in"]),
    (MotionRequest(intent="lift", object="mug", object_position=(0.0, float("nan"), 0.3)), RequestError, ["accepted"]),
    (MotionRequest(intent="lift", object="mug", hands="feet"), RequestError, ["auto, left, right, both"]),
    (MotionRequest(intent="offhand", object="mug", hands="both"), RequestError, ["left or right"]),
    (MotionRequest(intent="lift", object="mug", keyframes=1), RequestError, ["[2, 60]"]),
    (MotionRequest(intent="lift", object="mug", num_samples=0), RequestError, ["[1, 16]"]),
    (MotionRequest(intent="lift", object="mug", fps=0.0), RequestError, ["fps"]),
    (MotionRequest(intent="lift", object="mug", shape={"height": 2.0}), ValueError, ["[0, 1]"]),
])
def test_requests_it_cannot_serve_are_value_errors_that_say_what_is_accepted(synth, req, error, words):
    with pytest.raises(error) as info:
        synth.generate(req)
    assert isinstance(info.value, ValueError)
    for word in words:
        assert word in str(info.value)


def test_unknown_names_carry_the_nearest(synth):
    with pytest.raises(UnknownObjectError) as info:
        synth.generate(MotionRequest(intent="drink", object="wineglas"))
    assert info.value.nearest[0] == "wineglass" and "mug" in info.value.accepted


@pytest.mark.parametrize("holder", ["left", "right"])
def test_rigid_carry_fallback_keeps_the_object_in_the_hand(body, holder):
    """Only the right arm swings: the object moves with it when the right hand holds, and stays
    where it was when the left one does (a carrier that used the wrong hand fails either case)."""
    from service.body.shape import shape_vector
    from service.body.skeleton import JOINT_INDEX

    rest = body.rest(shape_vector())
    rot = torch.eye(3).expand(2, 53, 3, 3).clone()
    world0 = body.forward_kinematics(rest, rot[None], torch.zeros(1, 2, 3))[0]
    side = 1 if holder == "right" else 0
    pose0 = torch.eye(4).expand(2, 4, 4).clone()
    pose0[:, :3, 3] = world0[:, JOINT_INDEX[f"hand_{holder[0]}"], :3, 3] + torch.tensor([0.0, 0.0, 0.05])
    holding = torch.tensor([[side == 0, side == 1]] * 2)
    carry = RigidCarry(body)
    state = carry.start(rest, world0, torch.eye(3).expand(2, 30, 3, 3), pose0, holding)
    swung = rot.clone()
    swung[:, JOINT_INDEX["upperarm_r"]] = torch.tensor([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # 90 deg about x
    moved = body.forward_kinematics(rest, swung[None], torch.zeros(1, 2, 3))[0]
    res = carry.step(state, moved)
    hand = moved[:, JOINT_INDEX[f"hand_{holder[0]}"]]
    expected = hand @ torch.linalg.inv(world0[:, JOINT_INDEX[f"hand_{holder[0]}"]]) @ pose0
    np.testing.assert_allclose(res.object_pose.numpy(), expected.numpy(), atol=1e-5)
    shift = float((res.object_pose[0, :3, 3] - pose0[0, :3, 3]).norm())
    assert (shift > 0.1) if holder == "right" else (shift < 1e-5)
    assert res.flags == [["object_rigid_carry"]] * 2


# ---- conversions and interpolation ------------------------------------------------------------------


def test_rotation_conversions_match_roma():
    import roma

    r = roma.random_rotmat(50, generator=torch.Generator().manual_seed(0))
    q = roma.rotmat_to_unitquat(r)
    q = torch.where(q[:, 3:] < 0, -q, q).numpy()
    np.testing.assert_allclose(matrix_to_quat_np(r.numpy()), q, atol=1e-6)
    np.testing.assert_allclose(rot6d_to_matrix_np(r[..., :, :2].reshape(50, 6).numpy()), r.numpy(), atol=1e-6)


def test_slerp():
    import roma

    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = roma.rotvec_to_unitquat(torch.tensor([0.0, 1.2, 0.0], dtype=torch.float64)).numpy()
    np.testing.assert_allclose(slerp_np(q0, q1, np.array(0.0)), q0, atol=1e-12)
    np.testing.assert_allclose(slerp_np(q0, q1, np.array(1.0)), q1, atol=1e-12)
    half = roma.rotvec_to_unitquat(torch.tensor([0.0, 0.6, 0.0], dtype=torch.float64)).numpy()
    np.testing.assert_allclose(slerp_np(q0, q1, np.array(0.5)), half, atol=1e-12)
    np.testing.assert_allclose(slerp_np(q0, -q1, np.array(0.5)), half, atol=1e-12)  # the shortest arc


def test_interpolation_to_the_requested_fps():
    times, index, weight = sample_times(15, 8.0, 30.0)
    assert len(times) == 53 and times[-1] <= 14 / 8.0 and index.max() == 13 and (weight >= 0).all()
    rng = np.random.default_rng(0)
    q = rng.normal(size=(15, 53, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    oq = rng.normal(size=(15, 4)).astype(np.float32)
    oq /= np.linalg.norm(oq, axis=-1, keepdims=True)
    key = Motion(fps=8.0, rotations=q, root_translation=rng.normal(size=(15, 3)).astype(np.float32),
                 object_name="mug", object_translation=rng.normal(size=(15, 3)).astype(np.float32),
                 object_rotation=oq, holding=np.array([2] * 7 + [3] * 8), shape=np.full(6, 0.5, np.float32))
    out = interpolate_motion(key, 16.0)  # every other output frame is a keyframe
    out.validate()
    assert out.num_frames == 29 and out.fps == 16.0
    same = lambda a, b: np.minimum(np.abs(a - b), np.abs(a + b)).max()  # noqa: E731  (q and -q)
    assert same(out.rotations[::2], key.rotations) < 1e-6
    np.testing.assert_allclose(out.root_translation[::2], key.root_translation, atol=1e-6)
    np.testing.assert_allclose(out.root_translation[1], key.root_translation[:2].mean(0), atol=1e-6)  # linear
    assert list(out.holding[12:16]) == [2, 3, 3, 3]  # the nearest keyframe's


def test_intents_outside_the_vocabulary(synth):
    """The runtime takes vocabulary words only (free text is resolved before it, service/intents.py)."""
    with pytest.raises(UnknownIntentError, match="nearest valid"):
        synth.generate(MotionRequest(intent="sip", object="mug"))
