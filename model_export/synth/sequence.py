"""One synthetic take: from the grasp, through the intent's beats, to a full-body motion.

Order of construction (all batched over frames): trunk posture (lean from the grasp's reach
back to upright, knees, weight shift) -> head look-at -> body anchors (mouth, eyes, ears, chest)
-> the object's path (beats on minimum-jerk profiles + wiggles) -> the holding hand(s) follow
the object rigidly (arm IK, within the joint limits) -> where two hands hold, the path moves to
where both achieved hands agree -> the idle arm hangs and sways -> fingers (grasp closure,
relaxed curl) -> the object pose is re-derived from the achieved hand(s), so it is rigid in them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import roma
import torch

from model_export.synth.choreography import Beat, Take
from service.body.landmarks import Landmarks
from service.body.model import BodyModel, RestBody
from service.body.skeleton import JOINT_INDEX, SIDE_SUFFIX, SIDES
from service.grasp import (
    LATERAL, GraspInitialiser, GraspPose, Placement, elbow_pole, finger_ids, hand_constants,
    hand_rotation_for_site, pose_trunk, relax_arm, relaxed_fingers,
)
from service.ik import PoseBuilder, axis_rotation, unit

FULL_FPS = 30.0
KEY_FPS = 8.0
KEYFRAMES = 15
DURATION = (KEYFRAMES - 1) / KEY_FPS  # 1.75 s from the grasp
REACH_S = 0.7  # offhand: the taker's reach in and the giver's withdrawal
X, Y, Z = torch.eye(3)


@dataclass
class Style:
    """Per-subject style, constant within a subject."""

    speed: float = 1.0  # >1 reaches the beats earlier
    amplitude: float = 1.0
    sway: float = 0.01  # idle-hand sway (m)
    elbow_out: float = 0.6
    # Per take: where the idle hand hangs (m, world, from the relaxed pose) and the sway's rate
    # and phase, so that two takes of one pair do not share the free arm's motion.
    idle_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sway_rate: float = 1.0
    sway_phase: float = 0.0


def min_jerk(s: torch.Tensor) -> torch.Tensor:
    s = s.clamp(0, 1)
    return s**3 * (10 - 15 * s + 6 * s**2)


def beat_time(beat: Beat, style: Style) -> float:
    """Seconds from the grasp: the beat's fraction of its part, reached earlier at a faster tempo."""
    return (beat.part + min(1.0, beat.at / style.speed)) * DURATION


def beat_weights(beats: list[Beat], t: torch.Tensor, style: Style) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For each time: index of the beat before, after, and the min-jerk blend between them."""
    times = torch.tensor([beat_time(b, style) if i else 0.0 for i, b in enumerate(beats)])
    after = torch.searchsorted(times, t, right=True).clamp(1, len(beats) - 1)
    before = after - 1
    span = (times[after] - times[before]).clamp_min(1e-6)
    s = min_jerk((t - times[before]) / span)
    return before, after, s


def envelope(t: torch.Tensor, start: float, end: float, fade: float = 0.12) -> torch.Tensor:
    return ((t - start) / fade).clamp(0, 1) * ((end - t) / fade).clamp(0, 1)


class TakeBuilder:
    def __init__(self, body: BodyModel, landmarks: Landmarks, grasp: GraspInitialiser) -> None:
        self.body, self.landmarks, self.grasp = body, landmarks, grasp

    def build(self, rest: RestBody, obj, take: Take, placement: Placement, style: Style,
              rng: np.random.Generator, times: torch.Tensor) -> dict[str, torch.Tensor]:
        """times (F,) seconds from the grasp -> per-frame arrays (rotations, root, object, contact)."""
        giver = take.hands[0]
        grasp_hands = take.hands if take.switch is None else (giver,)
        g = self.grasp(rest, obj, placement, hands=grasp_hands)
        f = len(times)
        pb = PoseBuilder(self.body, rest, f)
        pb.times = times  # one motion: the arm IK keeps its choices continuous over it
        self._trunk(pb, g, take, times, rng)
        obj_rot0 = g.object_pose[:3, :3]
        use = torch.as_tensor(obj.points["use"], dtype=torch.float32)
        centre = torch.as_tensor(obj.mesh.bounds.mean(0), dtype=torch.float32)
        stature = float(rest.vertices[0, :, 1].max())
        # Pass 1 with the head looking ahead, then look at the object and recompute the path.
        anchors = self._anchors(pb, g)
        path = self._object_path(take, anchors, g, obj_rot0, use, centre, times, style, stature)
        self._head(pb, take, path, centre, times, style)
        anchors = self._anchors(pb, g)
        path = self._object_path(take, anchors, g, obj_rot0, use, centre, times, style, stature)

        holding = torch.zeros(f, 2, dtype=torch.bool)
        if take.switch is None:
            holds = {side: g.hands[side].hand_in_object for side in take.hands}
            for side in take.hands:
                holding[:, SIDES.index(side)] = True

            def solve(p):
                for side in take.hands:
                    self._follow(pb, side, p, holds[side])

            path = self._agree(pb, path, solve, holds, holding.all(1), times)
            fingers = {side: g.hands[side].finger_rotations for side in take.hands}
            for side in SIDES:
                if side not in take.hands:
                    self._idle(pb, side, path, times, style, take.assisting, centre)
        else:
            fingers, path = self._offhand(pb, rest, obj, g, take, path, times, holding)
        rotations = pb.local_rotations()
        for side in SIDES:
            ids = finger_ids(side)
            if side in fingers:
                held = holding[:, SIDES.index(side)]
                rotations[:, ids] = blend_fingers(relaxed_fingers(self.body, rest, side), fingers[side], held, times)
            else:
                rotations[:, ids] = relaxed_fingers(self.body, rest, side)
        world = self.body.forward_kinematics(rest, rotations[None], pb.root[None])[0]
        obj_pose = self._object_from_hands(world, g, holding)
        return {"rotations": rotations, "root": pb.root.clone(), "object_pose": obj_pose,
                "contact": holding.float(), "world": world, "grasp": g, "path": path}

    # ---- trunk and head -------------------------------------------------------------------
    def _trunk(self, pb: PoseBuilder, g: GraspPose, take: Take, t: torch.Tensor, rng) -> None:
        rise = min_jerk(t / (0.35 * DURATION))
        peak = math.radians(take.trunk_lean) * min_jerk((t - take.lean_from * DURATION) / (0.35 * DURATION))
        lean = g.lean * (1 - rise) + peak + math.radians(3.0) * rise  # at t = 0 exactly the grasp posture
        drop = g.knee_drop * (1 - rise)
        shift_side = LATERAL[take.hands[0]] * 0.015 * min_jerk(t / DURATION)
        # Weight shifts a little toward the working side; the feet stay planted.
        pose_trunk(pb, lean=lean, drop=drop, hip_back=0.12 * torch.sin(lean), lateral=shift_side)

    def _head(self, pb: PoseBuilder, take: Take, path, centre, t, style: Style) -> None:
        """Neck and head turn to what the hands do; explicit head pitch from the beats."""
        pos = pb.positions()
        head = pos[:, JOINT_INDEX["head"]]
        target = path["translation"] + (path["rotation"] @ centre)
        before, after, s = beat_weights(take.beats, t, style)
        modes = [b.look for b in take.beats]
        look_obj = torch.tensor([1.0 if m == "object" else 0.0 for m in modes])
        w_obj = look_obj[before] * (1 - s) + look_obj[after] * s
        receiver = head + torch.tensor([0.0, -0.1, 1.0])
        look_rec = torch.tensor([1.0 if m == "receiver" else 0.0 for m in modes])
        w_rec = look_rec[before] * (1 - s) + look_rec[after] * s
        d = unit(target - head) * w_obj[:, None] + unit(receiver - head) * w_rec[:, None]
        d = d + Z * (1 - w_obj - w_rec)[:, None]
        d = unit(d)
        yaw = torch.atan2(d[:, 0], d[:, 2]).clamp(-1.0, 1.0)
        pitch = torch.asin(-d[:, 1]).clamp(-0.5, 0.7)  # + looks down
        bp = torch.tensor([b.head_pitch for b in take.beats])
        pitch = pitch - torch.deg2rad(bp[before] * (1 - s) + bp[after] * s)
        for name, share in (("neck_01", 0.4), ("head", 0.6)):
            r = axis_rotation(Y.expand(pb.frames, 3), yaw * share) @ axis_rotation(X.expand(pb.frames, 3), pitch * share)
            pb.rotate_subtree(JOINT_INDEX[name], r)

    def _anchors(self, pb: PoseBuilder, g: GraspPose) -> dict[str, torch.Tensor]:
        world = pb.world()[None]
        names = ["mouth", "eye_l", "eye_r", "ear_l", "ear_r", "chest"]
        p = self.landmarks.skin_points(self.body, pb.rest, world, names)[0]  # (F, 6, 3)
        eyes = 0.5 * (p[:, 1] + p[:, 2])
        grasp = g.object_pose[:3, 3].expand(pb.frames, 3)
        return {"mouth": p[:, 0], "eyes": eyes, "ear_l": p[:, 3], "ear_r": p[:, 4], "chest": p[:, 5],
                "grasp": grasp, "aside": grasp, "meet": p[:, 5] + torch.tensor([0.0, -0.1, 0.0]),
                "overhead": eyes + torch.tensor([0.0, 0.15, 0.0]),
                "wrist_other": p[:, 5] + torch.tensor([0.0, -0.15, 0.0])}

    # ---- the object's path ----------------------------------------------------------------
    def _object_path(self, take: Take, anchors, g: GraspPose, rot0, use, centre, t, style: Style, stature: float):
        # Offsets were written for a 1.62 m adult: scale them with the subject's stature.
        scale = stature / 1.62
        keys_p, keys_r = [], []
        start = anchors["grasp"]  # where the object stands at the start of the beat's part
        for i, b in enumerate(take.beats):
            k = int(torch.argmin((t - beat_time(b, style)).abs()))
            if b.part and not take.beats[i - 1].part:  # a chained take's main part: from where the lead left it
                start = keys_p[-1].expand_as(start)
            rot = rot0
            if b.face:
                rot = face_body(rot0, use)
            if b.across:
                rot = face_across(rot0, use)
            if b.tilt is not None:
                axis, deg = b.tilt
                rot = axis_rotation(torch.tensor(axis, dtype=torch.float32), torch.tensor(math.radians(deg))) @ rot
            if b.wrist_dir is not None:
                wrist = g.hands[take.hands[0]].hand_in_object[:3, 3]
                rot = turn_onto(rot @ (wrist - use), torch.tensor(b.wrist_dir)) @ rot
            offset = torch.tensor(b.offset) * scale
            if b.anchor in ("grasp", "aside"):
                pos = start[k] + offset
                if i == 0:
                    rot, pos = rot0, g.object_pose[:3, 3]
            else:
                name = b.anchor
                if name == "ear":
                    name = "ear_l" if b.offset[0] > 0 else "ear_r"
                pos = anchors[name][k] + offset - rot @ use
            keys_p.append(pos)
            keys_r.append(rot)
        keys_p, keys_r = torch.stack(keys_p), torch.stack(keys_r)
        before, after, s = beat_weights(take.beats, t, style)
        pos = keys_p[before] * (1 - s[:, None]) + keys_p[after] * s[:, None]
        q = roma.rotmat_to_unitquat(keys_r)
        rot = roma.unitquat_to_rotmat(_slerp(q[before], q[after], s))
        for w in take.wiggles:
            t0, t1 = (w.part + w.start) * DURATION, (w.part + w.end) * DURATION
            env = envelope(t, t0, t1) * style.amplitude
            phase = torch.sin(2 * math.pi * w.hz * (t - t0))
            axis = unit(torch.tensor(w.axis, dtype=torch.float32))
            if w.kind == "translate":
                pos = pos + (env * phase * w.amplitude)[:, None] * axis
            else:
                r = axis_rotation(axis.expand(len(t), 3), env * phase * math.radians(w.amplitude))
                c = pos + rot @ centre  # rotate about the object's centre
                rot = r @ rot
                pos = c - rot @ centre
        return {"translation": pos, "rotation": rot}

    # ---- arms -----------------------------------------------------------------------------
    def _follow(self, pb: PoseBuilder, side: str, path, hand_in_obj: torch.Tensor) -> None:
        w_hand = world_hand(path, hand_in_obj)
        pb.solve_arm(side, w_hand[:, :3, 3], w_hand[:, :3, :3], elbow_pole(side).expand(pb.frames, 3))

    def _agree(self, pb: PoseBuilder, path, solve, holds: dict, both: torch.Tensor, t: torch.Tensor,
               rounds: int = 6, tol: float = 5e-4, fade: float = 0.2):
        """Pose the arms with solve(path); where both hands hold (both: (F,) bool) and they do not
        both reach, move the object to the pose midway between where each achieved hand would have
        it, and pose again, until the two agree within tol metres. The correction fades in and out
        over `fade` seconds around the two-handed frames, so the path has no jump, and in from
        the grasp (t = 0), which both hands reach by construction."""
        for _ in range(rounds):
            solve(path)
            if len(holds) < 2 or not bool(both.any()):
                return path
            world = pb.world()
            implied = [world[:, hand_joint(side)] @ torch.linalg.inv(h) for side, h in holds.items()]
            gap = (implied[0][:, :3, 3] - implied[1][:, :3, 3]).norm(dim=-1)[both]
            if float(gap.max()) < tol:
                return path
            mean = mean_pose(implied[0], implied[1])
            # Weight 1 on the two-handed frames, falling to 0 within `fade` seconds of them.
            near = (t[:, None] - t[both][None]).abs().min(1)
            w = (1 - near.values / fade).clamp(0, 1) * (t / fade).clamp(0, 1)  # the grasp frame stays
            src = torch.nonzero(both)[:, 0][near.indices]  # nearest two-handed frame
            d_t = (mean[src, :3, 3] - path["translation"][src]) * w[:, None]
            d_r = mean[src, :3, :3] @ path["rotation"][src].transpose(-1, -2)
            q = roma.rotmat_to_unitquat(d_r)
            d_r = roma.unitquat_to_rotmat(_slerp(torch.tensor([0.0, 0.0, 0.0, 1.0]).expand_as(q), q, w))
            path = {"translation": path["translation"] + d_t, "rotation": d_r @ path["rotation"]}
        solve(path)
        return path

    def _idle(self, pb: PoseBuilder, side: str, path, t, style: Style, assisting: bool, centre) -> None:
        w, ph = style.sway_rate * t, style.sway_phase
        sway = style.sway * torch.stack([torch.sin(1.3 * w + ph), 0.3 * torch.sin(0.9 * w + 1 + ph), torch.sin(0.7 * w + 2 + ph)], 1)
        sway = sway + torch.tensor(style.idle_offset)
        if not assisting:
            relax_arm(pb, side, sway)
            return
        # The free hand works on the object: palm toward it, a few centimetres off its side.
        relax_arm(pb, side, sway)
        rest_wrist = pb.positions()[:, JOINT_INDEX[f"hand_{SIDE_SUFFIX[side]}"]].clone()
        c = path["translation"] + path["rotation"] @ centre
        near = c + torch.tensor([LATERAL[side] * 0.07, 0.0, -0.02])
        w = min_jerk((t - 0.15 * DURATION) / (0.3 * DURATION))[:, None]
        wrist = rest_wrist * (1 - w) + near * w
        consts = hand_constants(self.body, pb.rest, self.landmarks, side)
        n = unit(c - wrist)
        h_rot = hand_rotation_for_site(consts, n, Y.expand_as(n))
        pb.solve_arm(side, wrist, h_rot, elbow_pole(side).expand(pb.frames, 3))

    def _offhand(self, pb, rest, obj, g: GraspPose, take: Take, path, t, holding):
        giver, taker = take.hands
        both_from, release = (x * DURATION for x in take.switch)
        gi_site = g.hands[giver].site
        k_meet = int(torch.argmin((t - both_from).abs()))
        taker_site = self._taker_site(pb, obj, gi_site, taker, path, k_meet)
        holds = {giver: g.hands[giver].hand_in_object,
                 taker: hand_in_object_for_site(self.body, rest, self.landmarks, taker, taker_site)}
        # Taker: idle, then reaches in before both_from; giver: holds, then withdraws after release.
        relax_arm(pb, taker)
        relax_arm(pb, giver)
        idle = {side: pb.world()[:, hand_joint(side)] for side in (taker, giver)}
        # 0.7 s each way: a hand may turn half a turn to meet the object, and over less it
        # would spin faster than the data check's continuity allows.
        reach = {taker: min_jerk((t - (both_from - REACH_S)) / REACH_S), giver: 1 - min_jerk((t - release) / REACH_S)}

        def solve(p):
            for side in (taker, giver):
                held_w, idle_w, a = world_hand(p, holds[side]), idle[side], reach[side]
                wrist = idle_w[:, :3, 3] * (1 - a[:, None]) + held_w[:, :3, 3] * a[:, None]
                qi, qh = roma.rotmat_to_unitquat(idle_w[:, :3, :3]), roma.rotmat_to_unitquat(held_w[:, :3, :3])
                rot = roma.unitquat_to_rotmat(_slerp(qi, qh, a))
                pb.solve_arm(side, wrist, rot, elbow_pole(side).expand(pb.frames, 3))

        holding[:, SIDES.index(giver)] = t < release
        holding[:, SIDES.index(taker)] = t >= both_from
        path = self._agree(pb, path, solve, holds, holding.all(1), t)
        # Close the taker's fingers where its hand meets the object (at the handover).
        world = pb.world()[k_meet:k_meet + 1]
        t_obj = torch.eye(4)
        t_obj[:3, :3], t_obj[:3, 3] = path["rotation"][k_meet], path["translation"][k_meet]
        fingers_t, _ = self.grasp.close_fingers(rest, world, taker, obj, t_obj)
        g.hands[taker] = type(g.hands[giver])(taker, taker_site, holds[taker], fingers_t, finger_ids(taker))
        return {giver: g.hands[giver].finger_rotations, taker: fingers_t}, path

    def _taker_site(self, pb: PoseBuilder, obj, giver_site, taker: str, path, k: int):
        """The receiving hand's site: among the object's other sites and the giver's site turned
        about the vertical axis, the one its arm reaches with the least forearm and wrist turn."""
        cands = candidate_sites(obj, giver_site, taker)
        c = len(cands)
        trial = PoseBuilder(self.body, pb.rest, c)
        trial.G, trial.root = pb.G[k:k + 1].repeat(c, 1, 1, 1), pb.root[k:k + 1].repeat(c, 1)
        t_obj = torch.eye(4)
        t_obj[:3, :3], t_obj[:3, 3] = path["rotation"][k], path["translation"][k]
        hands = torch.stack([t_obj @ hand_in_object_for_site(self.body, pb.rest, self.landmarks, taker, s) for s in cands])
        err = trial.solve_arm(taker, hands[:, :3, 3], hands[:, :3, :3], elbow_pole(taker).expand(c, 3))
        local = trial.local_rotations()
        cost = 50.0 * err
        for name in ("lowerarm", "hand"):
            d = local[:, JOINT_INDEX[f"{name}_{SIDE_SUFFIX[taker]}"]]
            cost = cost + torch.arccos(((d.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
        return cands[int(torch.argmin(cost))]

    def _object_from_hands(self, world, g: GraspPose, holding) -> torch.Tensor:
        """The object rigid in the achieved holding hand; midway between the two when both hold."""
        implied = {side: world[:, hand_joint(side)] @ torch.linalg.inv(g.hands[side].hand_in_object)
                   for side in SIDES if side in g.hands}
        sides = [s for s in SIDES if s in implied]
        out = implied[sides[0]].clone()
        if len(sides) == 2:
            held_l, held_r = holding[:, 0], holding[:, 1]
            out = torch.where(held_r[:, None, None] & ~held_l[:, None, None], implied["right"], implied["left"])
            both = held_l & held_r
            out[both] = mean_pose(implied["left"][both], implied["right"][both])
        out[:, :3, :3] = roma.special_procrustes(out[:, :3, :3])  # exactly orthonormal after the products
        return out


FINGER_FADE = 0.25  # seconds: fingers close as the hand arrives and open as it leaves


def blend_fingers(relaxed: torch.Tensor, closed: torch.Tensor, held: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(F, 15, 3, 3) finger rotations: the grasp closure where the hand holds (held: (F,) bool),
    relaxed away from it, and between the two within FINGER_FADE seconds of a held frame (a
    hand that lets go or takes hold in one frame would snap its fingers by 90 degrees)."""
    f = len(t)
    if not bool(held.any()):
        return relaxed.expand(f, -1, -1, -1).clone()
    near = (t[:, None] - t[held][None]).abs().min(1).values
    w = (1 - near / FINGER_FADE).clamp(0, 1)[:, None].expand(f, relaxed.shape[0])
    q0 = roma.rotmat_to_unitquat(relaxed).expand(f, -1, -1)
    q1 = roma.rotmat_to_unitquat(closed).expand(f, -1, -1)
    mid = roma.unitquat_to_rotmat(_slerp(q0, q1, w))
    return torch.where(held[:, None, None, None], closed, mid)


def _slerp(q0: torch.Tensor, q1: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    from service.body.rotations import slerp_quat

    return slerp_quat(q0, q1, s)


def hand_joint(side: str) -> int:
    return JOINT_INDEX[f"hand_{SIDE_SUFFIX[side]}"]


def mean_pose(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The rigid transform midway between a and b (..., 4, 4)."""
    out = a.clone()
    out[..., :3, 3] = 0.5 * (a[..., :3, 3] + b[..., :3, 3])
    qa, qb = roma.rotmat_to_unitquat(a[..., :3, :3]), roma.rotmat_to_unitquat(b[..., :3, :3])
    out[..., :3, :3] = roma.unitquat_to_rotmat(_slerp(qa, qb, torch.full(qa.shape[:-1], 0.5)))
    return out


def world_hand(path, hand_in_obj: torch.Tensor) -> torch.Tensor:
    f = path["translation"].shape[0]
    t = torch.eye(4).expand(f, 4, 4).clone()
    t[:, :3, :3], t[:, :3, 3] = path["rotation"], path["translation"]
    return t @ hand_in_obj


def turn_onto(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The least rotation (3, 3) taking direction a onto direction b."""
    a, b = unit(a), unit(b)
    axis = torch.linalg.cross(a, b)
    return axis_rotation(axis, torch.atan2(axis.norm(), (a * b).sum()))


def face_body(rot0: torch.Tensor, use: torch.Tensor) -> torch.Tensor:
    """Turn the object about +Y so that its use point faces the body (-Z, toward the person)."""
    u = rot0 @ use
    if abs(float(u[0])) + abs(float(u[2])) < 1e-4:
        return rot0
    return _turn_use_to(rot0, u, math.pi, limit=math.pi / 2)  # the wrist turns at most a quarter turn


def face_across(rot0: torch.Tensor, use: torch.Tensor) -> torch.Tensor:
    """Turn the object about +Y so that its use point points straight to the side it is on
    (+X or -X): a flute held across the face, its mouthpiece at the lips."""
    u = rot0 @ use
    return _turn_use_to(rot0, u, math.pi / 2 if float(u[0]) >= 0 else -math.pi / 2)


def _turn_use_to(rot0: torch.Tensor, u: torch.Tensor, want: float, limit: float = math.pi) -> torch.Tensor:
    """rot0 turned about +Y so that the use direction u (world) has yaw `want` (at most `limit`)."""
    turn = want - math.atan2(float(u[0]), float(u[2]))
    turn = math.atan2(math.sin(turn), math.cos(turn))
    turn = max(-limit, min(limit, turn))
    return axis_rotation(Y, torch.tensor(turn)) @ rot0


def candidate_sites(obj, giver_site, side: str) -> list:
    """Sites the receiving hand may take: the object's other sites for that hand, and the giver's
    site turned about the object's vertical axis by a quarter, half and three-quarter turn."""
    from dataclasses import replace

    out = [s for s in obj.sites if s is not giver_site and s.hand in (side, "any")]
    for deg in (90, 180, 270):
        r = axis_rotation(Y, torch.tensor(math.radians(deg))).numpy()
        out.append(replace(giver_site, name=f"{giver_site.name}_turned{deg}", hand=side,
                           position=r @ np.asarray(giver_site.position), palm_normal=r @ np.asarray(giver_site.palm_normal),
                           thumb_dir=r @ np.asarray(giver_site.thumb_dir)))
    return out


def hand_in_object_for_site(body, rest, landmarks, side: str, site) -> torch.Tensor:
    """The hand joint's transform in the object frame when its palm sits on the site."""
    consts = hand_constants(body, rest, landmarks, side)
    n = torch.as_tensor(np.array(site.palm_normal, dtype=np.float32))
    th = torch.as_tensor(np.array(site.thumb_dir, dtype=np.float32))
    rot = hand_rotation_for_site(consts, n, th)
    pos = torch.as_tensor(np.array(site.position, dtype=np.float32)) - rot @ consts["palm"]
    out = torch.eye(4)
    out[:3, :3], out[:3, 3] = rot, pos
    return out
