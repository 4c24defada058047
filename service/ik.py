"""Analytic inverse kinematics on the body model, batched over frames.

A pose is held as world *offset* rotations G_c (one per joint): the joint's world rotation is
W_c = G_c P_c, P_c being its rest world rotation. Then the local rotation relative to rest is
D_c = P_c^T (G_parent^T G_c) P_c, so setting a joint's world orientation never needs its
parent's local frame. Arms and legs are two-bone chains solved in closed form with a pole
vector; the hand's twist is shared between forearm and wrist.
"""

from __future__ import annotations

import math

import roma
import torch

from service.body.model import BodyModel, RestBody
from service.body.skeleton import JOINT_INDEX, JOINT_NAMES, SIDE_SUFFIX, joint_limit_deg

LIMIT_MARGIN = math.radians(2.0)  # clamp a little inside the limits the dataset check counts
CLAVICLE_REACH_MAX = math.radians(20.0)  # how far the shoulder girdle helps an arm that falls short
ELBOW_FLEX_MAX = math.radians(150.0)  # elbow bend from straight


def unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def frame_from_two(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Rotation whose columns are a, the part of b orthogonal to a, and their cross: (..., 3, 3)."""
    a = unit(a)
    b = unit(b - (a * b).sum(-1, keepdim=True) * a)
    return torch.stack([a, b, torch.linalg.cross(a, b)], -1)


def align(a_from: torch.Tensor, b_from: torch.Tensor, a_to: torch.Tensor, b_to: torch.Tensor) -> torch.Tensor:
    """The rotation taking the pair (a_from, b_from) onto (a_to, b_to): (..., 3, 3)."""
    return frame_from_two(a_to, b_to) @ frame_from_two(a_from, b_from).transpose(-1, -2)


def axis_rotation(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """axis (..., 3) or (3,), angle (...,) -> (..., 3, 3)."""
    return roma.rotvec_to_rotmat(unit(axis) * angle[..., None])


class PoseBuilder:
    """Builds a pose sequence of F frames for one body (one shape)."""

    def __init__(self, body: BodyModel, rest: RestBody, frames: int) -> None:
        self.body, self.rest, self.frames = body, rest, frames
        self.P = rest.bone_poses[0, :, :3, :3]  # (J, 3, 3) rest world rotations
        self.rest_pos = rest.bone_poses[0, :, :3, 3]  # (J, 3)
        self.local_t = rest.local[0, :, :3, 3]  # (J, 3) rest offset of each joint in its parent
        j = body.num_joints
        self.G = torch.eye(3).expand(frames, j, 3, 3).clone()  # (F, J, 3, 3)
        self.root = torch.zeros(frames, 3)  # (F, 3) Root joint world position

    # ---- bookkeeping --------------------------------------------------------------------
    def world_rotation(self, joint: int) -> torch.Tensor:  # (F, 3, 3)
        return self.G[:, joint] @ self.P[joint]

    def set_world_rotation(self, joint: int, rot: torch.Tensor) -> None:
        self.G[:, joint] = rot @ self.P[joint].T

    def rotate_subtree(self, joint: int, rot: torch.Tensor) -> None:
        """Rotate a joint and everything below it by a world rotation (F, 3, 3) about the joint."""
        for c in self.descendants(joint):
            self.G[:, c] = rot @ self.G[:, c]

    def descendants(self, joint: int) -> list[int]:
        out, parents = [joint], self.body.parents
        for c in range(joint + 1, len(parents)):
            if parents[c] in out:
                out.append(c)
        return out

    def positions(self) -> torch.Tensor:
        """World joint positions (F, J, 3) of the current pose."""
        parents = self.body.parents
        pos = [self.root]
        for c in range(1, len(parents)):
            p = parents[c]
            pos.append(pos[p] + (self.world_rotation(p) @ self.local_t[c]))
        return torch.stack(pos, 1)

    def positions_of(self, *joints: int) -> list[torch.Tensor]:
        """World positions (F, 3) of a few joints, walking only their ancestors (the same
        arithmetic as `positions`, so the same numbers, for a fraction of the work)."""
        parents = self.body.parents
        pos = {0: self.root}
        for c in self.body.chain_closure(joints)[1:]:  # parents first; the Root (0) is self.root
            p = parents[c]
            pos[c] = pos[p] + (self.world_rotation(p) @ self.local_t[c])
        return [pos[j] for j in joints]

    def local_rotations(self) -> torch.Tensor:
        """D (F, J, 3, 3) relative to rest."""
        parents = torch.tensor([max(p, 0) for p in self.body.parents])
        rel = self.G[:, parents].transpose(-1, -2) @ self.G
        rel[:, 0] = self.G[:, 0]
        return self.P.transpose(-1, -2) @ rel @ self.P

    def world(self) -> torch.Tensor:
        """World joint transforms (F, J, 4, 4) through the body's own FK."""
        return self.body.forward_kinematics(self.rest, self.local_rotations()[None], self.root[None])[0]

    # ---- limbs --------------------------------------------------------------------------
    def solve_two_bone(
        self, upper: int, lower: int, end: int, target: torch.Tensor, pole: torch.Tensor,
        max_bend: float | None = None,
    ) -> torch.Tensor:
        """Place `end` at target (F, 3) by rotating upper and lower; returns the reach error (F,).
        max_bend (radians from straight) keeps a target close to the root from folding the limb."""
        (s,) = self.positions_of(upper)
        e0, w0, s0 = self.rest_pos[lower], self.rest_pos[end], self.rest_pos[upper]
        l1, l2 = (e0 - s0).norm(), (w0 - e0).norm()
        to = target - s
        d_min = (l1 - l2).abs() + 1e-3
        if max_bend is not None:
            d_min = torch.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * math.cos(max_bend))
        d = to.norm(dim=-1).clamp(min=float(d_min), max=0.995 * (l1 + l2))
        u = unit(to)
        a = (l1**2 - l2**2 + d**2) / (2 * d)
        r = (l1**2 - a**2).clamp_min(1e-8).sqrt()
        perp = unit(pole - (pole * u).sum(-1, keepdim=True) * u)
        elbow = s + a[:, None] * u + r[:, None] * perp
        wrist = s + d[:, None] * u
        # Upper bone: rest (bone direction, bend normal) onto the new ones.
        n0 = unit(torch.linalg.cross(e0 - s0, w0 - e0))
        n = unit(torch.linalg.cross(elbow - s, wrist - elbow))
        g_up = align(e0 - s0, n0, elbow - s, n)  # world offset of the upper bone (F, 3, 3)
        self.rotate_subtree(upper, g_up @ self.G[:, upper].transpose(-1, -2))
        g_lo = align(w0 - e0, n0, wrist - elbow, n)
        self.rotate_subtree(lower, g_lo @ self.G[:, lower].transpose(-1, -2))
        return (wrist - target).norm(dim=-1)

    def solve_arm(
        self, side: str, wrist_target: torch.Tensor, hand_rot: torch.Tensor, pole: torch.Tensor,
        forearm_twist_share: float = 0.75,
    ) -> torch.Tensor:
        """Wrist to wrist_target (F, 3), hand world rotation hand_rot (F, 3, 3), within the joint
        limits: the shoulder girdle helps a short reach, forearm and wrist are clamped, so the hand
        may end short of its target or turned less (the caller sees it in the achieved pose)."""
        s = SIDE_SUFFIX[side]
        clav, up, lo, hand = (JOINT_INDEX[f"{n}_{s}"] for n in ("clavicle", "upperarm", "lowerarm", "hand"))
        self.reach_with_clavicle(clav, up, lo, hand, wrist_target)
        pole = self.pole_within_limit(up, lo, hand, wrist_target, pole)
        err = self.solve_two_bone(up, lo, hand, wrist_target, pole, max_bend=ELBOW_FLEX_MAX)
        if bool((self.joint_angle(up) > math.radians(joint_limit_deg(JOINT_NAMES[up])) - LIMIT_MARGIN).any()):
            self.clamp_joint(up)  # no elbow direction keeps it within its limit: the hand falls short
            err = (self.positions_of(hand)[0] - wrist_target).norm(dim=-1)
        # Share the twist about the forearm axis between forearm and wrist; where the wrist would
        # pass its limit the forearm takes more of it (so solving for an achieved hand gives it back).
        p_lo, p_hand = self.positions_of(lo, hand)
        axis = unit(p_hand - p_lo)
        rel = hand_rot @ self.world_rotation(hand).transpose(-1, -2)  # world rotation still needed
        twist = _twist_angle(rel, axis)
        g_hand = hand_rot @ self.P[hand].T  # the hand's world offset rotation wanted
        # (a hair above the clamp value, so that a clamped hand counts as within when solved again)
        wrist_limit = math.radians(joint_limit_deg(JOINT_NAMES[hand])) - LIMIT_MARGIN + 1e-4
        fore_limit = math.radians(joint_limit_deg(JOINT_NAMES[lo])) - LIMIT_MARGIN + 1e-4
        g_upper = self.G[:, self.body.parents[lo]]
        share = torch.zeros_like(twist)
        found = torch.zeros_like(twist, dtype=torch.bool)  # both joints within their limits
        fore_ok_any = torch.zeros_like(found)  # at least the forearm within its limit
        for s_try in (forearm_twist_share, 0.85, 1.0, 0.6, 0.45, 0.3, 0.15, 0.0):  # by preference
            g_lo = axis_rotation(axis, s_try * twist) @ self.G[:, lo]
            fore_ok = _angle(g_upper.transpose(-1, -2) @ g_lo) <= fore_limit
            both = fore_ok & (_angle(g_lo.transpose(-1, -2) @ g_hand) <= wrist_limit)
            take = (both & ~found) | (fore_ok & ~found & ~fore_ok_any)
            share = torch.where(take, torch.full_like(twist, s_try), share)
            found, fore_ok_any = found | both, fore_ok_any | fore_ok
        self.rotate_subtree(lo, axis_rotation(axis, share * twist))
        self.clamp_joint(lo)
        self.rotate_subtree(hand, hand_rot @ self.world_rotation(hand).transpose(-1, -2))
        self.clamp_joint(hand)
        # Back onto rotations: "set" steps multiply by G^T as the inverse, so float error would
        # compound over repeated solves of the same arm.
        chain = self.descendants(clav)
        self.G[:, chain] = roma.special_procrustes(self.G[:, chain])
        return err

    def pole_within_limit(self, up: int, lo: int, end: int, target: torch.Tensor, pole: torch.Tensor,
                          turns_deg=(-45.0, 45.0, -90.0, 90.0, -135.0, 135.0)) -> torch.Tensor:
        """Where the elbow toward `pole` would turn the upper arm past its limit (hand high, by
        the ear or overhead), swing the pole about the shoulder-target line to the nearest
        direction that keeps the upper arm within it (else the one turning it least)."""
        limit = math.radians(joint_limit_deg(JOINT_NAMES[up])) - LIMIT_MARGIN
        saved = self.G.clone()
        self.solve_two_bone(up, lo, end, target, pole)
        best = self.joint_angle(up)
        over = best > limit
        if not bool(over.any()):
            self.G = saved
            return pole
        axis = unit(target - self.positions_of(up)[0])
        chosen = pole.clone()
        for deg in turns_deg:
            cand = axis_rotation(axis, torch.full(axis.shape[:-1], math.radians(deg))) @ pole[..., None]
            self.G = saved.clone()
            self.solve_two_bone(up, lo, end, target, cand[..., 0])
            a = self.joint_angle(up)
            better = over & (a < best)
            chosen = torch.where(better[:, None], cand[..., 0], chosen)
            best = torch.where(better, a, best)
            over = over & (best > limit)
        self.G = saved
        return chosen

    def joint_angle(self, joint: int) -> torch.Tensor:
        """Angle (F,) of the joint's rotation relative to its parent (= its local angle from rest)."""
        return _angle(self.G[:, self.body.parents[joint]].transpose(-1, -2) @ self.G[:, joint])

    def reach_with_clavicle(self, clav: int, up: int, lo: int, end: int, target: torch.Tensor) -> None:
        """Turn the clavicle so the shoulder moves toward a target the arm alone falls short of
        (protraction when reaching ahead, depression when reaching low): the least turn that
        brings it within reach, up to CLAVICLE_REACH_MAX. Starts from the clavicle at rest on its
        parent, so solving again (or for the hand it achieved) gives the same pose."""
        self.rotate_subtree(clav, self.G[:, self.body.parents[clav]] @ self.G[:, clav].transpose(-1, -2))
        c, shoulder0 = self.positions_of(clav, up)
        length = (self.rest_pos[lo] - self.rest_pos[up]).norm() + (self.rest_pos[end] - self.rest_pos[lo]).norm()
        reach = 0.99 * length  # inside the two-bone solver's own 0.995
        short = (target - shoulder0).norm(dim=-1) > reach  # (F,)
        if not bool(short.any()):
            return
        a, b = shoulder0 - c, target - c
        axis = unit(torch.linalg.cross(a, b))
        full = torch.arccos((unit(a) * unit(b)).sum(-1).clamp(-1, 1))
        lo_t, hi_t = torch.zeros_like(full), full.clamp(max=CLAVICLE_REACH_MAX)
        for _ in range(20):  # bisection: the distance to the target falls as the shoulder turns toward it
            mid = 0.5 * (lo_t + hi_t)
            shoulder = c + (roma.rotvec_to_rotmat(axis * mid[:, None]) @ a[..., None])[..., 0]
            ok = (target - shoulder).norm(dim=-1) <= reach
            hi_t, lo_t = torch.where(ok, mid, hi_t), torch.where(ok, lo_t, mid)
        self.rotate_subtree(clav, axis_rotation(axis, torch.where(short, hi_t, torch.zeros_like(hi_t))))
        self.clamp_joint(clav)

    def clamp_joint(self, joint: int) -> None:
        """Scale the joint's rotation relative to its parent down to its limit, keeping the axis.
        The parent-relative rotation has the same angle as the local rotation from rest."""
        limit = math.radians(joint_limit_deg(JOINT_NAMES[joint])) - LIMIT_MARGIN
        g_parent = self.G[:, self.body.parents[joint]]
        v = roma.rotmat_to_rotvec(g_parent.transpose(-1, -2) @ self.G[:, joint])  # (F, 3)
        scale = (limit / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)
        if bool((scale >= 1).all()):
            return
        target = g_parent @ roma.rotvec_to_rotmat(v * scale)
        self.rotate_subtree(joint, target @ self.G[:, joint].transpose(-1, -2))

    def solve_leg(self, side: str, ankle_target: torch.Tensor, foot_rot: torch.Tensor, pole: torch.Tensor) -> torch.Tensor:
        s = SIDE_SUFFIX[side]
        th, ca, ft = (JOINT_INDEX[f"{n}_{s}"] for n in ("thigh", "calf", "foot"))
        err = self.solve_two_bone(th, ca, ft, ankle_target, pole)
        self.rotate_subtree(ft, foot_rot @ self.world_rotation(ft).transpose(-1, -2))
        return err


def _angle(rot: torch.Tensor) -> torch.Tensor:
    """Rotation angle of rot (..., 3, 3)."""
    return torch.arccos(((rot.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))


def _twist_angle(rot: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """Angle of the twist of rot (..., 3, 3) about axis (..., 3) (swing-twist decomposition)."""
    q = roma.rotmat_to_unitquat(rot)  # xyzw
    proj = (q[..., :3] * axis).sum(-1)
    return 2 * torch.atan2(proj, q[..., 3])
