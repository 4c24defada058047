"""Request limits and a request's closed choices, defined once.

Imported by the HTTP schemas (`service/api/schemas/`, which also publishes them in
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
# frames x samples of one FBX file. Blender converts FBX (service/export/fbx.py) at roughly 0.5 s plus
# 5-10 ms per frame x sample on this 2-core VM, one file at a time per worker: at the general
# IMOS_MAX_OUTPUT_FRAMES (1000) one file took 9-18 s of a worker and pushed every queued request
# past its deadline. 600 keeps a file within ~3-6 s (4 samples of 15 keyframes at 60 fps, or one
# sample of 60 keyframes at 60 fps); the lower of this and IMOS_MAX_OUTPUT_FRAMES applies.
FBX_MAX_OUTPUT_FRAMES = 600
# object_position: a coarse box (metres, around the character's root on the floor); the runtime
# then checks that the point is within the hands' reach for the body shape.
POSITION_BOUND = 2.5

Hands = Literal["auto", "left", "right", "both"]  # which hand(s) grasp at frame 0
HANDS: tuple[str, ...] = get_args(Hands)
Holding = Literal["none", "left", "right", "both"]  # which hand(s) hold at a frame
HOLDING: tuple[str, ...] = get_args(Holding)

# Chained intents (`segments`, service/runtime/chain.py; README, "Chained intents"). A segment's
# keyframes count its first keyframe, which is the previous segment's last (the join), so a chain
# has 1 + sum(keyframes - 1) keyframes. The networks were trained on 15-keyframe takes: a segment
# may be at most twice that, and a chain at most 120 keyframes (14.9 s at the default model's 8
# keyframes per second). The output's frames are then also bounded by IMOS_MAX_OUTPUT_FRAMES x
# num_samples, and num_samples x the chain's keyframes by WORK_MAX.
SEGMENTS_MIN, SEGMENTS_MAX = 1, 6
SEGMENT_KEYFRAMES_MIN, SEGMENT_KEYFRAMES_MAX = 2, 30
CHAIN_KEYFRAMES_MAX = 120
# The closing segment that puts the object back on the table (not a trained intent: the runtime's
# own grasp and a blend, service/runtime/chain.py); only as the last segment, after another.
PLACE = "place"


def chain_keyframes(segment_keyframes) -> int:
    """The keyframes of a chain whose segments have these keyframes (the joins are shared)."""
    return 1 + sum(int(k) - 1 for k in segment_keyframes)
