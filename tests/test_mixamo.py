"""The Mixamo skeleton (service/body/mixamo.py): Anny's mixamo rig has Mixamo's bone names and
hierarchy, the mapped motion skins to the same surface as the game_engine motion, and every glTF
option combination on both skeletons passes the Khronos validator."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from service.body.mixamo import MIXAMO_SOURCE, to_mixamo
from service.export import motion_to_gltf
from test_export_gltf import make_motion, object_mesh, validate

# Mixamo's skeleton as Mixamo ships it (its deforming bones; Mixamo's files add leaf end bones,
# HeadTop_End, *Thumb4 .. *Pinky4 and *Toe_End, that carry no weight), child -> parent.
_ARM = {"Shoulder": "Spine2", "Arm": "Shoulder", "ForeArm": "Arm", "Hand": "ForeArm",
        **{f"Hand{f}{i}": "Hand" if i == 1 else f"Hand{f}{i - 1}"
           for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for i in (1, 2, 3)}}
_LEG = {"UpLeg": "Hips", "Leg": "UpLeg", "Foot": "Leg", "ToeBase": "Foot"}
MIXAMO_PARENTS = {
    "Hips": None, "Spine": "Hips", "Spine1": "Spine", "Spine2": "Spine1", "Neck": "Spine2", "Head": "Neck",
    **{f"{side}{b}": p if p in ("Spine2", "Hips") else f"{side}{p}"
       for side in ("Left", "Right") for b, p in {**_ARM, **_LEG}.items()},
}


@pytest.fixture(scope="module")
def motions(shape):
    # Rotations of 0.1 rad (about 6 degrees) at every joint at once, a moving root and object.
    return [make_motion(0, shape, scale=0.1), make_motion(1, shape, scale=0.1)]


@pytest.fixture(scope="module")
def mixamo(body, rest, motions):
    """(motions, body, rest) on the Mixamo rig (its Anny cache is built on first use)."""
    return to_mixamo(motions, body, rest)


def skin(body, rest, m) -> torch.Tensor:
    with torch.no_grad():
        world = body.forward_kinematics(rest, torch.as_tensor(m.rotations)[None],
                                        torch.as_tensor(m.root_translation)[None])
        return body.skin(rest, world)[0]  # (F, V, 3)


def test_bone_names_and_hierarchy_are_mixamos(mixamo):
    _, mb, mr = mixamo
    got = {n.removeprefix("mixamorig:"): (mb.joint_names[p].removeprefix("mixamorig:") if p >= 0 else None)
           for n, p in zip(mb.joint_names, mb.parents)}
    assert all(n.startswith("mixamorig:") for n in mb.joint_names)
    assert got == MIXAMO_PARENTS and len(got) == 52
    assert set(MIXAMO_SOURCE) == set(mb.joint_names)
    # Mixamo's Left is the character's left (+X in the public frame), as game_engine's _l
    rest_pos = mr.bone_poses[0, :, :3, 3]
    assert rest_pos[mb.joint("mixamorig:LeftHand"), 0] > 0.3 > -0.3 > rest_pos[mb.joint("mixamorig:RightHand"), 0]


def test_same_rest_surface(body, rest, mixamo):
    """Both rigs skin one mesh: the rest bodies coincide, and the rest motion maps to the rest."""
    _, mb, mr = mixamo
    assert torch.abs(mr.vertices - rest.vertices).max() < 1e-5
    still = make_motion(0, rest.shape[0], scale=0.0)
    (moved,), _, _ = to_mixamo([still], body, rest)
    assert (skin(body, rest, still) - skin(mb, mr, moved)).norm(dim=-1).max() < 1e-5


def test_skinned_surfaces_agree(body, rest, motions, mixamo):
    """Skinned with their own weights, the two rigs put the surface within millimetres (median) and
    a centimetre or two at worst (their weights differ near the joints)."""
    mixamo_motions, mb, mr = mixamo
    for m, mm in zip(motions, mixamo_motions):
        d = (skin(body, rest, m) - skin(mb, mr, mm)).norm(dim=-1)  # (F, V) metres
        # measured: median 3.0 mm, p95 10.5 mm, max 35 mm (generated motions: 1-4 mm, 10 mm, 30 mm)
        assert d.median() < 0.005 and d.quantile(0.95) < 0.015 and d.max() < 0.045, (
            float(d.median()), float(d.quantile(0.95)), float(d.max()))
        hand = body.skin_weights[:, body.joint("hand_r")] > 0.5  # where the object is held
        assert d[:, hand].max() < 0.02
        assert np.array_equal(mm.object_translation, m.object_translation)


def test_khronos_validator_every_option_combination(body, rest, motions, mixamo, tmp_path):
    """glb and gltf, with and without the body mesh, on both skeletons: 0 errors, 0 warnings."""
    mixamo_motions, mb, mr = mixamo
    files = []
    for skeleton, (ms, b, r) in {"game_engine": (motions, body, rest), "mixamo": mixamo}.items():
        for binary in (True, False):
            for include_mesh in (True, False):
                path = tmp_path / f"{skeleton}-{'mesh' if include_mesh else 'rig'}.{'glb' if binary else 'gltf'}"
                path.write_bytes(motion_to_gltf(ms, b, r, include_mesh=include_mesh, binary=binary,
                                                object_mesh=object_mesh(), clip_names=["a_s0", "a_s1"]))
                files.append(path)
    reports = validate(*files)
    assert len(reports) == len(files) == 8
    for path, rep in zip(files, reports):
        assert rep["errors"] == 0 and rep["warnings"] == 0, (path.name, rep["messages"])
