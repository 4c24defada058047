"""Frame 0 of a request: which hands grasp, where the object stands, the grasp (the grasp
initialiser, service/grasp.py) with the free hand's relaxed fingers (the two-hand grip that keeps
both hands there afterwards: service/runtime/grip.py). The grasp and the relaxed fingers are
deterministic and costly, so the recent ones are kept (read-only).

`GraspStage` is a part of `Synthesizer` (service/runtime/synthesizer.py): it reads the
synthesiser's body, its grasp initialiser (`self.grasp`) and its two caches.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from service.limits import HANDS
from service.runtime.errors import RequestError, UnreachableError
from service.vocabulary import grasps_with_both_hands

GRASP_CACHE_SIZE = 256
REACH_TOLERANCE = 0.02  # m: the grasp initialiser's hand may miss its target by at most this
# Accepted object positions, relative to the rest pelvis (x, z) and its height h (y).
REACH_X = (-0.35, 0.35)
REACH_Z = (0.2, 0.6)
REACH_Y = (0.55, 1.25)  # times the pelvis height


def _rounded(v) -> tuple[float, ...]:
    """A cache key for a vector (shape parameters, a position)."""
    return tuple(round(float(x), 6) for x in v)


class GraspStage:
    """Needs: self.body, self.grasp (a GraspInitialiser), self._grasps and self._relaxed (OrderedDicts)."""

    def grasp_hands(self, req, obj) -> tuple[str, ...]:
        """Which hands grasp at frame 0. `auto`: as the training data does it -- both hands for the
        object's two-handed actions (lift, pass, inspect of a two-handed object, and GRAB's two-handed
        pairs such as binoculars-see), one hand (the right) otherwise; offhand starts in one hand."""
        if req.hands not in HANDS:
            raise RequestError(f"hands {req.hands!r} is not accepted; accepted: {', '.join(HANDS)}")
        if req.intent == "offhand":
            if req.hands == "both":
                raise RequestError("offhand passes the object from one hand to the other; hands must be "
                                   "auto, left or right (the hand that starts)")
            return ("left",) if req.hands == "left" else ("right",)
        if req.hands == "auto":
            two = grasps_with_both_hands(req.intent, obj.name, obj.two_handed)
            return ("left", "right") if two else ("right",)
        return ("left", "right") if req.hands == "both" else (req.hands,)

    def reach_range(self, rest) -> dict[str, tuple[float, float]]:
        """The accepted object positions (m) for a body at rest: per axis [lo, hi]."""
        pelvis = rest.bone_poses[0, 1, :3, 3].tolist()
        h = pelvis[1]
        return {"x": (pelvis[0] + REACH_X[0], pelvis[0] + REACH_X[1]),
                "y": (REACH_Y[0] * h, REACH_Y[1] * h),
                "z": (pelvis[2] + REACH_Z[0], pelvis[2] + REACH_Z[1])}

    def placement(self, req, rest, hands: tuple[str, ...]):
        """The object's placement (the request's object_position, checked against reach_range, or the
        default beside the grasping hand) and the accepted ranges as text."""
        from service.grasp import LATERAL, Placement, default_placement

        rng = self.reach_range(rest)
        accepted = ", ".join(f"{a} in [{lo:.2f}, {hi:.2f}]" for a, (lo, hi) in rng.items())
        if req.object_position is None:
            lateral = 0.0 if len(hands) == 2 else LATERAL[hands[0]] * 0.1
            return default_placement(rest, lateral), accepted
        try:
            pos = [float(v) for v in req.object_position]
        except (TypeError, ValueError):
            pos = []
        if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
            raise RequestError(f"object_position must be three numbers [x, y, z] in metres; accepted: {accepted}")
        for v, (axis, (lo, hi)) in zip(pos, rng.items()):
            if not lo <= v <= hi:
                raise UnreachableError(f"object_position {pos} is out of reach ({axis} = {v:g}); accepted, for this "
                                       f"body shape, in metres relative to the character (root at the origin, "
                                       f"facing +Z): {accepted}")
        return Placement(torch.tensor(pos, dtype=torch.float32)), accepted

    def cached_grasp(self, shape, rest, obj, placement, hands):
        """The grasp of (shape, object, placement, hands), from the cache when it was made recently."""
        key = (_rounded(shape), obj.name, _rounded(placement.position), placement.yaw, tuple(hands))
        g = self._grasps.get(key)
        if g is None:
            g = self.grasp(rest, obj, placement, hands=hands)
            self._grasps[key] = g
            while len(self._grasps) > GRASP_CACHE_SIZE:
                self._grasps.popitem(last=False)
        else:
            self._grasps.move_to_end(key)
        return g

    def relaxed_fingers(self, shape, rest, side: str) -> torch.Tensor:
        """The free hand's relaxed fingers for this shape (15, 3, 3), kept per shape and side: they
        cost as much as a fifth of a one-sample request."""
        key = (_rounded(shape), side)
        fingers = self._relaxed.get(key)
        if fingers is None:
            from service.grasp import relaxed_fingers

            fingers = self._relaxed[key] = relaxed_fingers(self.body, rest, side)
            while len(self._relaxed) > GRASP_CACHE_SIZE:
                self._relaxed.popitem(last=False)
        return fingers

    def grasp_frame(self, g, hands: tuple[str, ...], shape, rest) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grasp as a keyframe: rotations (J, 3, 3) (arms and body from the grasp, fingers from it
        or relaxed on a free hand, Root at rest), root (3,), object pose (4, 4), float32."""
        from service.grasp import finger_ids

        rot = g.rotations.detach().clone()
        for side in ("left", "right"):
            if side not in hands:
                rot[finger_ids(side)] = self.relaxed_fingers(shape, rest, side)
        rot[0] = torch.eye(3)
        return (rot.numpy().astype(np.float32), g.root.detach().numpy().astype(np.float32),
                g.object_pose.detach().numpy().astype(np.float32))
