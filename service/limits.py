"""Request limits and a request's closed choices, defined once.

Imported by the HTTP schemas (`service/api/schemas.py`, which also publishes them in
GET /v1/vocabulary and the OpenAPI document), the runtime's own request validation
(`service/runtime/synthesizer.py`), the CLI and the evaluation.
"""

from __future__ import annotations

from typing import Literal, get_args

KEYFRAMES_MIN, KEYFRAMES_MAX, KEYFRAMES_DEFAULT = 2, 60, 15
FPS_MIN, FPS_MAX, FPS_DEFAULT = 1.0, 120.0, 30.0
SAMPLES_MIN, SAMPLES_MAX = 1, 16
SEED_MAX = 2**31 - 1  # JSON clients (JavaScript numbers) and the noise generator's seed both take it
# samples x keyframes: the work one request may ask for (16 samples of 15 keyframes, or 8 of 30).
WORK_MAX = 240
# object_position: a coarse box (metres, around the character's root on the floor); the runtime
# then checks that the point is within the hands' reach for the body shape.
POSITION_BOUND = 2.5

Hands = Literal["auto", "left", "right", "both"]  # which hand(s) grasp at frame 0
HANDS: tuple[str, ...] = get_args(Hands)
Holding = Literal["none", "left", "right", "both"]  # which hand(s) hold at a frame
HOLDING: tuple[str, ...] = get_args(Holding)
