"""The training loss: the paper's (0.001 KL + L1 pose + L1 velocity) plus L1 on joint positions
through forward kinematics, and losses for the root translation and the hand contact.

The KL has free bits (Kingma et al. 2016): each latent dimension's KL, averaged over the batch and
frames, is not pushed below `free_bits / L` nats, so the posterior may carry up to `free_bits` nats a
frame at no cost. Without them the first model's latent carried ~0.9 nats a frame over 132
dimensions and sampled z changed the motion by under 0.1 mm."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from service.body.model import BodyModel, RestBody
from service.body.rotations import identity_6d
from service.body.skeleton import ARM_IDX, BODY_IDX, JOINT_INDEX, JOINT_NAMES, PARENTS

# The joints the model predicts plus Root: fingers are leaves under the hands, so this set is closed
# under parents and its forward kinematics equals the full body's for these joints.
CORE_IDX: list[int] = sorted([0] + ARM_IDX + BODY_IDX)  # 23 joints, skeleton order
_POSE_ORDER = ARM_IDX + BODY_IDX  # the model's pose columns
HAND_COLUMNS = [CORE_IDX.index(JOINT_INDEX[n]) for n in ("hand_l", "hand_r")]
# The forearm and hand joints' columns of the model's pose: pronation and the wrist decide how a
# carried object turns (a pour's 50-90 degrees) while moving the joint positions by millimetres.
WRIST_POSE_COLUMNS = [_POSE_ORDER.index(JOINT_INDEX[n]) for n in ("lowerarm_l", "hand_l", "lowerarm_r", "hand_r")]


@dataclass
class LossWeights:
    kl: float = 1e-3
    pose: float = 1.0
    velocity: float = 1.0
    joints: float = 1.0  # metres
    root: float = 1.0  # metres
    contact: float = 0.1
    free_bits: float = 8.0  # nats per frame over all latent dimensions (0: plain KL)
    object: float = 0.0  # metres: the object carried by the predicted hands against the data's
    wrist: float = 0.0  # extra L1 on the forearm and hand rotations (6D), whose turn moves no core joint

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

    def world(self, rest_idx: torch.Tensor, pose: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """rest_idx (B,), pose (B,T,22,6), root (B,T,3) -> world transforms (B,T,23,4,4)."""
        ident = identity_6d(*pose.shape[:2], 1).to(pose)
        rot = torch.cat([ident, pose], 2)[:, :, self.columns]
        rest = RestBody(shape=None, bone_poses=None, local=self.local[rest_idx], vertices=None)
        return self.fk.forward_kinematics(rest, rot, root)

    def hands(self, rest_idx: torch.Tensor, pose: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """-> the hands' world transforms (B,T,2,4,4) [left, right]."""
        return self.world(rest_idx, pose, root)[:, :, HAND_COLUMNS]

    def __call__(self, rest_idx: torch.Tensor, pose: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """rest_idx (B,), pose (B,T,22,6), root (B,T,3) -> positions (B,T,23,3)."""
        return self.world(rest_idx, pose, root)[..., :3, 3]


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
        "kl": free_bits_kl(out["kl"], weights.free_bits),
    }
    if joints is not None and weights.joints > 0:
        pos = joints(batch["rest_idx"], out["pose"], out["root"])
        terms["joints"] = (pos - batch["joints"][:, 1:]).abs().mean()
    if joints is not None and weights.object > 0:
        terms["object"] = carried_object_error(out, batch, joints)
    if weights.wrist > 0:
        terms["wrist"] = (out["pose"][:, :, WRIST_POSE_COLUMNS] - gt_pose[:, :, WRIST_POSE_COLUMNS]).abs().mean()
    total = sum(getattr(weights, name) * value for name, value in terms.items())
    floats = {name: float(v.detach()) for name, v in terms.items()}
    floats["kl_nats"] = float(out["kl"].detach().sum(-1).mean())  # the KL itself, per frame
    return total, floats


# Points on a 10 cm cross in the object's frame: their error sees the object's turn as well as its
# place. The wrist's rotation moves no core joint, so joint and pose losses barely see it, yet it
# decides how a carried cup tilts (pour) or a phone faces the ear.
OBJECT_PROBE = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])  # (4, 3)


def carried_object_error(out: dict, batch: dict, joints: JointPositions) -> torch.Tensor:
    """L1 (metres) between the probe points of the object carried by the predicted hands (each
    hand holding it as the data does at that frame, the runtime's carry rule) and of the data's
    object, over the generated frames where a hand holds."""
    from service.runtime.carry import carried_pose

    hands = joints.hands(batch["rest_idx"], out["pose"], out["root"])  # (B, T-1, 2, 4, 4)
    b, t = hands.shape[:2]
    held = batch["contact"][:, 1:] > 0.5  # (B, T-1, 2)
    carried = carried_pose(hands.reshape(b * t, 2, 4, 4), batch["attach"][:, 1:].reshape(b * t, 2, 4, 4),
                           held.reshape(b * t, 2)).reshape(b, t, 4, 4)
    gt = batch["obj_matrix"][:, 1:]  # (B, T-1, 4, 4)
    probe = OBJECT_PROBE.to(carried)
    err = ((carried[..., :3, :3] - gt[..., :3, :3]) @ probe.T).transpose(-1, -2) + (carried - gt)[..., None, :3, 3]
    mask = held.any(-1).to(err)[..., None, None]  # (B, T-1, 1, 1)
    return (err.abs() * mask).sum() / (mask.sum() * err.shape[-2] * 3).clamp_min(1.0)


def free_bits_kl(kl: torch.Tensor, free_bits: float) -> torch.Tensor:
    """kl (B, T, L) per dimension -> the KL term per frame, each dimension's mean KL floored at
    free_bits / L (no gradient below the floor)."""
    per_dim = kl.reshape(-1, kl.shape[-1]).mean(0)  # (L,)
    return per_dim.clamp_min(free_bits / kl.shape[-1]).sum() if free_bits > 0 else per_dim.sum()


def mpjpe(out: dict, batch: dict, joints: JointPositions) -> float:
    """Mean per-joint position error (metres) over the generated frames."""
    pos = joints(batch["rest_idx"], out["pose"], out["root"])
    return float((pos - batch["joints"][:, 1:]).norm(dim=-1).mean())
