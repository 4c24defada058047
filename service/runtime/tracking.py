"""The object tracker seam: what moves the object (and the fingers) frame by frame.

    start(rest, grasp_world, grasp_fingers, object_pose, holding) -> state
    step(state, world, contact_prob) -> result: object_pose, fingers, holding, flags

`service.optimizer` fits the object to the hands; without it (an install that lacks it) the
fallback `RigidCarry` carries the object rigidly in the holding hand (service/runtime/carry.py)
and flags every motion `object_rigid_carry`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from service.runtime.carry import carried_pose


def make_object_tracker(body, landmarks, obj, **options):
    """The object optimizer for one object, or RigidCarry where `service.optimizer` is missing."""
    try:
        from service.optimizer.solver import ObjectOptimizer
    except ImportError:
        return RigidCarry(body)
    return ObjectOptimizer(body, landmarks, np.asarray(obj.mesh.vertices), np.asarray(obj.mesh.faces), **options)


@dataclass
class _CarryState:
    attach: torch.Tensor  # (B, 2, 4, 4) object pose in each hand joint's frame at the grasp
    holding: torch.Tensor  # (B, 2) bool
    fingers: torch.Tensor  # (B, 30, 3, 3)


@dataclass
class _CarryResult:
    object_pose: torch.Tensor
    fingers: torch.Tensor
    holding: torch.Tensor
    flags: list[list[str]]


class RigidCarry:
    """The fallback object tracker: the object keeps its grasp-frame pose in the holding hand's
    frame (the first holding hand's; no finger update, no hand switch)."""

    def __init__(self, body) -> None:
        from service.body.skeleton import JOINT_INDEX

        self._hands = [JOINT_INDEX["hand_l"], JOINT_INDEX["hand_r"]]
        self.world_joints = list(self._hands)  # the joints `step` reads from `world`

    def start(self, rest, grasp_world, grasp_fingers, object_pose, holding) -> _CarryState:
        hand = grasp_world[:, self._hands].float()
        attach = torch.linalg.inv(hand) @ object_pose.float()[:, None]
        return _CarryState(attach=attach, holding=holding.bool().clone(), fingers=grasp_fingers.float().clone())

    def step(self, state: _CarryState, world, contact_prob=None) -> _CarryResult:
        b = world.shape[0]
        pose = carried_pose(world[:, self._hands].float(), state.attach, state.holding)
        return _CarryResult(object_pose=pose, fingers=state.fingers.clone(), holding=state.holding.clone(),
                            flags=[["object_rigid_carry"] for _ in range(b)])
