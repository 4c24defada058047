"""Hand-object physics of served motions (the whole pipeline: grasp, networks, object optimizer, the
two-hand grip), measured with the evaluation's own measurer (model_export/synth/check.py: contact
within 1 cm on held frames, the deepest hand vertex inside the object per held frame).

Two-handed holds used to lose their grasp: the grip's re-solved arms dropped the clavicle (hands
cm off their grasp, into the object) and the optimizer curled the fingers into the object frame
after frame; these requests then reached 10-17 mm penetration. Then the grip's fixed elbow pole
left a hand past its wrist limit on some keyframes, turned up to 23 deg off its grasp (9-14 mm);
the grip now takes the networks' elbow and swings it where the wrist would clamp, and every held
keyframe stays within 5 mm (it was the 90th percentile before)."""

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


def _measure(synth, measurer, intent: str, obj: str, seed: int = 0) -> dict:
    from model_export.evaluate import motion_take
    from service.objects import get_object

    res = synth.generate(MotionRequest(intent=intent, object=obj, seed=seed, num_samples=1))
    k = res.keyframes[0]
    t = motion_take(k)
    assert bool((t["contact"] > 0.5).all()), "both hands hold on every keyframe"
    return measurer.measure(t["rot6d"], t["root_transl"], t["obj_transl"], t["obj_rot6d"], t["contact"],
                            np.asarray(k.shape), get_object(obj), intent, frame_step=1)


@pytest.mark.parametrize("intent,obj", REQUESTS)
def test_two_handed_motion_keeps_both_hands_on_the_object(served, intent, obj):
    synth, measurer = served
    with torch.no_grad():
        r = _measure(synth, measurer, intent, obj)
    pen = np.asarray(r["penetration_mm"])
    assert r["contact_ok"] >= 0.9 * r["contact_frames"], r
    assert float(pen.max()) <= 5.0, pen.round(1).tolist()
