"""The training loss: the paper's (0.001 KL + L1 pose + L1 velocity) plus L1 on joint positions
through forward kinematics, and losses for the root translation and the hand contact."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from service.body.model import BodyModel, RestBody
from service.body.rotations import identity_6d
from service.body.skeleton import ARM_IDX, BODY_IDX, JOINT_NAMES, PARENTS

# The joints the model predicts plus Root: fingers are leaves under the hands, so this set is closed
# under parents and its forward kinematics equals the full body's for these joints.
CORE_IDX: list[int] = sorted([0] + ARM_IDX + BODY_IDX)  # 23 joints, skeleton order
_POSE_ORDER = ARM_IDX + BODY_IDX  # the model's pose columns


@dataclass
class LossWeights:
    kl: float = 1e-3
    pose: float = 1.0
    velocity: float = 1.0
    joints: float = 1.0  # metres
    root: float = 1.0  # metres
    contact: float = 0.1

    def to_dict(self) -> dict:
        return asdict(self)


class JointPositions:
    """Differentiable joint positions of the 23 core joints, rest bodies precomputed per distinct shape.

    Uses the body model's own forward kinematics on the sub-skeleton (Root, arms, body): 2.4x faster
    than all 53 joints and equal to them on these joints.
    """

    def __init__(self, body: BodyModel, shapes: torch.Tensor) -> None:  # shapes (S, 6) distinct
        rest = body.rest(shapes)
        parents = [CORE_IDX.index(PARENTS[j]) if PARENTS[j] >= 0 else -1 for j in CORE_IDX]
        self.fk = BodyModel(name=f"{body.name}-core", rig=body.rig, joint_names=[JOINT_NAMES[j] for j in CORE_IDX],
                            parents=tuple(parents), faces=np.zeros((0, 3), dtype=np.int64),
                            skin_weights=torch.zeros(1, len(CORE_IDX)), rest_fn=None, shape_params={})
        self.local = rest.local[:, CORE_IDX]  # (S, 23, 4, 4)
        # column of each core joint in [Root identity | pose columns]
        self.columns = torch.tensor([0 if j == 0 else 1 + _POSE_ORDER.index(j) for j in CORE_IDX])

    def __call__(self, rest_idx: torch.Tensor, pose: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """rest_idx (B,), pose (B,T,22,6), root (B,T,3) -> positions (B,T,23,3)."""
        ident = identity_6d(*pose.shape[:2], 1).to(pose)
        rot = torch.cat([ident, pose], 2)[:, :, self.columns]
        rest = RestBody(shape=None, bone_poses=None, local=self.local[rest_idx], vertices=None)
        return self.fk.forward_kinematics(rest, rot, root)[..., :3, 3]


def imos_loss(out: dict, batch: dict, weights: LossWeights, joints: JointPositions | None):
    """out: unroll()'s dict; batch: pose (B,T,22,6), root (B,T,3), contact (B,T,2), joints (B,T,23,3),
    rest_idx (B,). Returns the weighted total and each term (floats)."""
    gt_pose, gt_root = batch["pose"][:, 1:], batch["root"][:, 1:]
    gt_vel = batch["pose"][:, 1:] - batch["pose"][:, :-1]
    terms = {
        "pose": (out["pose"] - gt_pose).abs().mean(),
        "velocity": ((out["pose"] - out["prev_pose"]) - gt_vel).abs().mean(),
        "root": (out["root"] - gt_root).abs().mean(),
        "contact": F.binary_cross_entropy_with_logits(out["contact"], batch["contact"][:, 1:]),
        "kl": out["kl"].mean(),
    }
    if joints is not None and weights.joints > 0:
        pos = joints(batch["rest_idx"], out["pose"], out["root"])
        terms["joints"] = (pos - batch["joints"][:, 1:]).abs().mean()
    total = sum(getattr(weights, name) * value for name, value in terms.items())
    return total, {name: float(v.detach()) for name, v in terms.items()}


def mpjpe(out: dict, batch: dict, joints: JointPositions) -> float:
    """Mean per-joint position error (metres) over the generated frames."""
    pos = joints(batch["rest_idx"], out["pose"], out["root"])
    return float((pos - batch["joints"][:, 1:]).norm(dim=-1).mean())
