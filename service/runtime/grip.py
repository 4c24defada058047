"""The two-hand grip: with both hands on the object, each arm is re-solved (closed-form IK,
service/ik.py) so that its hand keeps the grasp it had at frame 0, on every frame the networks'
arms would otherwise pull apart.

    grip = TwoHandGrip(body, rest, rot0, root0, obj0)     # frame 0: the grasp, both hands on
    rot = grip(world, object_pose, held, rot)             # a keyframe of the roll-out (B samples)
    quats = grip.frames(quats, root, obj_t, obj_q, mask)  # output frames between keyframes

The networks move the two arms independently, and the output frames between keyframes are
interpolated joint by joint and the object apart (service/runtime/interpolate.py): neither keeps
two hands on one rigid object. So the roll-out grips every keyframe that holds with both hands
(service/runtime/rollout.py) and the frame assembler grips the output frames between two such
keyframes (service/runtime/stream.py), with this one grip, so that the stream and the stored
motion are one computation. The hand's place on the object (its attachment) is frame 0's.
"""

from __future__ import annotations

import numpy as np
import torch

from service.body.rotations import matrix_to_quat_np, quat_to_matrix
from service.body.skeleton import JOINT_INDEX

# m: the elbow pole leans this far toward the fixed pole (see TwoHandGrip._pole)
POLE_BLEND_M = 0.05
SIDES = ("left", "right")


def grips(holding0) -> bool:
    """Whether a motion gets the two-hand grip: its frame 0 (the grasp) holds with both hands,
    holding0 (B, 2) [left, right] (every sample's frame 0 is the same grasp)."""
    return bool(np.asarray(holding0).all())


class TwoHandGrip:
    """rest: the body at rest (one shape); rot0 (J, 3, 3) local rotations, root0 (3,), obj0 (4, 4):
    frame 0, both hands on the object (the world frame, or any frame shared with the later calls)."""

    def __init__(self, body, rest, rot0: np.ndarray, root0: np.ndarray, obj0: np.ndarray) -> None:
        self.body, self.rest = body, rest
        self.hands = {side: JOINT_INDEX[f"hand_{side[0]}"] for side in SIDES}
        # the clavicle too: solve_arm lets the shoulder girdle help a short reach (without it the
        # hand lands up to several cm off its grasp, into the object)
        self.arm_ids = {side: [JOINT_INDEX[f"{n}_{side[0]}"] for n in ("clavicle", "upperarm", "lowerarm", "hand")]
                        for side in SIDES}
        self.elbow = {side: (JOINT_INDEX[f"upperarm_{side[0]}"], JOINT_INDEX[f"lowerarm_{side[0]}"]) for side in SIDES}
        self.chain = body.chain_closure(list(self.hands.values()))
        self.rest_rot = rest.bone_poses[0, :, :3, :3]
        world0 = body.forward_kinematics_chain(rest, np.asarray(rot0, np.float32)[None],
                                               np.asarray(root0, np.float32)[None], self.chain)[0]
        inv_obj = np.linalg.inv(np.asarray(obj0, np.float64))
        # (4, 4) each hand joint's transform in the object frame
        self.attach = {side: torch.from_numpy((inv_obj @ world0[self.hands[side]]).astype(np.float32))
                       for side in SIDES}

    def _pole(self, world: torch.Tensor, side: str, target: torch.Tensor) -> torch.Tensor:
        """The elbow where the networks put it: its offset (B, 3) from the shoulder-to-target line,
        plus 5 cm toward the fixed pole, which takes over where the networks' arm lies along that
        line (straight, reaching: the bend plane would be noise). It moves smoothly and keeps the
        forearm turned as the networks turned the hand, so the wrist stays within its limit; the
        fixed pole alone left the hand up to 23 deg off its grasp, fingers in the object."""
        from service.grasp import elbow_pole
        from service.ik import unit

        up, lo = self.elbow[side]
        s, e = world[:, up, :3, 3].float(), world[:, lo, :3, 3].float()
        u = unit(target - s)

        def across(v):  # v less its part along the shoulder-to-target line
            return v - (v * u).sum(-1, keepdim=True) * u

        fixed = across(elbow_pole(side).expand_as(e))
        p = across(e - s) + POLE_BLEND_M * fixed / fixed.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        return torch.where(torch.isfinite(p).all(-1, keepdim=True), p, elbow_pole(side).expand_as(p))

    def __call__(self, world: torch.Tensor, object_pose: torch.Tensor, held: torch.Tensor,
                 rot: np.ndarray) -> np.ndarray:
        """world (B, J, 4, 4) of rot (B, J, 3, 3) local; object_pose (B, 4, 4); held (B, 2) bool:
        rot with both arms re-solved where both hands hold."""
        from service.ik import PoseBuilder

        both = held.all(-1)  # (B,) samples that hold with both hands
        if not bool(both.any()):
            return rot
        pb = PoseBuilder(self.body, self.rest, world.shape[0])  # frames = samples
        pb.G = world[..., :3, :3] @ self.rest_rot.transpose(-1, -2)
        pb.root = world[:, 0, :3, 3].clone()
        for side in SIDES:
            target = object_pose.float() @ self.attach[side]
            pb.solve_arm_holding(side, target[:, :3, 3], target[:, :3, :3], self._pole(world, side, target[:, :3, 3]))
        solved = pb.local_rotations().numpy()
        out = rot.copy()
        for side in SIDES:
            idx = self.arm_ids[side]
            out[:, idx] = np.where(both.numpy()[:, None, None, None], solved[:, idx], rot[:, idx])
        return out

    def frames(self, quats: np.ndarray, root: np.ndarray, obj_t: np.ndarray, obj_q: np.ndarray,
               mask: np.ndarray) -> np.ndarray:
        """Output frames (B, n, ...): quaternions (J, 4) relative to rest, root (3,), the object's
        translation (3,) and quaternion (4,); mask (B, n) the frames to grip. Returns the
        quaternions with both arms re-solved on those frames (float32; the other joints as given)."""
        if not mask.any():
            return quats
        from service.ik import PoseBuilder

        sel = np.nonzero(mask)
        with torch.no_grad():
            rot = quat_to_matrix(torch.from_numpy(quats[sel])).numpy()  # (m, J, 3, 3)
            world = torch.from_numpy(self.body.forward_kinematics_chain(self.rest, rot, root[sel], self.chain))
            pose = torch.eye(4).repeat(len(rot), 1, 1)
            pose[:, :3, :3] = quat_to_matrix(torch.from_numpy(obj_q[sel]))
            pose[:, :3, 3] = torch.from_numpy(obj_t[sel])
            # Between two gripped keyframes the hands are a few mm off (the joints interpolated one
            # by one): a touch-up that keeps the arms as smooth as the keyframes around them.
            pb = PoseBuilder(self.body, self.rest, len(rot))
            pb.G = world[..., :3, :3] @ self.rest_rot.transpose(-1, -2)
            pb.root = world[:, 0, :3, 3].clone()
            for side in SIDES:
                target = pose @ self.attach[side]
                pb.touch_up_arm(side, target[:, :3, 3], target[:, :3, :3], self._pole(world, side, target[:, :3, 3]))
            gripped = pb.local_rotations().numpy()
        arms = np.array(self.arm_ids["left"] + self.arm_ids["right"])
        out = quats.copy()
        out[sel[0][:, None], sel[1][:, None], arms[None]] = matrix_to_quat_np(gripped[:, arms]).astype(np.float32)
        return out

