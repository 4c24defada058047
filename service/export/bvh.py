"""BVH export of one sample: the body's skeleton plus the prop joint (service/export/rig.py), written
with `bvhio`.

BVH has no rest orientations: every joint's rest frame is the world's, its OFFSET the rest
position relative to its parent, and a frame's rotation is the joint's rotation from rest, local
to its parent's. With W the world joint transforms of the motion and P the rest ones
(service/body/model.py), a joint's rotation from rest in the world is G = R(W) R(P)^T (the
rotation of the skinning transform W P^-1), so
    OFFSET_c = t(P_c) - t(P_parent),   rotation_c = G_parent^T G_c,   root: G_root;
    root position channels = the root's world position (absolute, as BVH readers take them).
This reproduces the skeleton's world joint positions exactly (Blender's BVH import agrees to
float precision, tests/test_export_bvh.py). The prop joint is a child of the root with an
OFFSET of zero and position channels: its rotation is the object's (object frame -> world,
the object frame at rest = the world's), its position the object's origin, both local to the
root. Units: metres, +Y up, the character facing +Z (the public frame); Euler channels ZXY
(intrinsic), degrees. One file holds one take: `sample` picks it.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from service.export.motion_json import check_motions
from service.export.rig import PROP_BONE
from service.motion import Motion
from service.runtime.interpolate import interpolate_motion

ROTATION_CHANNELS = ["Zrotation", "Xrotation", "Yrotation"]
POSITION_CHANNELS = ["Xposition", "Yposition", "Zposition"]


def _quat_wxyz(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions [w, x, y, z] (glm's order)."""
    import roma

    q = roma.rotmat_to_unitquat(torch.as_tensor(r, dtype=torch.float64)).numpy()  # xyzw
    return np.concatenate([q[..., 3:], q[..., :3]], -1)


def bvh_channels(motion: Motion, body, rest) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The BVH quantities of one motion.

    Returns offsets (J+1, 3) (joints, then the prop), rotations (F, J+1, 3, 3) local to the
    parent's BVH frame, the root's world positions (F, 3) and the prop's local positions (F, 3).
    """
    with torch.no_grad():
        world = body.forward_kinematics(rest, torch.as_tensor(np.asarray(motion.rotations))[None],
                                        torch.as_tensor(np.asarray(motion.root_translation))[None])[0]
    world = world.double().numpy()  # (F, J, 4, 4)
    poses = rest.bone_poses[0].double().numpy()  # (J, 4, 4)
    g = world[..., :3, :3] @ poses[:, :3, :3].transpose(0, 2, 1)  # (F, J, 3, 3) rotation from rest
    parents = body.parents
    (root,) = [j for j, p in enumerate(parents) if p < 0]
    nj = len(parents)
    offsets = np.zeros((nj + 1, 3))
    local = np.empty(g.shape[:1] + (nj + 1, 3, 3))
    for j, p in enumerate(parents):
        offsets[j] = poses[j, :3, 3] - (poses[p, :3, 3] if p >= 0 else 0.0)
        local[:, j] = g[:, j] if p < 0 else g[:, p].transpose(0, 2, 1) @ g[:, j]
    import roma

    obj_r = roma.unitquat_to_rotmat(torch.as_tensor(np.asarray(motion.object_rotation), dtype=torch.float64))
    g_root_t = g[:, root].transpose(0, 2, 1)
    local[:, nj] = g_root_t @ obj_r.numpy()
    root_pos = world[:, root, :3, 3]
    prop_pos = (g_root_t @ (np.asarray(motion.object_translation, np.float64) - root_pos)[..., None])[..., 0]
    return offsets, local, root_pos, prop_pos


def motion_to_bvh(motions: Sequence[Motion], body, rest, *, sample: int = 0, fps: float | None = None,
                  decimals: int = 6) -> bytes:
    """Sample `sample` of the motions -> BVH text (UTF-8 bytes) with the prop joint."""
    import bvhio
    from pyglm import glm

    check_motions(motions, body.num_joints)
    if not 0 <= sample < len(motions):
        raise ValueError(f"sample must be in 0 .. {len(motions) - 1}; got {sample}")
    m = motions[sample] if fps is None else interpolate_motion(motions[sample], fps)
    offsets, local, root_pos, prop_pos = bvh_channels(m, body, rest)
    quats = _quat_wxyz(local)  # (F, J+1, 4)
    names = list(body.joint_names) + [PROP_BONE]  # the rig's own names (no spaces), e.g. mixamorig:Hips
    parents = list(body.parents) + [next(j for j, p in enumerate(body.parents) if p < 0)]
    joints = [bvhio.BvhJoint(n, glm.vec3(*map(float, offsets[j]))) for j, n in enumerate(names)]
    for j, bj in enumerate(joints):
        moves = parents[j] < 0 or j == len(names) - 1  # the root and the prop carry positions
        bj.Channels = (POSITION_CHANNELS if moves else []) + ROTATION_CHANNELS
        pos = root_pos if parents[j] < 0 else prop_pos if moves else None
        bj.Keyframes = [bvhio.Pose(glm.vec3(*map(float, pos[f])) if pos is not None else glm.vec3(),
                                   glm.quat(*map(float, quats[f, j]))) for f in range(m.num_frames)]
        if parents[j] >= 0:
            joints[parents[j]].Children.append(bj)
    for j, bj in enumerate(joints):  # end sites: a short stub along the bone (readers draw it)
        if not bj.Children:
            bj.EndSite = glm.vec3(*map(float, 0.3 * offsets[j])) if np.linalg.norm(offsets[j]) > 1e-6 \
                else glm.vec3(0.0, 0.05, 0.0)
    container = bvhio.BvhContainer(joints[parents.index(-1)], m.num_frames, 1.0 / float(m.fps))
    with tempfile.TemporaryDirectory(prefix="imos-bvh-") as tmp:
        path = Path(tmp) / "motion.bvh"
        bvhio.writeBvh(str(path), container, percision=decimals)
        return path.read_bytes()
