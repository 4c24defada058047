"""The grasp initialiser: the full-body pose at the moment of grasp, from body shape, object,
placement and hand(s). It replaces the ground-truth seed frames the authors' code needs.

Steps: turn the object about its vertical axis so that the chosen grasp site faces the hand;
place the palm on the site (palm centre, palm normal and thumb direction from the site); lean
the trunk and bend the knees just enough for the arm to reach (feet stay planted); solve the arm
in closed form; close each finger until it touches the surface (no penetration). Deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from service.body.landmarks import Landmarks, hand_frame
from service.body.model import BodyModel, RestBody
from service.body.skeleton import FINGER_JOINTS_L, FINGER_JOINTS_R, FINGER_NAMES, JOINT_INDEX, SIDE_SUFFIX, SIDES
from service.geometry import MeshQuery
from service.ik import PoseBuilder, align, axis_rotation, unit

LATERAL = {"left": 1.0, "right": -1.0}  # +X is the character's left
# Per-finger flexion share of the three joints, and the largest first-joint flexion (radians).
FLEX_SHARE = (1.0, 1.15, 0.85)
FLEX_MAX = math.radians(95)
THUMB_FLEX_MAX = math.radians(60)
EXTEND_MAX = math.radians(25)  # how far a finger may open back from straight


@dataclass
class Placement:
    """Where the object stands: its base centre in the world, and its turn about +Y (radians)."""

    position: torch.Tensor  # (3,)
    yaw: float = 0.0


@dataclass
class HandGrasp:
    side: str
    site: object  # service.objects GraspSite
    hand_in_object: torch.Tensor  # (4, 4) the hand joint's transform in the object frame
    finger_rotations: torch.Tensor  # (15, 3, 3) local rotations of this hand's finger joints
    finger_joints: list[int]


@dataclass
class GraspPose:
    rotations: torch.Tensor  # (J, 3, 3) local rotations relative to rest
    root: torch.Tensor  # (3,) Root joint world position
    object_pose: torch.Tensor  # (4, 4) object frame -> world
    hands: dict[str, HandGrasp]
    lean: float  # trunk lean used to reach (radians)
    knee_drop: float  # pelvis lowering (m)
    reach_error: float  # m, worst over the grasping hands
    metrics: dict[str, float] = field(default_factory=dict)


def hand_constants(body: BodyModel, rest: RestBody, landmarks: Landmarks, side: str) -> dict[str, torch.Tensor]:
    """The palm's normal, thumb direction and centre in the hand joint's own frame."""
    s = SIDE_SUFFIX[side]
    hand = JOINT_INDEX[f"hand_{s}"]
    world = rest.bone_poses  # rest pose
    frame = {k: v[0] for k, v in hand_frame(world, side).items()}
    p = rest.bone_poses[0, hand, :3, :3]
    palm = landmarks.position(f"palm_{s}", rest.vertices[0])
    return {
        "normal": p.T @ frame["normal"],
        "thumb": p.T @ frame["thumb"],
        "palm": p.T @ (palm - frame["wrist"]),
    }


def hand_rotation_for_site(consts: dict, palm_normal: torch.Tensor, thumb_dir: torch.Tensor) -> torch.Tensor:
    """World rotation of the hand joint that puts the palm's normal and thumb side on the site's."""
    return align(consts["normal"], consts["thumb"], palm_normal, thumb_dir)


def object_pose(placement: Placement) -> torch.Tensor:
    t = torch.eye(4)
    t[:3, :3] = axis_rotation(torch.tensor([0.0, 1.0, 0.0]), torch.tensor(placement.yaw))
    t[:3, 3] = placement.position
    return t


# The service's default table: 0.8 m high for a body whose pelvis stands 0.93 m high (scaled with
# the body, so a child reaches it as an adult does), 0.35 m in front of the pelvis.
TABLE_HEIGHT_PER_PELVIS_HEIGHT = 0.8 / 0.93
TABLE_DISTANCE = 0.35


def default_placement(rest: RestBody, lateral: float = 0.0, table_height: float | None = None,
                      distance: float = TABLE_DISTANCE) -> Placement:
    """A table in front of the character: the object's base on it, `distance` in front of the pelvis,
    `lateral` to its left (+x); the table's height scales with the body's unless given."""
    pelvis = rest.bone_poses[0, JOINT_INDEX["pelvis"], :3, 3]
    height = TABLE_HEIGHT_PER_PELVIS_HEIGHT * float(pelvis[1]) if table_height is None else table_height
    return Placement(torch.tensor([float(pelvis[0]) + lateral, height, float(pelvis[2]) + distance]))


def choose_sites(obj, hands: tuple[str, ...]) -> dict[str, object]:
    out = {}
    for side in hands:
        own = [s for s in obj.sites if s.hand == side]
        anyhand = [s for s in obj.sites if s.hand == "any"]
        out[side] = (own or anyhand or list(obj.sites))[0]
    return out


def face_site_yaw(site, side: str, placement_pos: torch.Tensor, shoulder: torch.Tensor) -> float:
    """Turn the object so the site's palm normal points the way the hand approaches."""
    n = torch.as_tensor(np.asarray(site.palm_normal, dtype=np.float32))
    if abs(float(n[1])) > 0.8:  # a top grasp: point the thumb toward the body's midline-forward
        ref = torch.as_tensor(np.array(site.thumb_dir, dtype=np.float32))
        want = unit(torch.tensor([-LATERAL[side] * 0.6, 0.0, 0.8]))
    else:
        ref = n
        d = placement_pos - shoulder
        want = unit(torch.tensor([float(d[0]), 0.0, float(d[2])]))
    return math.atan2(float(want[0]), float(want[2])) - math.atan2(float(ref[0]), float(ref[2]))


def elbow_pole(side: str) -> torch.Tensor:
    """Elbows point down, a little out and back."""
    return unit(torch.tensor([LATERAL[side] * 0.6, -1.0, -0.25]))


class GraspInitialiser:
    def __init__(self, body: BodyModel, landmarks: Landmarks) -> None:
        self.body, self.landmarks = body, landmarks
        self._queries: dict[str, MeshQuery] = {}
        # Per (shape, object, sites): the palm back-off and the closed fingers (placement-free).
        self._backoff: dict[tuple, dict[str, float]] = {}
        self._fingers: dict[tuple, tuple[torch.Tensor, list[int]]] = {}

    def clear_caches(self) -> None:
        """Forget the back-offs and finger closures (they are reused across placements, so a
        batch job that must not depend on its order clears them per item)."""
        self._backoff.clear()
        self._fingers.clear()

    def mesh_query(self, obj) -> MeshQuery:
        """Signed-distance queries in the object's own frame, built once per object."""
        if obj.name not in self._queries:
            self._queries[obj.name] = MeshQuery(torch.as_tensor(obj.mesh.vertices, dtype=torch.float32),
                                                torch.as_tensor(obj.mesh.faces, dtype=torch.long))
        return self._queries[obj.name]

    def __call__(self, rest: RestBody, obj, placement: Placement | None = None,
                 hands: tuple[str, ...] = ("right",), yaw: float | None = None) -> GraspPose:
        placement = placement or default_placement(rest)
        sites = choose_sites(obj, hands)
        shoulder = rest.bone_poses[0, JOINT_INDEX[f"upperarm_{SIDE_SUFFIX[hands[0]]}"], :3, 3]
        if yaw is None:
            yaw = self.choose_yaw(rest, sites, placement,
                                  face_site_yaw(sites[hands[0]], hands[0], placement.position, shoulder))
        placement = Placement(placement.position, yaw)
        t_obj = object_pose(placement)
        targets = self.hand_targets(rest, sites, t_obj)
        # Back the palm off along its normal until the open hand does not penetrate the object.
        # The hand-object relation depends only on shape, object and site: cache the back-off.
        key = (tuple(round(v, 6) for v in rest.shape[0].tolist()), obj.name,
               tuple((side, site.name) for side, site in sites.items()))
        backoff = self._backoff.get(key, {side: 0.0 for side in sites})
        for attempt in range(4):
            shifted = {side: (w - n * backoff[side], r) for side, (w, r, n) in targets.items()}
            pb, lean, drop, err = self._reach(rest, shifted)
            if key in self._backoff:
                break
            pen = self.open_hand_penetration(rest, pb.world(), obj, t_obj, list(targets))
            if all(p < 1e-3 for p in pen.values()) or attempt == 3:
                self._backoff[key] = backoff
                break
            backoff = {side: backoff[side] + (pen[side] + 5e-4 if pen[side] >= 1e-3 else 0.0) for side in sites}
        rotations = pb.local_rotations()[0]
        hand_grasps = {}
        world = pb.world()  # (1, J, 4, 4)
        for side, site in sites.items():
            fkey = key + (side,)
            if fkey not in self._fingers:
                self._fingers[fkey] = self.close_fingers(rest, world, side, obj, t_obj)
            fingers, joints = self._fingers[fkey]
            rotations[joints] = fingers
            hand = JOINT_INDEX[f"hand_{SIDE_SUFFIX[side]}"]
            hand_in_obj = torch.linalg.inv(t_obj) @ world[0, hand]
            hand_grasps[side] = HandGrasp(side, site, hand_in_obj, fingers, joints)
        g = GraspPose(rotations=rotations, root=pb.root[0].clone(), object_pose=t_obj,
                      hands=hand_grasps, lean=lean, knee_drop=drop, reach_error=err)
        g.metrics = self.contact_metrics(rest, g, obj)
        return g

    def hand_targets(self, rest: RestBody, sites: dict, t_obj: torch.Tensor) -> dict:
        """Per side: wrist target, hand world rotation and palm normal, from the sites;
        t_obj (..., 4, 4) may carry a batch of candidate object poses."""
        targets = {}
        for side, site in sites.items():
            consts = hand_constants(self.body, rest, self.landmarks, side)
            r_obj = t_obj[..., :3, :3]
            n_w = r_obj @ torch.as_tensor(np.array(site.palm_normal, dtype=np.float32))
            t_w = r_obj @ torch.as_tensor(np.array(site.thumb_dir, dtype=np.float32))
            palm_w = t_obj[..., :3, 3] + r_obj @ torch.as_tensor(np.array(site.position, dtype=np.float32))
            h_rot = hand_rotation_for_site(consts, n_w, t_w)
            targets[side] = (palm_w - h_rot @ consts["palm"], h_rot, n_w)
        return targets

    def choose_yaw(self, rest: RestBody, sites: dict, placement: Placement, yaw0: float) -> float:
        """Turn the object so the grasp is comfortable: among yaws around `yaw0`, the one whose
        reach needs the least trunk lean and forearm / wrist rotation."""
        yaws = yaw0 + torch.linspace(-math.radians(100), math.radians(100), 9)
        leans = torch.linspace(0.0, math.radians(50), 11)
        yy, ll = torch.meshgrid(yaws, leans, indexing="ij")
        yy, ll = yy.reshape(-1), ll.reshape(-1)
        t_obj = torch.stack([object_pose(Placement(placement.position, float(y))) for y in yaws])
        targets = self.hand_targets(rest, sites, t_obj.repeat_interleave(len(leans), 0))
        lowest = min(float(t[0][:, 1].min()) for t in targets.values())
        pb = self.trunk_builder(rest, ll, self._knee_drop(rest, lowest))
        cost = 0.5 * ll
        for side, (wrist, h_rot, _) in targets.items():
            err = pb.solve_arm(side, wrist, h_rot, elbow_pole(side).expand(len(ll), 3))
            cost = cost + 10.0 * (err > 2e-3) + 50.0 * err
        local = pb.local_rotations()
        for side in targets:
            for name in ("lowerarm", "hand"):
                d = local[:, JOINT_INDEX[f"{name}_{SIDE_SUFFIX[side]}"]]
                cost = cost + torch.arccos(((d.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
        return float(yy[int(torch.argmin(cost))])

    def _knee_drop(self, rest: RestBody, lowest_wrist: float) -> float:
        hip_y = float(rest.bone_poses[0, JOINT_INDEX["pelvis"], 1, 3])
        return min(0.15, max(0.0, (hip_y - 0.05 - lowest_wrist) * 0.5))

    # ---- trunk + arm ----------------------------------------------------------------------
    def _reach(self, rest: RestBody, targets: dict) -> tuple[PoseBuilder, float, float, float]:
        """Try trunk leans (and knee bends for low targets) together; keep the least that reaches."""
        leans = torch.linspace(0.0, math.radians(50), 21)
        drop = self._knee_drop(rest, min(float(t[0][1]) for t in targets.values()))
        pb = self.trunk_builder(rest, leans, drop)
        err = torch.zeros(len(leans))
        for side, (wrist, h_rot) in targets.items():
            e = pb.solve_arm(side, wrist.expand(len(leans), 3), h_rot.expand(len(leans), 3, 3),
                             elbow_pole(side).expand(len(leans), 3))
            err = torch.maximum(err, e)
        ok = torch.nonzero(err < 2e-3)
        i = int(ok[0, 0]) if len(ok) else int(torch.argmin(err))
        best = self.trunk_builder(rest, leans[i:i + 1], drop)
        for side, (wrist, h_rot) in targets.items():
            best.solve_arm(side, wrist[None], h_rot[None], elbow_pole(side)[None])
        for side in SIDES:
            if side not in targets:
                relax_arm(best, side)
        return best, float(leans[i]), drop, float(err[i])

    def trunk_builder(self, rest: RestBody, leans: torch.Tensor, drop: float) -> PoseBuilder:
        """Lean the spine forward by `leans` (F,), the hips back to balance, knees bent by `drop`."""
        pb = PoseBuilder(self.body, rest, len(leans))
        pose_trunk(pb, lean=leans, drop=torch.full_like(leans, drop), hip_back=0.12 * torch.sin(leans))
        return pb

    def open_hand_penetration(self, rest, world, obj, t_obj, sides) -> dict[str, float]:
        """Deepest penetration (m) of each open hand's vertices into the object."""
        to_obj = torch.linalg.inv(t_obj)
        out = {}
        for side in sides:
            v = self.body.skin(rest, world, self.palm_vertices(side))[0]
            sd = self.mesh_query(obj).signed_distance(v @ to_obj[:3, :3].T + to_obj[:3, 3], max_distance=0.005)
            out[side] = float((-sd).clamp_min(0).max())
        return out

    def palm_vertices(self, side: str) -> torch.Tensor:
        """The sparse hand vertices on the palm and the thumb's base (not the curling fingers)."""
        s = SIDE_SUFFIX[side]
        ids = self.landmarks.hand_vertices_sparse[side]
        dominant = self.body.skin_weights[ids].argmax(1)
        keep = torch.isin(dominant, torch.tensor([JOINT_INDEX[f"hand_{s}"], JOINT_INDEX[f"thumb_01_{s}"]]))
        return ids[keep]

    # ---- fingers --------------------------------------------------------------------------
    def close_fingers(self, rest: RestBody, world: torch.Tensor, side: str, obj, t_obj: torch.Tensor,
                      steps: int = 14) -> tuple[torch.Tensor, list[int]]:
        """Flex each finger until it touches the object: (15, 3, 3) local rotations, joint ids."""
        s = SIDE_SUFFIX[side]
        query = self.mesh_query(obj)
        to_obj = torch.linalg.inv(t_obj)
        joints, rotations = [], []
        frame = {k: v[0] for k, v in hand_frame(world, side).items()}
        sparse = self.landmarks.hand_vertices_sparse[side]
        dominant = self.body.skin_weights[sparse].argmax(1)
        for f in FINGER_NAMES:
            ids = [JOINT_INDEX[f"{f}_{i:02d}_{s}"] for i in (1, 2, 3)]
            axes = [self.flex_axis(world[0], j, c, frame["normal"]) for j, c in zip(ids, ids[1:] + [None])]
            vert_ids = sparse[torch.isin(dominant, torch.tensor(ids))]  # this finger's share of the ~300
            theta_max = THUMB_FLEX_MAX if f == "thumb" else FLEX_MAX
            # Candidate flexions at once (frames = candidates), from a little extension (a finger
            # lying along a convex or thin object would otherwise start inside it) to full flexion;
            # keep the largest before the first that penetrates (a finger cannot pass through).
            thetas = torch.linspace(-EXTEND_MAX, theta_max, steps)
            rots = torch.stack([axis_rotation(a.expand(steps, 3), thetas * k) for a, k in zip(axes, FLEX_SHARE)], 1)
            pen = self._finger_penetration(rest, world, ids, rots, vert_ids, query, to_obj)
            free = pen > -1e-3
            blocked = torch.nonzero(~free)
            if not free[0]:  # inside even when extended: the least penetrating candidate
                last = int(torch.argmax(pen))
            elif len(blocked):
                last = int(blocked[0, 0]) - 1
            else:
                last = steps - 1
            # Refine between the last free and the first blocked candidate.
            lo, hi = float(thetas[last]), float(thetas[min(last + 1, steps - 1)])
            fine = torch.linspace(lo, hi, 8)
            rots_f = torch.stack([axis_rotation(a.expand(8, 3), fine * k) for a, k in zip(axes, FLEX_SHARE)], 1)
            pen_f = self._finger_penetration(rest, world, ids, rots_f, vert_ids, query, to_obj)
            ok = torch.nonzero(pen_f > -1e-3)
            k = int(ok[-1, 0]) if len(ok) else 0
            joints += ids
            rotations.append(rots_f[k])
        return torch.cat(rotations), joints

    def flex_axis(self, world: torch.Tensor, joint: int, child: int | None, palm_normal: torch.Tensor) -> torch.Tensor:
        """The local axis about which a positive rotation curls the finger toward the palm."""
        if child is None:  # the last phalanx: along the bone from its parent
            seg = world[joint, :3, 3] - world[self.body.parents[joint], :3, 3]
        else:
            seg = world[child, :3, 3] - world[joint, :3, 3]
        k = unit(torch.linalg.cross(seg, palm_normal))
        return world[joint, :3, :3].T @ k

    def _finger_penetration(self, rest, world, ids, rots, vert_ids, query: MeshQuery, to_obj) -> torch.Tensor:
        """Most negative signed distance of the finger's vertices per candidate (C,)."""
        c = rots.shape[0]
        d = torch.eye(3).expand(c, self.body.num_joints, 3, 3).clone()
        # Keep the rest of the hand as in `world`: recover its local rotations from the world pose.
        local = local_from_world(self.body, rest, world[0])
        d[:] = local
        d[:, ids] = rots
        w = self.body.forward_kinematics(rest, d[None], world[0, 0, :3, 3].expand(1, c, 3))
        v = self.body.skin(rest, w, vert_ids)[0]  # (C, n, 3)
        v = v @ to_obj[:3, :3].T + to_obj[:3, 3]
        return query.signed_distance(v, max_distance=0.005).min(-1).values

    # ---- quality --------------------------------------------------------------------------
    def contact_metrics(self, rest: RestBody, g: GraspPose, obj) -> dict[str, float]:
        world = self.body.forward_kinematics(rest, g.rotations[None], g.root[None])
        to_obj = torch.linalg.inv(g.object_pose)
        out = {"reach_error_mm": 1000 * g.reach_error}
        for side in g.hands:
            v = self.body.skin(rest, world, self.landmarks.hand_vertices_sparse[side])[0]
            sd = self.mesh_query(obj).signed_distance(v @ to_obj[:3, :3].T + to_obj[:3, 3], max_distance=0.01)
            out[f"{side}_contact_mm"] = 1000 * float(sd.abs().min())
            out[f"{side}_penetration_mm"] = 1000 * float((-sd).clamp_min(0).max())
            out[f"{side}_touching_vertices"] = int((sd.abs() < 0.005).sum())
        return out


def local_from_world(body: BodyModel, rest: RestBody, world: torch.Tensor) -> torch.Tensor:
    """Local rotations relative to rest (J, 3, 3) from world transforms (J, 4, 4)."""
    parents = torch.tensor([max(p, 0) for p in body.parents])
    w = world[:, :3, :3]
    rel = w[parents].transpose(-1, -2) @ w
    rel[0] = w[0]
    return rest.local[0, :, :3, :3].transpose(-1, -2) @ rel


def pose_trunk(pb: PoseBuilder, lean: torch.Tensor, drop: torch.Tensor, hip_back: torch.Tensor,
               yaw: torch.Tensor | None = None, side_bend: torch.Tensor | None = None,
               lateral: torch.Tensor | None = None) -> None:
    """Trunk posture for F frames, feet planted: the root lowers by `drop` and moves back by
    `hip_back`, the spine leans forward by `lean` (spread over pelvis and spine), legs re-solved."""
    f = pb.frames
    x, y = torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0])
    feet = {s: pb.positions()[:, JOINT_INDEX[f"foot_{SIDE_SUFFIX[s]}"]].clone() for s in SIDES}
    foot_rot = {s: pb.world_rotation(JOINT_INDEX[f"foot_{SIDE_SUFFIX[s]}"]).clone() for s in SIDES}
    lateral = torch.zeros(f) if lateral is None else lateral
    pb.root = pb.root + torch.stack([lateral, -drop, -hip_back], 1)
    yaw = torch.zeros(f) if yaw is None else yaw
    side_bend = torch.zeros(f) if side_bend is None else side_bend
    share = {"pelvis": 0.35, "spine_01": 0.2, "spine_02": 0.25, "spine_03": 0.2}
    yaw_share = {"pelvis": 0.3, "spine_01": 0.2, "spine_02": 0.25, "spine_03": 0.25}
    for name in ("pelvis", "spine_01", "spine_02", "spine_03"):
        r = axis_rotation(x.expand(f, 3), lean * share[name])
        r = axis_rotation(y.expand(f, 3), yaw * yaw_share[name]) @ r
        r = axis_rotation(torch.tensor([0.0, 0.0, 1.0]).expand(f, 3), side_bend * share[name]) @ r
        # The pelvis turns the legs too; they are re-solved below so the feet stay planted.
        pb.rotate_subtree(JOINT_INDEX[name], r)
    knee_pole = torch.tensor([0.0, 0.0, 1.0])
    for s in SIDES:
        pole = knee_pole + torch.tensor([LATERAL[s] * 0.15, 0.0, 0.0])
        pb.solve_leg(s, feet[s], foot_rot[s], pole.expand(f, 3))


def relax_arm(pb: PoseBuilder, side: str, sway: torch.Tensor | None = None) -> None:
    """The idle arm hangs beside the thigh, palm toward it, elbow slightly bent."""
    f = pb.frames
    s = SIDE_SUFFIX[side]
    pos = pb.positions()
    shoulder = pos[:, JOINT_INDEX[f"upperarm_{s}"]]
    pelvis_rot = pb.world_rotation(JOINT_INDEX["pelvis"]) @ pb.P[JOINT_INDEX["pelvis"]].T
    offset = torch.tensor([LATERAL[side] * 0.06, -0.50, 0.06])
    wrist = shoulder + (pelvis_rot @ offset)
    if sway is not None:
        wrist = wrist + sway
    # Palm toward the thigh (medial), fingers down, thumb forward.
    normal = pelvis_rot @ torch.tensor([-LATERAL[side], 0.0, 0.0])
    thumb = pelvis_rot @ torch.tensor([0.0, 0.0, 1.0])
    consts = _hand_consts_from_builder(pb, side)
    h_rot = align(consts["normal"], consts["thumb"], normal, thumb)
    pb.solve_arm(side, wrist, h_rot, unit(torch.tensor([LATERAL[side] * 0.3, -0.2, -1.0])).expand(f, 3))


def _hand_consts_from_builder(pb: PoseBuilder, side: str) -> dict[str, torch.Tensor]:
    s = SIDE_SUFFIX[side]
    hand = JOINT_INDEX[f"hand_{s}"]
    frame = {k: v[0] for k, v in hand_frame(pb.rest.bone_poses, side).items()}
    p = pb.P[hand]
    return {"normal": p.T @ frame["normal"], "thumb": p.T @ frame["thumb"]}


def finger_ids(side: str) -> list[int]:
    """The hand's 15 finger joints, in FINGER_JOINTS order (thumb to pinky, base to tip)."""
    return [JOINT_INDEX[n] for n in (FINGER_JOINTS_L if side == "left" else FINGER_JOINTS_R)]


def relaxed_fingers(body: BodyModel, rest: RestBody, side: str, curl_deg: float = 18.0) -> torch.Tensor:
    """A relaxed free hand, each finger joint curled a little toward the palm: (15, 3, 3) local
    rotations in `finger_ids` order. The idle hand of the training data and of the runtime."""
    world = rest.bone_poses[0]
    normal = hand_frame(rest.bone_poses, side)["normal"][0]
    out = []
    for j in finger_ids(side):
        child = j + 1 if j + 1 < len(body.parents) and body.parents[j + 1] == j else None
        seg = world[child, :3, 3] - world[j, :3, 3] if child is not None else world[j, :3, 3] - world[body.parents[j], :3, 3]
        axis = world[j, :3, :3].T @ unit(torch.linalg.cross(seg, normal))
        out.append(axis_rotation(axis, torch.tensor(math.radians(curl_deg))))
    return torch.stack(out)
