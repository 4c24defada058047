"""BVH export read back with the BVH library (bvhio) and with Blender's BVH importer: the world joint
positions are the motion's, the prop joint carries the object's pose, the frame time is 1/fps."""

from __future__ import annotations

import bvhio
import numpy as np
import pytest
import roma
import torch
from test_export_gltf import NUM_JOINTS, require_tool

from service.export import fbx, motion_to_bvh
from service.export.rig import PROP_BONE
from service.runtime.interpolate import interpolate_motion

FRAMES = [0, 6, 12, 18, 24]


def world_joints(body, rest, m) -> np.ndarray:
    with torch.no_grad():
        return body.forward_kinematics(rest, torch.as_tensor(m.rotations)[None],
                                       torch.as_tensor(m.root_translation)[None])[0].double().numpy()


def read(data: bytes, tmp_path):
    path = tmp_path / "m.bvh"
    path.write_bytes(data)
    return bvhio.readAsBvh(str(path)), bvhio.readAsHierarchy(str(path))


def test_bvh_reads_back_as_the_motion(body, rest, motions, tmp_path):
    m = motions[1]
    container, root = read(motion_to_bvh(motions, body, rest, sample=1), tmp_path)
    assert container.FrameCount == m.num_frames and container.FrameTime == pytest.approx(1 / m.fps, abs=1e-6)
    names = [j.Name for j, _, _ in root.layout()]
    assert sorted(names) == sorted([*body.joint_names, PROP_BONE]) and root.Name == body.joint_names[0]
    assert [c.Name for c in root.Children][-1] == PROP_BONE
    world = world_joints(body, rest, m)
    obj_r = roma.unitquat_to_rotmat(torch.as_tensor(m.object_rotation, dtype=torch.float64)).numpy()
    for f in FRAMES:
        root.loadPose(f, recursive=True)
        for j, name in enumerate(body.joint_names):
            assert np.abs(np.asarray(root.filter(name)[0].PositionWorld) - world[f, j, :3, 3]).max() < 1e-5
        prop = root.filter(PROP_BONE)[0]
        assert np.abs(np.asarray(prop.PositionWorld) - m.object_translation[f]).max() < 1e-5
        # the prop's world rotation is the object's (its rest frame is the world's)
        assert np.abs(_glm_matrix(prop.RotationWorld) - obj_r[f]).max() < 1e-4


def _glm_matrix(q) -> np.ndarray:
    """glm quaternion (w, x, y, z) -> (3, 3)."""
    xyzw = torch.tensor([q.x, q.y, q.z, q.w], dtype=torch.float64)
    return roma.unitquat_to_rotmat(xyzw / xyzw.norm()).numpy()


def test_bvh_in_blender(body, rest, motions, tmp_path):
    require_tool(fbx.available(), f"Blender's Python (bpy): {fbx.INSTALL_HINT}")
    path = tmp_path / "m.bvh"  # at 25 fps: a rate Blender takes from the file (the scene starts at 24)
    path.write_bytes(motion_to_bvh([motions[0]], body, rest, fps=25.0))
    m = interpolate_motion(motions[0], 25.0)
    r = fbx.worker().call("inspect", path=str(path), frames=FRAMES, bones=[PROP_BONE, "hand_r"])
    assert r["fps"] == 25.0 and r["armatures"] == 1 and len(r["bones"]) == NUM_JOINTS + 1
    (take,) = r["takes"]
    assert take["frame_end"] - take["frame_start"] + 1 == m.num_frames
    assert np.abs(np.asarray(take["world"][PROP_BONE]) - m.object_translation[FRAMES]).max() < 1e-3
    hand = world_joints(body, rest, m)[FRAMES, body.joint("hand_r"), :3, 3]
    assert np.abs(np.asarray(take["world"]["hand_r"]) - hand).max() < 1e-3


def test_bvh_sample_out_of_range(body, rest, motions):
    with pytest.raises(ValueError, match="sample"):
        motion_to_bvh(motions, body, rest, sample=2)
