"""Hand-object physics of served motions (the whole pipeline: grasp, networks, object optimizer, the
two-hand grip), measured with the evaluation's own measurer (model_export/synth/check.py: contact
within 1 cm on held frames, the deepest hand vertex inside the object per held frame).

Two-handed holds used to lose their grasp: the grip's re-solved arms dropped the clavicle (hands
cm off their grasp, into the object) and the optimizer curled the fingers into the object frame
after frame; these requests then reached 10-17 mm penetration. Then the grip's fixed elbow pole
left a hand past its wrist limit on some keyframes, turned up to 23 deg off its grasp (9-14 mm);
the grip now takes the networks' elbow and swings it where the wrist would clamp, and every held
keyframe stays within 5 mm (it was the 90th percentile before). The frames between keyframes were
interpolated joint by joint, the object apart, and drifted off the grasp (15-16 mm into the game
controller at 30 fps); they are gripped too now (service/runtime/grip.py), and measured here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from service.runtime import MotionRequest, Synthesizer

DEFAULT_BUNDLE = Path(__file__).resolve().parents[1] / "service" / "models" / "default"

REQUESTS = [  # (intent, object): two-handed by the hand rule
    ("play", "gamecontroller"),
    ("lift", "cylinderlarge"),
    ("pass", "toruslarge"),
]


@pytest.fixture(scope="module")
def served(body, landmarks):
    from model_export.synth.check import SequenceMeasurer

    return Synthesizer(DEFAULT_BUNDLE, body, landmarks), SequenceMeasurer(body, landmarks)


def _measure(synth, measurer, intent: str, obj: str, seed: int = 0) -> tuple[dict, dict]:
    """The measures of the keyframes and of the motion at 30 fps (the frames between keyframes too)."""
    from model_export.evaluate import motion_take
    from service.objects import get_object

    res = synth.generate(MotionRequest(intent=intent, object=obj, seed=seed, num_samples=1, fps=30))
    out = []
    for m in (res.keyframes[0], res.motions[0]):
        t = motion_take(m)
        assert bool((t["contact"] > 0.5).all()), "both hands hold on every frame"
        out.append(measurer.measure(t["rot6d"], t["root_transl"], t["obj_transl"], t["obj_rot6d"], t["contact"],
                                    np.asarray(m.shape), get_object(obj), intent, frame_step=1))
    return out[0], out[1]


@pytest.mark.parametrize("intent,obj", REQUESTS)
def test_two_handed_motion_keeps_both_hands_on_the_object(served, intent, obj):
    synth, measurer = served
    with torch.no_grad():
        keys, full = _measure(synth, measurer, intent, obj)
    for r in (keys, full):
        pen = np.asarray(r["penetration_mm"])
        assert r["contact_ok"] >= 0.9 * r["contact_frames"], r
        assert float(pen.max()) <= 5.0, pen.round(1).tolist()
    assert full["contact_frames"] > 3 * keys["contact_frames"]  # 30 fps: the frames between keyframes are in


@pytest.mark.parametrize("intent,obj", REQUESTS[:1])
def test_the_hands_stay_where_the_grasp_put_them_on_every_output_frame(served, intent, obj):
    """Each hand joint's transform in the object's frame, at 30 fps, stays that of frame 0 (the
    grasp): the frames between keyframes are gripped as the keyframes are."""
    from model_export.evaluate import motion_take
    from service.body.rotations import rot6d_to_matrix
    from service.body.skeleton import JOINT_INDEX

    synth, _ = served
    with torch.no_grad():
        m = synth.generate(MotionRequest(intent=intent, object=obj, seed=1, num_samples=1, fps=30)).motions[0]
        t = motion_take(m)
        world = synth.body.forward_kinematics(synth.body.rest(torch.as_tensor(m.shape)),
                                              rot6d_to_matrix(torch.as_tensor(t["rot6d"]))[None],
                                              torch.as_tensor(t["root_transl"])[None])[0]
        pose = torch.eye(4).repeat(len(world), 1, 1)
        pose[:, :3, :3] = rot6d_to_matrix(torch.as_tensor(t["obj_rot6d"]))
        pose[:, :3, 3] = torch.as_tensor(t["obj_transl"])
    for joint in ("hand_l", "hand_r"):
        in_object = torch.linalg.inv(pose) @ world[:, JOINT_INDEX[joint]]
        slip_mm = 1000 * (in_object[:, :3, 3] - in_object[0, :3, 3]).norm(dim=-1)
        assert float(slip_mm.max()) < 2.0, (joint, slip_mm.round().tolist())
