"""A request to the synthesiser, its checks against the limits (service/limits.py), and the result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from service.limits import (
    FPS_MAX,
    FPS_MIN,
    KEYFRAMES_MAX,
    KEYFRAMES_MIN,
    SAMPLES_MAX,
    SAMPLES_MIN,
    SEED_MAX,
)
from service.motion import Motion
from service.runtime.errors import RequestError


@dataclass
class MotionRequest:
    intent: str
    object: str
    shape: dict[str, float] | None = None
    # Object base centre, public frame, relative to the character (rest root at the origin, facing +Z).
    object_position: tuple[float, float, float] | None = None
    hands: str = "auto"  # auto | left | right | both (service.limits.HANDS)
    keyframes: int = 15
    fps: float = 30.0
    seed: int = 0
    num_samples: int = 1
    in_place: bool = False


@dataclass
class GenerationResult:
    motions: list[Motion]
    seed: int
    timings: dict[str, float]  # ms per stage
    keyframe_fps: float
    keyframes: list[Motion] = field(default_factory=list)  # the same motions at the keyframe rate


def check_request(req: MotionRequest, trained_keyframes: int) -> None:
    """RequestError naming the accepted range when keyframes, samples, fps or seed is out of it."""
    if not isinstance(req.keyframes, int) or not KEYFRAMES_MIN <= req.keyframes <= KEYFRAMES_MAX:
        raise RequestError(f"keyframes = {req.keyframes!r}; accepted: an integer in [{KEYFRAMES_MIN}, {KEYFRAMES_MAX}] "
                           f"(the model was trained on {trained_keyframes})")
    if not isinstance(req.num_samples, int) or not SAMPLES_MIN <= req.num_samples <= SAMPLES_MAX:
        raise RequestError(f"num_samples = {req.num_samples!r}; accepted: an integer in [{SAMPLES_MIN}, {SAMPLES_MAX}]")
    fps_ok = isinstance(req.fps, (int, float)) and math.isfinite(req.fps)
    if not (fps_ok and FPS_MIN <= req.fps <= FPS_MAX):
        raise RequestError(f"fps = {req.fps!r}; accepted: a number in [{FPS_MIN:g}, {FPS_MAX:g}]")
    if not isinstance(req.seed, int) or not 0 <= req.seed <= SEED_MAX:
        raise RequestError(f"seed = {req.seed!r}; accepted: an integer in [0, {SEED_MAX}]")
