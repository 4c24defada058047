"""Baselines of the evaluation, built from the dataset's train split (deterministic, no learning):

- `nn-retrieval`: the nearest train take of the same intent and object (the same intent when the
  pair is held out), nearest by the grasp placement (the object's frame-0 position relative to the
  character) and the body shape; its joint rotations and root path replayed on the test body.
- `intent-mean`: the per-frame mean over the train takes of the intent that grasp with the same
  hands (6D rotations averaged and re-orthonormalised, root path averaged), on the test body.

Both carry the object in the holding hand with the hand-object relation of the retrieved take
(for the mean, of the nearest-neighbour take), so their physical measures speak of the body
motion, not of a missing object model. A take is a dict of arrays over frames:
rot6d (F, J, 6), root_transl (F, 3), obj_transl (F, 3), obj_rot6d (F, 6), contact (F, 2).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import torch

from model_export.dataset import grasp_start_takes
from service.body.rotations import matrix_to_rot6d, rot6d_to_matrix
from service.body.skeleton import JOINT_INDEX

HANDS = (JOINT_INDEX["hand_l"], JOINT_INDEX["hand_r"])
TAKE_ARRAYS = ("rot6d", "root_transl", "obj_transl", "obj_rot6d", "contact")
SHAPE_WEIGHT = 0.5  # metres of placement distance per unit of shape distance in the NN ranking


def pose_matrix(obj_transl: np.ndarray, obj_rot6d: np.ndarray) -> np.ndarray:
    """(F, 3), (F, 6) -> (F, 4, 4) float64."""
    f = len(obj_transl)
    m = np.tile(np.eye(4), (f, 1, 1))
    m[:, :3, :3] = rot6d_to_matrix(torch.as_tensor(np.asarray(obj_rot6d), dtype=torch.float64)).numpy()
    m[:, :3, 3] = obj_transl
    return m


def hand_transforms(body, rot6d, root, shape) -> np.ndarray:
    """World transforms of the two hand joints: (F, 2, 4, 4) float64."""
    with torch.no_grad():
        rest = body.rest(torch.as_tensor(np.asarray(shape), dtype=torch.float32))
        world = body.forward_kinematics(rest, torch.as_tensor(np.asarray(rot6d), dtype=torch.float32)[None],
                                        torch.as_tensor(np.asarray(root), dtype=torch.float32)[None])[0]
    return world[:, list(HANDS)].double().numpy()


def carry_object(new_hands: np.ndarray, src_hands: np.ndarray, src_obj: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The source take's object moved with the new body's holding hand: per frame the object keeps
    its pose in the holding hand's frame (the right hand when both hold); with no hand holding it
    keeps the last correction. new_hands, src_hands (F, 2, 4, 4); src_obj (F, 4, 4); held (F, 2)."""
    correction = np.eye(4)
    out = np.empty_like(src_obj)
    for t in range(len(src_obj)):
        side = 1 if held[t, 1] else (0 if held[t, 0] else None)
        if side is not None:
            correction = new_hands[t, side] @ np.linalg.inv(src_hands[t, side])
        out[t] = correction @ src_obj[t]
    return out


def attach_object(new_hands: np.ndarray, rel: dict[int, np.ndarray], held: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Object poses (F, 4, 4) held at `rel[side]` (object in hand frame) by the holding hand; before
    any hand holds it stays at `start`, after a release where it was last."""
    out = np.empty((len(held), 4, 4))
    last = start
    for t in range(len(held)):
        side = 1 if held[t, 1] and 1 in rel else (0 if held[t, 0] and 0 in rel else None)
        if side is None and held[t].any():
            side = next(iter(rel))
        if side is not None:
            last = new_hands[t, side] @ rel[side]
        out[t] = last
    return out


def _to_take(rot6d, root, obj_pose, contact) -> dict[str, np.ndarray]:
    return {"rot6d": np.asarray(rot6d, np.float32), "root_transl": np.asarray(root, np.float32),
            "obj_transl": obj_pose[:, :3, 3].astype(np.float32),
            "obj_rot6d": matrix_to_rot6d(torch.as_tensor(obj_pose[:, :3, :3])).numpy().astype(np.float32),
            "contact": np.asarray(contact, np.float32)}


class Baselines:
    """Built once from the train split: keyframe arrays `key` and full-rate arrays `full`
    (`model_export.dataset.load_split(..., full=True)`)."""

    def __init__(self, body, key: dict[str, np.ndarray], full: dict[str, np.ndarray] | None = None) -> None:
        self.body, self.key, self.full = body, key, full
        n = len(key["intent"])
        self.n = n
        self.length = (np.asarray(full["length"]) if full is not None and "length" in full
                       else (np.full(n, full["rot6d"].shape[1]) if full is not None else None))
        self._by_pair: dict[tuple[int, int], list[int]] = defaultdict(list)
        self._by_intent: dict[int, list[int]] = defaultdict(list)
        self._takes = grasp_start_takes(key).tolist()  # a chained take starts mid-hold: never retrieved
        for j in self._takes:
            self._by_pair[(int(key["intent"][j]), int(key["object"][j]))].append(j)
            self._by_intent[int(key["intent"][j])].append(j)
        self._means: dict[tuple, dict] = {}

    # ---- nearest neighbour ---------------------------------------------------------------------
    def neighbours(self, intent: int, obj: int, placement: np.ndarray, shape: np.ndarray,
                   hands: np.ndarray | None = None) -> list[int]:
        """Train takes ranked: same intent and object (else same intent), same grasping hands
        first, then by placement distance + SHAPE_WEIGHT * shape distance."""
        cand = self._by_pair.get((int(intent), int(obj))) or self._by_intent.get(int(intent)) or self._takes
        cand = np.asarray(cand)
        d = (np.linalg.norm(self.key["obj_transl"][cand, 0] - placement, axis=-1)
             + SHAPE_WEIGHT * np.linalg.norm(self.key["shape"][cand] - shape, axis=-1))
        if hands is not None:
            d = d + 10.0 * (np.abs(self.key["hands"][cand] - hands).sum(-1) > 0)
        return [int(c) for c in cand[np.argsort(d, kind="stable")]]

    def _source(self, j: int, full: bool) -> dict[str, np.ndarray]:
        src = self.full if full else self.key
        if src is None:
            raise ValueError("full-rate baselines need the train split's full-rate arrays")
        f = int(self.length[j]) if full else src["rot6d"].shape[1]
        return {k: src[k][j, :f] for k in TAKE_ARRAYS}

    def retrieve(self, j: int, shape: np.ndarray, full: bool = False) -> dict[str, np.ndarray]:
        """Train take j replayed on `shape`, its object carried by the new body's hands."""
        s = self._source(j, full)
        new = hand_transforms(self.body, s["rot6d"], s["root_transl"], shape)
        old = hand_transforms(self.body, s["rot6d"], s["root_transl"], self.key["shape"][j])
        obj = carry_object(new, old, pose_matrix(s["obj_transl"], s["obj_rot6d"]), s["contact"] > 0.5)
        return _to_take(s["rot6d"], s["root_transl"], obj, s["contact"])

    # ---- per-intent mean -------------------------------------------------------------------------
    def mean_motion(self, intent: int, hands: np.ndarray, full: bool = False) -> dict[str, np.ndarray]:
        """The per-frame mean body motion of the intent's train takes that grasp with `hands`
        (all of the intent's takes when none does): rot6d (F, J, 6), root (F, 3), contact (F, 2)."""
        key = (int(intent), tuple(int(h) for h in np.asarray(hands) > 0.5), full)
        if key not in self._means:
            group = self._by_intent.get(int(intent), self._takes)
            same = [j for j in group if tuple(int(h) for h in self.key["hands"][j] > 0.5) == key[1]]
            group = same or group
            srcs = [self._source(j, full) for j in group]
            f = min(len(s["rot6d"]) for s in srcs)
            r6 = np.mean([s["rot6d"][:f] for s in srcs], 0)
            rot = rot6d_to_matrix(torch.as_tensor(r6, dtype=torch.float64))
            self._means[key] = {
                "rot6d": matrix_to_rot6d(rot).numpy().astype(np.float32),
                "root_transl": np.mean([s["root_transl"][:f] for s in srcs], 0).astype(np.float32),
                "contact": (np.mean([s["contact"][:f] for s in srcs], 0) > 0.5).astype(np.float32),
                "group": group,
            }
        return self._means[key]

    def intent_mean(self, intent: int, hands: np.ndarray, shape: np.ndarray, neighbour: int,
                    full: bool = False) -> dict[str, np.ndarray]:
        """The mean motion on `shape`, the object held as in the nearest-neighbour take."""
        m = self.mean_motion(intent, hands, full)
        held = m["contact"] > 0.5
        if not held.any():
            held = np.zeros_like(held)
            held[:, 1] = True
        s = self._source(neighbour, full)
        src_hands = hand_transforms(self.body, s["rot6d"], s["root_transl"], self.key["shape"][neighbour])
        src_obj = pose_matrix(s["obj_transl"], s["obj_rot6d"])
        src_held = s["contact"] > 0.5
        rel = {}
        for side in (0, 1):
            frames = np.nonzero(src_held[:, side])[0]
            if len(frames):
                t = frames[0]
                rel[side] = np.linalg.inv(src_hands[t, side]) @ src_obj[t]
        if not rel:
            rel[1] = np.linalg.inv(src_hands[0, 1]) @ src_obj[0]
        new_hands = hand_transforms(self.body, m["rot6d"], m["root_transl"], shape)
        obj = attach_object(new_hands, rel, held, src_obj[0])
        return _to_take(m["rot6d"], m["root_transl"], obj, held.astype(np.float32))
