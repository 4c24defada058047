"""Keyframes to the requested frame rate: slerp for rotations, linear for translations (numpy).

Output frame j lies at time j / fps from the first keyframe; the last output frame is the last
keyframe's time or just before it. Which hand holds the object is taken from the nearest keyframe.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from service.body.rotations import slerp_np
from service.motion import Motion


def sample_times(num_keyframes: int, keyframe_fps: float, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Output frame times and, per output frame, the keyframe before it and the weight of the next:
    times (F,), index (F,) int, weight (F,) in [0, 1)."""
    if fps <= 0 or keyframe_fps <= 0:
        raise ValueError("frame rates must be positive")
    duration = (num_keyframes - 1) / keyframe_fps
    n = int(math.floor(duration * fps + 1e-6)) + 1
    times = np.arange(n, dtype=np.float64) / fps
    pos = np.minimum(times * keyframe_fps, num_keyframes - 1)
    index = np.minimum(np.floor(pos + 1e-9).astype(np.int64), max(num_keyframes - 2, 0))
    weight = np.clip(pos - index, 0.0, 1.0)
    return times, index, weight


def interpolate_motion(motion: Motion, fps: float) -> Motion:
    """A keyframe motion (at motion.fps) resampled at `fps` (the service's and the exporters' one
    resampler)."""
    if not fps > 0:
        raise ValueError(f"fps must be positive; got {fps}")
    n = motion.num_frames
    if n < 2 or abs(fps - motion.fps) < 1e-9:
        return replace(motion, fps=float(fps))
    _, i0, w = sample_times(n, motion.fps, fps)
    i1 = np.minimum(i0 + 1, n - 1)

    def lerp(a: np.ndarray) -> np.ndarray:
        ww = w.reshape(-1, *([1] * (a.ndim - 1)))
        return ((1 - ww) * a[i0] + ww * a[i1]).astype(np.float32)

    w_joint = np.broadcast_to(w[:, None], (len(w), motion.rotations.shape[1]))
    rot = slerp_np(motion.rotations[i0], motion.rotations[i1], w_joint)
    nearest = np.where(w < 0.5, i0, i1)
    return replace(
        motion, fps=float(fps), rotations=rot.astype(np.float32),
        root_translation=lerp(motion.root_translation), object_translation=lerp(motion.object_translation),
        object_rotation=slerp_np(motion.object_rotation[i0], motion.object_rotation[i1], w).astype(np.float32),
        holding=np.asarray(motion.holding)[nearest].copy(),
    )
