"""Rig facts every exporter shares: the prop bone that carries the held object, and the poses
the exporters derive from a motion (docs/ARCHITECTURE.md, "Coordinate frames and rotations").

The held object is part of the skeleton: a bone `PROP_BONE`, a child of the skeleton's root
joint, whose animated local transform puts the object's frame (origin at the base centre, +Y
up) where the motion has it; the object's mesh is bound rigidly to it (weight 1). Body and
object then play from one skeletal animation, one take per sample, which is how engines carry
props (and what FBX, BVH and retargeting tools keep).
"""

from __future__ import annotations

import numpy as np
import roma
import torch

PROP_BONE = "prop"
ARMATURE = "Armature"  # the skin's name; Blender names the armature (the FBX rig's top node) after it


def _t(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a), dtype=torch.float64)


def relative_pose(parent_q, parent_t, child_q, child_t) -> tuple[np.ndarray, np.ndarray]:
    """The child's pose in its parent's frame: parent^-1 @ child, for (..., 4) xyzw rotations and
    (..., 3) translations in one common frame. Returns (q (..., 4) with w >= 0 on the first
    element's sign convention left to the caller, t (..., 3)), float64."""
    inv = roma.quat_conjugation(roma.quat_normalize(_t(parent_q)))
    q = roma.quat_product(inv, roma.quat_normalize(_t(child_q)))
    t = roma.quat_action(inv, _t(child_t) - _t(parent_t), is_normalized=True)
    return q.numpy(), t.numpy()


def inverse_pose(q, t) -> tuple[np.ndarray, np.ndarray]:
    """(q, t) -> the inverse rigid transform's (q, t)."""
    return relative_pose(q, t, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))
