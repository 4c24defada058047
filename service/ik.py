"""Analytic inverse kinematics on the body model, batched over frames.

A pose is held as world *offset* rotations G_c (one per joint): the joint's world rotation is
W_c = G_c P_c, P_c being its rest world rotation. Then the local rotation relative to rest is
D_c = P_c^T (G_parent^T G_c) P_c, so setting a joint's world orientation never needs its
parent's local frame. Arms and legs are two-bone chains solved in closed form with a pole
vector; the hand's twist is shared between forearm and wrist.

A builder whose frames are instants of one motion (`times` set) chooses the elbow's swing and the
forearm's twist share as one smooth path over the motion (a shortest path over a grid of
choices, each frame's choice within a turn rate of its neighbour's), so the arm never flips
between solutions from one frame to the next. Without `times` the frames are independent
candidates (the grasp's trial leans, the runtime's samples) and each is solved on its own.
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch

from service.body.model import BodyModel, RestBody
from service.body.skeleton import JOINT_INDEX, JOINT_NAMES, SIDE_SUFFIX, joint_limit_deg

LIMIT_MARGIN = math.radians(2.0)  # clamp a little inside the limits the dataset check counts
CLAVICLE_REACH_MAX = math.radians(20.0)  # how far the shoulder girdle helps an arm that falls short
ELBOW_FLEX_MAX = math.radians(150.0)  # elbow bend from straight
FOREARM_TWIST_SHARE = 0.75  # the forearm's part of a hand's twist about it by preference (the wrist: the rest)
# Tracked (time-ordered) choices: a grid of candidates and how fast the choice may move. 12 degrees
# per 1/30 s keeps the arm's joints far below the data check's 30 degrees per frame.
TRACK_GRID = math.radians(4.0)
TRACK_RATE = math.radians(12.0) * 30.0  # radians per second
# Costs per radian (the preference, e.g. no swing, weighs 1): past a limit that moves the hand
# (upper arm, forearm), a step beyond the rate, past the wrist's limit (the hand turns less,
# the object with it), any move. A jump costs more than turning the hand a little less.
TRACK_W_LIMIT, TRACK_W_JUMP, TRACK_W_WRIST, TRACK_W_MOVE = 1000.0, 300.0, 10.0, 0.2
# A gripping hand the wrist limit leaves turned off its grip: the elbow swings, smallest first.
HOLD_SWINGS_DEG = (15.0, -15.0, 30.0, -30.0, 45.0, -45.0, 60.0, -60.0, 90.0, -90.0)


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


def swing_rotation(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The least rotation (..., 3, 3) taking direction a (..., 3) onto direction b."""
    cross = torch.linalg.cross(a, b)
    return axis_rotation(cross, torch.atan2(cross.norm(dim=-1), (a * b).sum(-1)))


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
        self.times: torch.Tensor | None = None  # (F,) seconds, when the frames are one motion

    def time_order(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(frame indices in time order, seconds since the previous of them) or None."""
        if self.times is None:
            return None
        t = self.times.double().numpy()
        order = np.argsort(t, kind="stable")
        return order, np.diff(t[order], prepend=t[order[0]])

    # ---- bookkeeping --------------------------------------------------------------------
    def world_rotation(self, joint: int) -> torch.Tensor:  # (F, 3, 3)
        return self.G[:, joint] @ self.P[joint]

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
        elbow, wrist = self._bend(upper, lower, end, s, target, pole, max_bend)
        g_up, g_lo = self._bone_offsets(upper, lower, end, s, elbow, wrist)
        self.rotate_subtree(upper, g_up @ self.G[:, upper].transpose(-1, -2))
        self.rotate_subtree(lower, g_lo @ self.G[:, lower].transpose(-1, -2))
        return (wrist - target).norm(dim=-1)

    def _bend(self, upper: int, lower: int, end: int, s, target, pole, max_bend):
        """Elbow and wrist positions (..., 3) for the root at s and a pole direction (broadcast)."""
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
        return s + a[..., None] * u + r[..., None] * perp, s + d[..., None] * u

    def _bone_offsets(self, upper: int, lower: int, end: int, s, elbow, wrist):
        """World offsets of the upper and lower bone: rest (bone direction, bend normal) onto the new."""
        e0, w0, s0 = self.rest_pos[lower], self.rest_pos[end], self.rest_pos[upper]
        n0 = unit(torch.linalg.cross(e0 - s0, w0 - e0))
        n = unit(torch.linalg.cross(elbow - s, wrist - elbow))
        return align(e0 - s0, n0, elbow - s, n), align(w0 - e0, n0, wrist - elbow, n)

    def solve_arm(
        self, side: str, wrist_target: torch.Tensor, hand_rot: torch.Tensor, pole: torch.Tensor,
        forearm_twist_share: float = FOREARM_TWIST_SHARE, shortest_twist: bool = False,
    ) -> torch.Tensor:
        """Wrist to wrist_target (F, 3), hand world rotation hand_rot (F, 3, 3), within the joint
        limits: the shoulder girdle helps a short reach, forearm and wrist are clamped, so the hand
        may end short of its target or turned less (the caller sees it in the achieved pose).
        shortest_twist: share the twist about the forearm the short way round (within a half
        turn). Off, the share follows the quaternion's sign, up to two turns, which the dataset's
        arms were made with (and `test_solving_for_the_achieved_hand_gives_it_back` relies on);
        on, for frames solved one by one (the two-hand grip), the forearm never spins when the
        wanted twist passes the half turn between frames."""
        s = SIDE_SUFFIX[side]
        clav, up, lo, hand = (JOINT_INDEX[f"{n}_{s}"] for n in ("clavicle", "upperarm", "lowerarm", "hand"))
        self.reach_with_clavicle(clav, up, lo, hand, wrist_target)
        track = self.time_order()
        if track is None:
            pole = self.pole_within_limit(up, lo, hand, wrist_target, pole)
        else:
            pole = self.pole_tracked(up, lo, hand, wrist_target, pole, track)
        err = self.solve_two_bone(up, lo, hand, wrist_target, pole, max_bend=ELBOW_FLEX_MAX)
        if bool((self.joint_angle(up) > math.radians(joint_limit_deg(JOINT_NAMES[up])) - LIMIT_MARGIN).any()):
            self.clamp_joint(up, track)  # no elbow direction keeps it within its limit: the hand falls short
            err = (self.positions_of(hand)[0] - wrist_target).norm(dim=-1)
        # Share the twist about the forearm axis between forearm and wrist; where the wrist would
        # pass its limit the forearm takes more of it (so solving for an achieved hand gives it back).
        p_lo, p_hand = self.positions_of(lo, hand)
        axis = unit(p_hand - p_lo)
        rel = hand_rot @ self.world_rotation(hand).transpose(-1, -2)  # world rotation still needed
        twist = _twist_angle(rel, axis)
        if shortest_twist:
            twist = torch.atan2(torch.sin(twist), torch.cos(twist))
        g_hand = hand_rot @ self.P[hand].T  # the hand's world offset rotation wanted
        # (a hair above the clamp value, so that a clamped hand counts as within when solved again)
        limits = (math.radians(joint_limit_deg(JOINT_NAMES[lo])) - LIMIT_MARGIN + 1e-4,
                  math.radians(joint_limit_deg(JOINT_NAMES[hand])) - LIMIT_MARGIN + 1e-4)
        g_upper = self.G[:, self.body.parents[lo]]
        if track is None:
            turn = _twist_share(axis, twist, g_upper, self.G[:, lo], g_hand, limits, forearm_twist_share)
        else:
            turn = _twist_tracked(axis, twist, g_upper, self.G[:, lo], g_hand, limits, forearm_twist_share, track)
        self.rotate_subtree(lo, axis_rotation(axis, turn))
        self.clamp_joint(lo, track)
        self.rotate_subtree(hand, hand_rot @ self.world_rotation(hand).transpose(-1, -2))
        self.clamp_joint(hand, track)
        # Back onto rotations: "set" steps multiply by G^T as the inverse, so float error would
        # compound over repeated solves of the same arm.
        chain = self.descendants(clav)
        self.G[:, chain] = roma.special_procrustes(self.G[:, chain])
        return err

    def solve_arm_holding(self, side: str, wrist_target: torch.Tensor, hand_rot: torch.Tensor, pole: torch.Tensor,
                          swings_deg=HOLD_SWINGS_DEG, tolerance: float = math.radians(1.0)) -> torch.Tensor:
        """solve_arm (the twist the short way) for a hand that must keep its grip: where the wrist limit leaves the hand
        turned off `hand_rot` by over `tolerance` (the forearm points so that the hand would bend
        past its limit), the elbow swings about the shoulder-target line, the smallest swing in
        `swings_deg` order that brings the hand within tolerance (else the one leaving it least
        off). Frames whose hand lands are solved once, on `pole`. Returns the hand's angle off
        hand_rot (F,) in radians."""
        up, hand = JOINT_INDEX[f"upperarm_{SIDE_SUFFIX[side]}"], JOINT_INDEX[f"hand_{SIDE_SUFFIX[side]}"]
        saved = self.G.clone()
        axis = unit(wrist_target - self.positions_of(up)[0])
        self.solve_arm(side, wrist_target, hand_rot, pole, shortest_twist=True)
        best = _angle(self.world_rotation(hand).transpose(-1, -2) @ hand_rot)
        if not bool((best > tolerance).any()):
            return best
        chosen = self.G.clone()
        for deg in swings_deg:
            self.G = saved.clone()
            swung = axis_rotation(axis, torch.full(axis.shape[:-1], math.radians(deg))) @ pole[..., None]
            self.solve_arm(side, wrist_target, hand_rot, swung[..., 0], shortest_twist=True)
            err = _angle(self.world_rotation(hand).transpose(-1, -2) @ hand_rot)
            better = (best > tolerance) & (err < best - 1e-4)
            chosen[better], best[better] = self.G[better], err[better]
            if not bool((best > tolerance).any()):
                break
        self.G = chosen
        return best

    def touch_up_arm(self, side: str, wrist_target: torch.Tensor, hand_rot: torch.Tensor, pole: torch.Tensor,
                     forearm_twist_share: float = FOREARM_TWIST_SHARE) -> None:
        """An arm whose hand is already near wrist_target (F, 3) and hand_rot (F, 3, 3): the upper
        arm and the forearm swing (the least rotation, each keeping its roll) onto the two-bone
        solution's elbow (toward `pole`) and wrist, the forearm takes its share of the hand's
        remaining twist about it, the wrist the rest, both clamped to their limits. Every step is
        continuous in its inputs, so consecutive frames stay as smooth as their inputs (a fresh
        `solve_arm` per frame may pick another elbow side or twist share)."""
        s = SIDE_SUFFIX[side]
        up, lo, hand = (JOINT_INDEX[f"{n}_{s}"] for n in ("upperarm", "lowerarm", "hand"))
        (shoulder,) = self.positions_of(up)
        elbow, wrist = self._bend(up, lo, hand, shoulder, wrist_target, pole, ELBOW_FLEX_MAX)
        (e,) = self.positions_of(lo)
        self.rotate_subtree(up, swing_rotation(e - shoulder, elbow - shoulder))
        e, w = self.positions_of(lo, hand)
        self.rotate_subtree(lo, swing_rotation(w - e, wrist - e))
        e, w = self.positions_of(lo, hand)
        axis = unit(w - e)
        twist = _twist_angle(hand_rot @ self.world_rotation(hand).transpose(-1, -2), axis)
        self.rotate_subtree(lo, axis_rotation(axis, forearm_twist_share * torch.atan2(twist.sin(), twist.cos())))
        self.clamp_joint(lo)
        self.rotate_subtree(hand, hand_rot @ self.world_rotation(hand).transpose(-1, -2))
        self.clamp_joint(hand)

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

    def pole_tracked(self, up: int, lo: int, end: int, target: torch.Tensor, pole: torch.Tensor,
                     track: tuple[np.ndarray, np.ndarray]) -> torch.Tensor:
        """pole_within_limit for the frames of one motion: the pole swung about the shoulder-target
        line by an angle that follows one smooth path over the motion (no swing where the upper
        arm is within its limit at rest on `pole`, else the least that keeps it within, turning no
        faster than TRACK_RATE), never a fresh pick per frame."""
        limit = math.radians(joint_limit_deg(JOINT_NAMES[up])) - LIMIT_MARGIN
        (s,) = self.positions_of(up)
        g_par = self.G[:, self.body.parents[up]][:, None]
        if not bool((self._upper_angle(up, lo, end, s, target, pole[:, None], g_par) > limit).any()):
            return pole
        n = int(math.pi / TRACK_GRID)
        turns = torch.arange(-n, n + 1, dtype=torch.float32) * TRACK_GRID  # 0 among them
        f, k = len(target), len(turns)
        u = unit(target - s)[:, None].expand(f, k, 3)
        cand = (axis_rotation(u, turns.expand(f, k)) @ pole[:, None, :, None])[..., 0]  # (F, K, 3)
        a = self._upper_angle(up, lo, end, s[:, None], target[:, None], cand, g_par)
        cost = TRACK_W_LIMIT * (a - limit).clamp_min(0) + turns.abs()
        pick = smooth_choice(cost.double().numpy(), turns.expand(f, k).double().numpy(), track)
        return cand[torch.arange(f), torch.as_tensor(pick)]

    def _upper_angle(self, up: int, lo: int, end: int, s, target, pole, g_par) -> torch.Tensor:
        """The upper arm's angle from rest (...,) were the elbow bent toward `pole` (broadcast)."""
        elbow, wrist = self._bend(up, lo, end, s, target, pole, ELBOW_FLEX_MAX)
        g_up, _ = self._bone_offsets(up, lo, end, s, elbow, wrist)
        return _angle(g_par.transpose(-1, -2) @ g_up)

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

    def clamp_joint(self, joint: int, track: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Scale the joint's rotation relative to its parent down to its limit, keeping the axis.
        The parent-relative rotation has the same angle as the local rotation from rest. With a
        time order (`track`), a rotation past the half turn may be clamped the other way round
        (axis reversed), as one smooth path over the motion: where the wanted rotation passes
        the half turn its shortest axis flips, and so would the clamped joint."""
        limit = math.radians(joint_limit_deg(JOINT_NAMES[joint])) - LIMIT_MARGIN
        g_parent = self.G[:, self.body.parents[joint]]
        v = roma.rotmat_to_rotvec(g_parent.transpose(-1, -2) @ self.G[:, joint])  # (F, 3)
        angle = v.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        scale = (limit / angle).clamp(max=1.0)
        if bool((scale >= 1).all()):
            return
        v = v * scale
        if track is not None:
            # The same wanted rotation reached the long way round, clamped: only where it is past
            # the limit anyway (where it is within, the joint takes it exactly).
            other = -v / angle * limit
            over = angle[:, 0] > limit
            err = torch.stack([(angle[:, 0] - limit).clamp_min(0),
                               torch.where(over, 2 * math.pi - angle[:, 0] - limit, torch.full_like(limit * angle[:, 0], 1e6))], 1)
            pick = smooth_choice(err.double().numpy(), torch.stack([v, other], 1).double().numpy(), track)
            v = torch.where(torch.as_tensor(pick)[:, None] == 1, other, v)
        target = g_parent @ roma.rotvec_to_rotmat(v)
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


def _twist_share(axis, twist, g_upper, g_lo, g_hand, limits, preferred: float) -> torch.Tensor:
    """The forearm's part of the twist (F,), each frame on its own: the first share by preference
    that keeps forearm and wrist within their limits (else the forearm)."""
    fore_limit, wrist_limit = limits
    share = torch.zeros_like(twist)
    found = torch.zeros_like(twist, dtype=torch.bool)  # both joints within their limits
    fore_ok_any = torch.zeros_like(found)  # at least the forearm within its limit
    for s_try in (preferred, 0.85, 1.0, 0.6, 0.45, 0.3, 0.15, 0.0):  # by preference
        g_try = axis_rotation(axis, s_try * twist) @ g_lo
        fore_ok = _angle(g_upper.transpose(-1, -2) @ g_try) <= fore_limit
        both = fore_ok & (_angle(g_try.transpose(-1, -2) @ g_hand) <= wrist_limit)
        take = (both & ~found) | (fore_ok & ~found & ~fore_ok_any)
        share = torch.where(take, torch.full_like(twist, s_try), share)
        found, fore_ok_any = found | both, fore_ok_any | fore_ok
    return share * twist


def _twist_tracked(axis, twist, g_upper, g_lo, g_hand, limits, preferred: float,
                   track: tuple[np.ndarray, np.ndarray]) -> torch.Tensor:
    """The forearm's part of the twist (F,) as one smooth path over the motion: near `preferred`
    of the twist, within the forearm's and the wrist's limits (the forearm's first: clamping it
    moves the hand), turning no faster than TRACK_RATE. The path may carry the forearm past the
    half turn where the wrapped twist flips sign, instead of flipping the forearm with it."""
    fore_limit, wrist_limit = limits
    twist = torch.atan2(torch.sin(twist), torch.cos(twist))  # _twist_angle spans two turns (q ~ -q)
    n = int(fore_limit / TRACK_GRID)
    turns = torch.arange(-n, n + 1, dtype=torch.float32) * TRACK_GRID
    f, k = len(twist), len(turns)
    g_try = axis_rotation(axis[:, None].expand(f, k, 3), turns.expand(f, k)) @ g_lo[:, None]
    over_fore = (_angle(g_upper[:, None].transpose(-1, -2) @ g_try) - fore_limit).clamp_min(0)
    over_wrist = (_angle(g_try.transpose(-1, -2) @ g_hand[:, None]) - wrist_limit).clamp_min(0)
    # Where the motion starts (the grasp, reached within the limits by construction) the wrist
    # weighs as much as the other limits, so the first frame gives the grasp back.
    order, dt = track
    w_wrist = torch.full((f, 1), TRACK_W_WRIST)
    w_wrist[torch.as_tensor(order[np.cumsum(dt) == 0])] = TRACK_W_LIMIT
    cost = TRACK_W_LIMIT * over_fore + w_wrist * over_wrist + (turns - preferred * twist[:, None]).abs()
    pick = smooth_choice(cost.double().numpy(), turns.expand(f, k).double().numpy(), track)
    return turns[torch.as_tensor(pick)]


def smooth_choice(cost: np.ndarray, value: np.ndarray, track: tuple[np.ndarray, np.ndarray],
                  rate: float = TRACK_RATE) -> np.ndarray:
    """One choice per frame (F,) out of K: the path over the frames in time order (track: order,
    seconds since the previous) of least total cost: each frame's cost (F, K), plus between
    consecutive frames TRACK_W_MOVE per radian its value (F, K) or (F, K, D) moves and TRACK_W_JUMP per radian
    beyond what `rate` allows in the time between them (a Viterbi pass: the path turns early to
    stay smooth where a per-frame pick would jump)."""
    order, dt = track
    c, v = cost[order], value[order]
    f, k = c.shape
    if v.ndim == 2:
        v = v[..., None]
    acc, back = c[0].copy(), np.zeros((f, k), np.int64)
    for i in range(1, f):
        d = np.linalg.norm(v[i][:, None] - v[i - 1][None, :], axis=-1)  # (now, before)
        total = acc[None, :] + TRACK_W_MOVE * d + TRACK_W_JUMP * np.maximum(d - rate * dt[i], 0.0)
        back[i] = total.argmin(1)
        acc = total[np.arange(k), back[i]] + c[i]
    path = np.empty(f, np.int64)
    path[-1] = int(acc.argmin())
    for i in range(f - 1, 0, -1):
        path[i - 1] = back[i, path[i]]
    out = np.empty(f, np.int64)
    out[order] = path
    return out
