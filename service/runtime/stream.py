"""Output frames while a generation runs: keyframes in (Synthesizer.generate's `on_keyframe`),
output-rate frames out, each as soon as the keyframes it is computed from exist.

    frames = FrameAssembler(keyframes=15, keyframe_fps=8.0, fps=30.0, in_place=False)
    batch = frames.add(t, rotations, root, object_pose, holding)   # -> FrameBatch or None

The values are those of the finished motion bit for bit: the same functions as `generate` (the
quaternions, in_place) and `interpolate_motion` (slerp, lerp, the nearest keyframe's holding
hand), applied to the frames that are ready; a two-handed motion's stored frames are made by this
assembler itself (`to_motions`), which grips the frames between two-handed keyframes
(service/runtime/grip.py). Output frame j interpolates keyframes i0 and i0 + 1
with weight w; it is ready once keyframe i0 + 1 exists, or keyframe i0 alone when w is exactly 0
(slerp and lerp then return keyframe i0's values whatever the next keyframe holds, but for the
sign of a zero: 1.0 * -0.0 + 0.0 * q1 is -0.0 or +0.0 as q1 is negative or not; the JSON writers
write every zero as 0.0, so the documents are equal byte for byte). So the grasp frame is sent
before any network runs.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from service.body.rotations import matrix_to_quat_np, slerp_np
from service.motion import HOLD_BOTH, HOLD_LEFT, HOLD_RIGHT
from service.runtime.grip import TwoHandGrip, grips
from service.runtime.interpolate import sample_times


class StreamCancelled(Exception):
    """The stream's client has gone: the generation stops at the next keyframe."""


@dataclass
class FrameBatch:
    """Consecutive output frames of every sample; arrays are (samples, frames, ...)."""

    index: np.ndarray  # (n,) output frame numbers
    rotations: np.ndarray  # (B, n, J, 4) float32 quaternions [x, y, z, w] relative to rest
    root: np.ndarray  # (B, n, 3) float32
    object_translation: np.ndarray  # (B, n, 3) float32
    object_rotation: np.ndarray  # (B, n, 4) float32
    holding: np.ndarray  # (B, n) int64 HOLD_* codes

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def concatenate(cls, batches: list["FrameBatch"]) -> "FrameBatch":
        """Consecutive batches as one."""
        return cls(np.concatenate([b.index for b in batches]),
                   *(np.concatenate([getattr(b, f) for b in batches], 1)
                     for f in ("rotations", "root", "object_translation", "object_rotation", "holding")))


_FIELDS = ("quats", "root", "obj_t", "obj_q", "code")


class FrameAssembler:
    """body, rest (the request's body at rest): a motion whose frame 0 holds with both hands has
    its frames between two keyframes that hold with both hands gripped (service/runtime/grip.py);
    without them the frames are interpolated only."""

    def __init__(self, keyframes: int, keyframe_fps: float, fps: float, in_place: bool = False, *,
                 body=None, rest=None) -> None:
        self.keyframes, self.in_place = int(keyframes), bool(in_place)
        self.body, self.rest = body, rest
        self.grip = None  # TwoHandGrip, from frame 0 when it holds with both hands
        # interpolate_motion's own test: the keyframes are the frames
        self.direct = self.keyframes < 2 or abs(float(fps) - float(keyframe_fps)) < 1e-9
        if self.direct:
            self.num_frames = self.keyframes
        else:
            _, self._i0, self._w = sample_times(self.keyframes, float(keyframe_fps), float(fps))
            self._i1 = np.minimum(self._i0 + 1, self.keyframes - 1)
            self.num_frames = len(self._w)
        self._keys: dict[str, np.ndarray] = {}  # per field (B, keyframes, ...), filled as keyframes come
        self._have = 0  # keyframes in
        self.sent = 0  # output frames handed out so far

    @property
    def done(self) -> bool:
        return self.sent == self.num_frames

    def copy(self) -> "FrameAssembler":
        """An independent copy of this assembler's state (the keyframes in, the frames sent)."""
        out = copy.copy(self)
        out._keys = {k: v.copy() for k, v in self._keys.items()}
        return out

    def add(self, t: int, rotations, root, object_pose, holding) -> FrameBatch | None:
        """Keyframe t (they come in order, from 0); the output frames now ready, if any."""
        if t != self._have:
            raise ValueError(f"keyframe {t} came after {self._have} keyframes")
        if t == 0 and self.body is not None and not self.direct and grips(holding):

            self.grip = TwoHandGrip(self.body, self.rest, np.asarray(rotations)[0], np.asarray(root)[0],
                                    np.asarray(object_pose)[0])
        root = np.asarray(root, np.float32)
        obj_t = np.asarray(object_pose)[..., :3, 3].copy()
        if self.in_place:  # as generate: the root over the origin (x = z = 0), the object moved with it
            drift = root.copy()
            drift[..., 1] = 0.0
            root, obj_t = root - drift, obj_t - drift
        quats = matrix_to_quat_np(rotations)
        obj_q = matrix_to_quat_np(np.asarray(object_pose)[..., :3, :3])
        h = np.asarray(holding)
        code = (h[..., 0] * HOLD_LEFT + h[..., 1] * HOLD_RIGHT).astype(np.int64)
        values = dict(zip(_FIELDS, (quats, root.astype(np.float32), obj_t.astype(np.float32), obj_q, code)))
        if not self._keys:
            self._keys = {k: np.zeros((v.shape[0], self.keyframes, *v.shape[1:]), v.dtype) for k, v in values.items()}
        for k, v in values.items():
            self._keys[k][:, t] = v
        self._have += 1
        return self._ready()

    def _is_ready(self, j: int) -> bool:
        have = self._have
        if self.direct:
            return j < have
        i0, i1 = int(self._i0[j]), int(self._i1[j])
        if i1 < have:
            return True
        return i0 < have and self._w[j] == 0.0

    def _ready(self) -> FrameBatch | None:
        start = self.sent
        while self.sent < self.num_frames and self._is_ready(self.sent):
            self.sent += 1
        if self.sent == start:
            return None
        frames = np.arange(start, self.sent)
        if self.direct:
            return FrameBatch(frames, *(self._keys[n][:, frames] for n in _FIELDS))
        return self._interpolated(frames, self._keys)

    def _interpolated(self, frames: np.ndarray, stack: dict[str, np.ndarray]) -> FrameBatch:
        """interpolate_motion's arithmetic on these frames (a frame with w = 0 whose next keyframe
        is not here yet takes keyframe i0 in its place: the weight-0 term does not change it)."""
        i0, w = self._i0[frames], self._w[frames]
        i1 = np.minimum(self._i1[frames], self._have - 1)
        b, n = stack["quats"].shape[0], len(frames)
        joints = stack["quats"].shape[2]

        def lerp(a: np.ndarray) -> np.ndarray:
            ww = w.reshape(1, -1, *([1] * (a.ndim - 2)))
            return ((1 - ww) * a[:, i0] + ww * a[:, i1]).astype(np.float32)

        w_joint = np.broadcast_to(w[None, :, None], (b, n, joints))
        rot = slerp_np(stack["quats"][:, i0], stack["quats"][:, i1], w_joint).astype(np.float32)
        obj_q = slerp_np(stack["obj_q"][:, i0], stack["obj_q"][:, i1], np.broadcast_to(w[None], (b, n)))
        nearest = np.where(w < 0.5, i0, self._i1[frames])
        root, obj_t, obj_q = lerp(stack["root"]), lerp(stack["obj_t"]), obj_q.astype(np.float32)
        if self.grip is not None:  # between two keyframes that hold with both hands
            code = stack["code"]
            rot = self.grip.frames(rot, root, obj_t, obj_q,
                                   (w > 0)[None] & (code[:, i0] == HOLD_BOTH) & (code[:, i1] == HOLD_BOTH))
        return FrameBatch(frames, rot, root, obj_t, obj_q, stack["code"][:, nearest].copy())
