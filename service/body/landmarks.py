"""Body landmarks that later parts need, defined once on the template mesh.

Each point landmark is a weighted set of mesh vertices, so it follows the skin for any shape and
pose. Face and foot points come from Anny's own COCO keypoint regressor; the mouth, chest, palms
and fingertips are picked by geometric rules on the default-shape rest mesh (deterministic).
Hand frames (palm normal, finger direction, thumb direction) are computed from joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from service.body.model import BodyModel, RestBody
from service.body.shape import body_shape_vector
from service.body.skeleton import FINGER_NAMES, JOINT_INDEX, SIDE_SUFFIX, SIDES

SPARSE_HAND_VERTICES = 300


@dataclass
class Landmarks:
    points: dict[str, tuple[torch.Tensor, torch.Tensor]]  # name -> (vertex ids (K,), weights (K,))
    hand_vertices: dict[str, torch.Tensor]  # side -> every vertex of the hand (ids)
    hand_vertices_sparse: dict[str, torch.Tensor]  # side -> ~300 vertices spread over the hand

    def position(self, name: str, vertices: torch.Tensor) -> torch.Tensor:
        """vertices (..., V, 3) of the full mesh -> (..., 3)."""
        ids, w = self.points[name]
        return (vertices[..., ids, :] * w[:, None]).sum(-2)

    def skin_points(
        self, body: BodyModel, rest: RestBody, world: torch.Tensor, names: list[str]
    ) -> torch.Tensor:
        """Skin only the vertices the named landmarks need: (B, ..., len(names), 3)."""
        ids = torch.cat([self.points[n][0] for n in names])
        verts = body.skin(rest, world, ids)
        out, start = [], 0
        for n in names:
            k = len(self.points[n][0])
            out.append((verts[..., start:start + k, :] * self.points[n][1][:, None]).sum(-2))
            start += k
        return torch.stack(out, -2)


def hand_frame(world: torch.Tensor, side: str) -> dict[str, torch.Tensor]:
    """Unit axes of a hand from joint transforms (..., J, 4, 4): palm normal (out of the palm),
    finger direction (wrist to middle knuckle), thumb direction (little-finger side to index side)."""
    s = SIDE_SUFFIX[side]
    p = world[..., :3, 3]
    wrist = p[..., JOINT_INDEX[f"hand_{s}"], :]
    finger = _unit(p[..., JOINT_INDEX[f"middle_01_{s}"], :] - wrist)
    across = p[..., JOINT_INDEX[f"index_01_{s}"], :] - p[..., JOINT_INDEX[f"pinky_01_{s}"], :]
    across = _unit(across - (across * finger).sum(-1, keepdim=True) * finger)
    # Right-hand rule: the left palm faces finger x thumb-side, the right palm the opposite.
    normal = torch.linalg.cross(finger, across) if side == "left" else torch.linalg.cross(across, finger)
    return {"wrist": wrist, "normal": normal, "finger": finger, "thumb": across}


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def compute_landmarks(body: BodyModel) -> Landmarks:
    rest = body.rest(body_shape_vector(None, body.shape_params))  # the body's default shape
    verts = rest.vertices[0]  # (V, 3)
    world = rest.bone_poses  # rest pose = identity local rotations
    joints = world[0, :, :3, 3]
    dominant = body.skin_weights.argmax(1)  # (V,)
    points: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    # A backend may name its keypoints by vertex id (SMPL-X: service/body/smplx_backend.py).
    coco = getattr(body, "keypoint_vertices", None) or _coco_keypoints(body)
    for name, label in [("nose", "nose"), ("eye_l", "left_eye"), ("eye_r", "right_eye"),
                        ("ear_l", "left_ear"), ("ear_r", "right_ear"), ("heel_l", "left_heel"),
                        ("heel_r", "right_heel"), ("toe_l", "left_big_toe"), ("toe_r", "right_big_toe")]:
        points[name] = coco[label]

    nose = (verts[points["nose"][0]] * points["nose"][1][:, None]).sum(0)
    midline = verts[:, 0].abs() < 0.006
    # Mouth: the front of the lips, on the midline 2.5-4.5 cm below the nose tip.
    band = midline & (verts[:, 1] < nose[1] - 0.025) & (verts[:, 1] > nose[1] - 0.045)
    points["mouth"] = _frontmost(verts, band)
    # Chest: the sternum, on the midline halfway between spine_03 and the neck.
    chest_y = 0.5 * (joints[JOINT_INDEX["spine_03"], 1] + joints[JOINT_INDEX["neck_01"], 1])
    band = midline & ((verts[:, 1] - chest_y).abs() < 0.01)
    points["chest"] = _frontmost(verts, band)

    # Foot contact points: the back and front of each sole (the lowest centimetre of the foot).
    for s in ("l", "r"):
        foot = torch.isin(dominant, torch.tensor([JOINT_INDEX[f"foot_{s}"], JOINT_INDEX[f"ball_{s}"]]))
        sole = foot & (verts[:, 1] < verts[foot, 1].min() + 0.01)
        ids = torch.nonzero(sole)[:, 0]
        order = torch.argsort(verts[ids, 2])
        points[f"sole_heel_{s}"] = (ids[order[:3]], torch.full((3,), 1 / 3))
        points[f"sole_toe_{s}"] = (ids[order[-3:]], torch.full((3,), 1 / 3))

    hands, sparse = {}, {}
    for side in SIDES:
        s = SIDE_SUFFIX[side]
        frame = {k: v[0] for k, v in hand_frame(world, side).items()}
        hand_bones = [JOINT_INDEX[f"hand_{s}"]] + [
            JOINT_INDEX[f"{f}_{i:02d}_{s}"] for f in FINGER_NAMES for i in (1, 2, 3)
        ]
        hand_ids = torch.nonzero(torch.isin(dominant, torch.tensor(hand_bones)))[:, 0]
        hands[side] = hand_ids
        # Palm centre: the palm skin over the midpoint between wrist and middle knuckle.
        centre = 0.5 * (frame["wrist"] + joints[JOINT_INDEX[f"middle_01_{s}"]])
        d = verts[hand_ids] - centre
        along = d @ frame["normal"]
        lateral = (d - along[:, None] * frame["normal"]).norm(dim=1)
        ok = (lateral < 0.012) & (along > 0)
        cand = hand_ids[ok][torch.argsort(-along[ok])[:4]]
        points[f"palm_{s}"] = (cand, torch.full((len(cand),), 1.0 / len(cand)))
        for f in FINGER_NAMES:
            j3, j2 = JOINT_INDEX[f"{f}_03_{s}"], JOINT_INDEX[f"{f}_02_{s}"]
            seg = _unit(joints[j3] - joints[j2])
            ids = torch.nonzero(dominant == j3)[:, 0]
            tip = ids[torch.argmax((verts[ids] - joints[j3]) @ seg)]
            points[f"tip_{f}_{s}"] = (tip[None], torch.ones(1))
        sparse[side] = _farthest_point_sampling(verts[hand_ids], SPARSE_HAND_VERTICES, hand_ids)
    points.update(getattr(body, "landmark_vertices", {}))  # a backend's own vertex ids win
    return Landmarks(points=points, hand_vertices=hands, hand_vertices_sparse=sparse)


def _frontmost(verts: torch.Tensor, mask: torch.Tensor, k: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    ids = torch.nonzero(mask)[:, 0]
    ids = ids[torch.argsort(-verts[ids, 2])[:k]]
    return ids, torch.full((len(ids),), 1.0 / len(ids))


def _coco_keypoints(body: BodyModel) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    import anny

    reg = anny.KeypointsRegressor.coco(body.backend_module)
    out = {}
    for label, w in zip(reg.labels, reg.regression_weights.float()):
        ids = torch.nonzero(w > 1e-4)[:, 0]
        out[label] = (ids, w[ids] / w[ids].sum())
    return out


def _farthest_point_sampling(points: torch.Tensor, n: int, ids: torch.Tensor) -> torch.Tensor:
    """Deterministic FPS from the point nearest the centroid; returns the chosen ids."""
    n = min(n, len(points))
    chosen = [int(torch.argmin((points - points.mean(0)).norm(dim=1)))]
    dist = (points - points[chosen[0]]).norm(dim=1)
    for _ in range(n - 1):
        i = int(torch.argmax(dist))
        chosen.append(i)
        dist = torch.minimum(dist, (points - points[i]).norm(dim=1))
    return ids[torch.tensor(sorted(chosen))]
