"""`imos data check DIR --json`: is the dataset physically sound and does each take do its intent?

Measured on the full-rate motions. Also used by the evaluation on generated motions
(`measure_sequences`), so that both speak of the same numbers.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import torch

from service.body.rotations import rot6d_to_matrix
from service.body.skeleton import JOINT_INDEX, JOINT_NAMES, SIDES, joint_limit_deg

FACE_TARGETS = {"drink": ("mouth", 0.12), "eat": ("mouth", 0.12), "brush": ("mouth", 0.12),
                "see": ("eyes", 0.15), "takepicture": ("eyes", 0.15), "call": ("ear", 0.12)}


LIMITS_RAD = torch.tensor([math.radians(joint_limit_deg(n)) for n in JOINT_NAMES])
JUMP_DEG = 30.0  # a joint turning further than this in one 1/30 s frame is a jump, not a motion


def max_joint_step_deg(rot: torch.Tensor) -> float:
    """Largest turn (degrees) of any joint's local rotation between consecutive frames of
    rot (F, J, 3, 3): a solver flipping between solutions shows here and nowhere else."""
    if len(rot) < 2:
        return 0.0
    step = rot[:-1].transpose(-1, -2) @ rot[1:]
    cos = ((step.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return math.degrees(float(torch.arccos(cos).max()))


class SequenceMeasurer:
    def __init__(self, body, landmarks) -> None:
        from service.grasp import GraspInitialiser

        self.body, self.landmarks = body, landmarks
        self.queries = GraspInitialiser(body, landmarks)  # its per-object mesh queries

    def measure(self, rot6d, root, obj_t, obj_r6, contact, shape, obj, intent: str, frame_step: int = 2) -> dict:
        """One sequence (arrays over frames) -> per-sequence measures. Continuity is measured on
        every frame (the dataset's 30 fps); the rest on every `frame_step`-th."""
        rot = rot6d_to_matrix(torch.as_tensor(rot6d))
        step_deg = max_joint_step_deg(rot)
        rot = rot[::frame_step]  # (F, J, 3, 3)
        root = torch.as_tensor(root)[::frame_step]
        rest = self.body.rest(torch.as_tensor(shape))
        world = self.body.forward_kinematics(rest, rot[None], root[None])  # (1, F, J, 4, 4)
        obj_rot = rot6d_to_matrix(torch.as_tensor(obj_r6))[::frame_step]
        obj_t = torch.as_tensor(obj_t)[::frame_step]
        held = torch.as_tensor(contact)[::frame_step] > 0.5  # (F, 2)
        query = self.queries.mesh_query(obj)
        out: dict = {"contact_frames": 0, "contact_ok": 0, "penetration_mm": []}
        for i, side in enumerate(SIDES):
            frames = torch.nonzero(held[:, i])[:, 0]
            if len(frames) == 0:
                continue
            v = self.body.skin(rest, world[:, frames], self.landmarks.hand_vertices_sparse[side])[0]
            local = (v - obj_t[frames, None]) @ obj_rot[frames]  # world -> object frame
            sd = signed_distance_dedup(query, local)  # (n, V)
            out["contact_frames"] += len(frames)
            out["contact_ok"] += int((sd.abs().min(-1).values < 0.01).sum())
            out["penetration_mm"] += (1000 * (-sd).clamp_min(0).max(-1).values).tolist()
        # Feet: horizontal drift of each sole point from the first frame while it is on the floor.
        names = ["sole_heel_l", "sole_toe_l", "sole_heel_r", "sole_toe_r", "mouth", "eye_l", "eye_r", "ear_l", "ear_r", "chest"]
        pts = self.landmarks.skin_points(self.body, rest, world, names)[0]  # (F, 10, 3)
        feet = pts[:, :4]
        low = feet[..., 1] < 0.05
        drift = (feet[..., [0, 2]] - feet[:1, :, [0, 2]]).norm(dim=-1)
        out["foot_slide_cm"] = float(100 * (drift * low).max())
        # Joint limits: the angle of each local rotation from rest.
        angle = torch.arccos(((rot.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
        out["joint_limit_violations"] = int((angle > LIMITS_RAD).sum())
        out["max_joint_deg_per_frame"] = step_deg
        out["semantic_ok"] = bool(semantic_ok(intent, obj, pts[:, 4:], world[0], obj_t, obj_rot, held))
        return out


def signed_distance_dedup(query, local: torch.Tensor, tol: float = 2e-5) -> torch.Tensor:
    """Signed distances of hand vertices (n, V, 3) in the object frame, computed once per distinct
    hand-object configuration: a hand holding an object rigidly repeats the same one frame after
    frame, so consecutive frames within `tol` metres share the result (same numbers, less work)."""
    reps, which = [], []
    for frame in local:
        if reps and (frame - reps[-1]).abs().max() < tol:
            which.append(len(reps) - 1)
        else:
            reps.append(frame)
            which.append(len(reps) - 1)
    sd = query.signed_distance(torch.stack(reps), max_distance=0.012)
    return sd[torch.tensor(which)]


def semantic_ok(intent, obj, face, world, obj_t, obj_rot, held) -> bool:
    """Did the take do what its intent says (per-intent target reached)?"""
    use = obj_t + (obj_rot @ torch.as_tensor(np.array(obj.points["use"], dtype=np.float32)))
    mouth, eyes, chest = face[:, 0], 0.5 * (face[:, 1] + face[:, 2]), face[:, 5]
    ears = face[:, 3:5]
    rise = obj_t[:, 1] - obj_t[0, 1]
    if intent in FACE_TARGETS:
        anchor, dist = FACE_TARGETS[intent]
        if anchor == "ear":
            d = (use[:, None] - ears).norm(dim=-1).min(-1).values
        else:
            d = (use - (mouth if anchor == "mouth" else eyes)).norm(dim=-1)
        return bool(d.min() < dist)
    if intent == "pass":
        wrists = world[:, [JOINT_INDEX["hand_l"], JOINT_INDEX["hand_r"]], :3, 3]
        ahead = (wrists[..., 2] - chest[:, None, 2]) * held
        return bool(ahead.max() > 0.4)
    if intent == "offhand":
        first = held[0]
        return bool(((held[-1] != first) & held[-1]).any())
    if intent == "inspect":
        d = (use - eyes).norm(dim=-1)
        return bool(((d < 0.45) & (use[:, 2] > eyes[:, 2] + 0.1)).any())
    if intent == "lift":
        return bool(rise.max() > 0.1)
    if intent == "pour":
        up = obj_rot[:, :, 1]  # the object's +Y in the world
        return bool((torch.rad2deg(torch.arccos(up[:, 1].clamp(-1, 1)))).max() > 30)
    if intent == "toast":
        return bool((use[:, 1] > chest[:, 1]).any())
    if intent == "screw":
        return bool((use[:, 1] > eyes[:, 1]).any())
    if intent == "wear":
        if obj.name == "watch":
            return bool(rise.max() > 0.1)
        return bool((use - eyes).norm(dim=-1).min() < 0.2)
    # Everything else: the object leaves its place on the table (lifted or moved).
    moved = (obj_t - obj_t[0]).norm(dim=-1)
    return bool(moved.max() > 0.08)


_CHECK_WORKER: dict = {}


def _check_init(folder: str, frame_step: int) -> None:
    from model_export.dataset import SPLITS, load_split
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks

    torch.set_num_threads(1)
    from model_export.dataset import load_meta

    body = load_body_model(load_meta(folder).get("body_model"), progress=False)  # the data's body
    data = {}
    for split in SPLITS:
        try:
            data[split] = (load_split(folder, split), load_split(folder, split, full=True))
        except FileNotFoundError:
            continue
    _CHECK_WORKER.update(measurer=SequenceMeasurer(body, compute_landmarks(body)), data=data, frame_step=frame_step)


def _check_chunk(job: tuple[str, list[int], list[str], list[str]]) -> list[dict]:
    """Measures of sequences `rows` of one split, in order."""
    from service.objects import get_object

    split, rows, intents, objects = job
    key, full = _CHECK_WORKER["data"][split]
    m, step = _CHECK_WORKER["measurer"], _CHECK_WORKER["frame_step"]
    return [m.measure(full["rot6d"][j], full["root_transl"][j], full["obj_transl"][j], full["obj_rot6d"][j],
                      full["contact"][j], key["shape"][j], get_object(objects[key["object"][j]]),
                      intents[key["intent"][j]], step) for j in rows]


def check_dataset(folder, frame_step: int = 2, workers: int = 1) -> dict:
    """The dataset's measures; `workers` processes share the sequences (same numbers, merged in
    dataset order)."""
    from concurrent.futures import ProcessPoolExecutor

    from model_export.dataset import SPLITS, load_meta, load_split

    meta = load_meta(folder)
    intents, objects = meta["intents"], meta["objects"]
    per_intent = defaultdict(lambda: defaultdict(list))
    agg = defaultdict(list)
    report: dict = {"sequences": 0, "pairs": {}, "subjects": {}}
    seen_i, seen_o = set(), set()
    jobs, labels = [], []
    for split in SPLITS:
        try:
            key = load_split(folder, split)
        except FileNotFoundError:
            continue
        n = len(key["intent"])
        report["sequences"] += n
        pairs = {(intents[i], objects[o]) for i, o in zip(key["intent"], key["object"])}
        report["pairs"][split] = len(pairs)
        report["subjects"][split] = sorted({int(s) for s in key["subject"]})
        for s in range(0, n, 16):
            rows = list(range(s, min(n, s + 16)))
            jobs.append((split, rows, intents, objects))
            labels.append([intents[key["intent"][j]] for j in rows])
            seen_i.update(intents[key["intent"][j]] for j in rows)
            seen_o.update(objects[key["object"][j]] for j in rows)
    if workers > 1:
        with ProcessPoolExecutor(workers, initializer=_check_init, initargs=(str(folder), frame_step)) as pool:
            results = list(pool.map(_check_chunk, jobs))
    else:
        _check_init(str(folder), frame_step)
        results = [_check_chunk(job) for job in jobs]
    for chunk, names in zip(results, labels):
        for r, intent in zip(chunk, names):
            for k, v in r.items():
                (agg[k].extend if isinstance(v, list) else agg[k].append)(v)
                (per_intent[intent][k].extend if isinstance(v, list) else per_intent[intent][k].append)(v)
    report["intents"], report["objects"] = len(seen_i), len(seen_o)
    report.update(summarise(agg))
    report["per_intent"] = {i: {"sequences": len(d["semantic_ok"]), "semantic_ok_frac": float(np.mean(d["semantic_ok"])),
                                "contact_ok_frac": float(np.sum(d["contact_ok"]) / max(1, np.sum(d["contact_frames"]))),
                                "penetration_p95_mm": float(np.percentile(d["penetration_mm"] or [0.0], 95)),
                                "joint_limit_violations": int(np.sum(d["joint_limit_violations"])),
                                "takes_with_jumps": int(np.sum(np.asarray(d["max_joint_deg_per_frame"]) > JUMP_DEG))}
                            for i, d in sorted(per_intent.items())}
    report["heldout_pairs"] = meta.get("heldout_pairs")
    return report


def summarise(agg) -> dict:
    pen = np.asarray(agg["penetration_mm"] or [0.0])
    steps = np.asarray(agg["max_joint_deg_per_frame"] or [0.0])  # per take, at the data's frame rate
    return {
        "contact_ok_frac": float(np.sum(agg["contact_ok"]) / max(1, np.sum(agg["contact_frames"]))),
        "penetration_p95_mm": float(np.percentile(pen, 95)),
        "foot_slide_p95_cm": float(np.percentile(np.asarray(agg["foot_slide_cm"] or [0.0]), 95)),
        "joint_limit_violations": int(np.sum(agg["joint_limit_violations"])),
        "semantic_ok_frac": float(np.mean(agg["semantic_ok"])) if agg["semantic_ok"] else 0.0,
        "max_joint_deg_per_frame": {"p99": float(np.percentile(steps, 99)), "max": float(steps.max())},
        "takes_with_jumps": int((steps > JUMP_DEG).sum()),
    }
