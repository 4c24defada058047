"""Closed-loop training: the object fed back to the networks is the one their predicted hands carry.

When served, the object at frame t is fitted to the hands the networks just predicted; it is never
the ground truth. Training on the ground-truth path (the first version) taught the networks a
future they do not see when served (closed-loop MPJPE 16.6 mm against 12.8 mm on the given path,
brush reach 0.18 m against 0.09 m). Here, wherever the fed-back past is the model's own, so is the
object: carried by the predicted hands under the runtime's carry rule (`service.runtime.carry`),
each hand holding it as the data holds it at that frame (its pose in the hand's frame).
"""

from __future__ import annotations

import torch

from model_export.losses import JointPositions
from service.body.rotations import matrix_to_rot6d, rot6d_to_matrix
from service.runtime.carry import carried_pose


def object_matrix(obj: torch.Tensor) -> torch.Tensor:
    """obj (..., 9) [translation, 6D rotation] -> (..., 4, 4)."""
    m = torch.zeros(*obj.shape[:-1], 4, 4, dtype=obj.dtype)
    m[..., :3, :3] = rot6d_to_matrix(obj[..., 3:])
    m[..., :3, 3] = obj[..., :3]
    m[..., 3, 3] = 1.0
    return m


def object_vector(m: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) -> (..., 9)."""
    return torch.cat([m[..., :3, 3], matrix_to_rot6d(m[..., :3, :3])], -1)


@torch.no_grad()
def hand_attachments(joints: JointPositions, data: dict) -> torch.Tensor:
    """The object's pose in each hand's frame at every frame of the data: (N, T, 2, 4, 4)."""
    out = []
    for s in range(0, len(data["pose"]), 256):
        sl = slice(s, s + 256)
        hands = joints.hands(data["rest_idx"][sl], data["pose"][sl], data["root"][sl])  # (n, T, 2, 4, 4)
        out.append(torch.linalg.inv(hands) @ object_matrix(data["obj"][sl])[:, :, None])
    return torch.cat(out)


class ObjectCarry:
    """For one batch: (t, pose_t (B,22,6), root_t (B,3)) -> the object (B,9) its hands carry at t
    (where no hand holds in the data, the object is where the data has it: on the table)."""

    def __init__(self, joints: JointPositions, batch: dict) -> None:
        self.joints, self.batch = joints, batch
        self.holding = batch["contact"] > 0.5  # (B, T, 2)

    def __call__(self, t: int, pose_t: torch.Tensor, root_t: torch.Tensor) -> torch.Tensor:
        b = self.batch
        hands = self.joints.hands(b["rest_idx"], pose_t[:, None], root_t[:, None])[:, 0]  # (B, 2, 4, 4)
        held = self.holding[:, t]
        carried = object_vector(carried_pose(hands, b["attach"][:, t], held))
        return torch.where(held.any(-1, keepdim=True), carried, b["obj"][:, t])
