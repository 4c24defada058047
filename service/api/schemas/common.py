"""The API schemas' shared parts: the limits as published (GET /v1/vocabulary, the OpenAPI document),
strict JSON number types, the coordinate convention, the model's identity, errors and health.
Conventions (docs/ARCHITECTURE.md, "Coordinate frames and rotations"): the public frame is glTF's
(right-handed, +Y up, metres, the character facing +Z, its left at +X); rotations are unit
quaternions [x, y, z, w] local to the parent joint."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, Field, StrictFloat
from pydantic_core import PydanticCustomError

from service.limits import (
    CHAIN_KEYFRAMES_MAX,
    FBX_MAX_OUTPUT_FRAMES,
    FPS_DEFAULT,
    FPS_MAX,
    FPS_MIN,
    KEYFRAMES_DEFAULT,
    KEYFRAMES_MAX,
    KEYFRAMES_MIN,
    POSITION_BOUND,
    SAMPLES_MAX,
    SAMPLES_MIN,
    SEED_MAX,
    SEGMENT_KEYFRAMES_MAX,
    SEGMENT_KEYFRAMES_MIN,
    SEGMENTS_MAX,
    SEGMENTS_MIN,
    WORK_MAX,
)
from service.objects.ids import ID_PATTERN, ID_SCHEMA_PATTERN
from service.vocabulary import INTENTS, OBJECTS

# ---- limits (service/limits.py; also in GET /v1/vocabulary and in the OpenAPI document) ------
FORMATS = ("json", "glb", "gltf", "fbx", "bvh")
# The skeleton a file is written on: the networks' own (Anny game_engine, Unreal-mannequin names), or
# the same motion mapped onto Anny's Mixamo rig of the same body (service/body/mixamo.py).
SKELETONS = ("game_engine", "mixamo")
SHAPE_DECIMALS, POSITION_DECIMALS, FPS_DECIMALS = 6, 4, 6
# object_position in a query string: three numbers in [-2.5, 2.5], comma-separated (the schema's pattern).
_COORD = r"-?(?:[01](?:\.[0-9]{1,6})?|2(?:\.(?:[0-4][0-9]{0,5}|50{0,5}))?)"
POSITION_QUERY_PATTERN = rf"^{_COORD},{_COORD},{_COORD}$"
if POSITION_BOUND != 2.5:  # the pattern spells it out
    raise RuntimeError(f"POSITION_QUERY_PATTERN is written for a bound of 2.5, not {POSITION_BOUND}")

CONVENTION_DOC = (
    "Public frame: glTF's, right-handed, +Y up, metres, the character facing +Z, its left at +X. "
    "Rotations are unit quaternions [x, y, z, w], local to the parent joint (node-local = bind "
    "rotation composed with the motion's rotation, exactly what the glTF animates)."
)

def _json_integer(v: Any) -> Any:
    """JSON Schema's integer: a number with no fractional part (3 or 3.0), never a boolean or a string."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    if isinstance(v, float):
        if not (math.isfinite(v) and v.is_integer()):
            raise PydanticCustomError("int_from_float", "Input should be a valid integer, got a number with a "
                                      "fractional part")
        return int(v)
    return v


# Strict types (the request model is strict): booleans are JSON booleans, numbers JSON numbers, and
# integers JSON Schema integers (3 or 3.0, not true, not "3").
StrictInt = Annotated[int, BeforeValidator(_json_integer)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Coordinate = Annotated[StrictFloat, Field(ge=-POSITION_BOUND, le=POSITION_BOUND)]
Quat = Annotated[list[float], Field(min_length=4, max_length=4, description="unit quaternion [x, y, z, w]")]


def limits() -> dict[str, Any]:
    return {
        "keyframes": {"min": KEYFRAMES_MIN, "max": KEYFRAMES_MAX, "default": KEYFRAMES_DEFAULT},
        "fps": {"min": FPS_MIN, "max": FPS_MAX, "default": FPS_DEFAULT},
        "num_samples": {"min": SAMPLES_MIN, "max": SAMPLES_MAX, "default": 1},
        "num_samples_x_keyframes": {"max": WORK_MAX},
        "seed": {"min": 0, "max": SEED_MAX},
        "frames": {"note": "output frames per sample = floor((keyframes - 1) * fps / keyframe_fps) + 1, "
                   "keyframe_fps being the model's (8 for the default model; GET /readyz)"},
        "object_position": {"length": 3, "min": -POSITION_BOUND, "max": POSITION_BOUND,
                            "note": "metres, relative to the character; must also be within reach"},
        "output_frames": {"note": "frames x num_samples of one response <= IMOS_MAX_OUTPUT_FRAMES "
                          "(1000 by default; GET /readyz gives keyframe_fps)"},
        "fbx_output_frames": {"max": FBX_MAX_OUTPUT_FRAMES, "note": "frames x num_samples of one FBX file "
                              "(Blender converts it frame by frame), or IMOS_MAX_OUTPUT_FRAMES if lower"},
        **chain_limits(),
    }


def output_frames(keyframes: int, fps: float, keyframe_fps: float) -> int:
    """Frames per sample of the output (service.runtime.interpolate.sample_times counts the same)."""
    if keyframe_fps <= 0 or abs(fps - keyframe_fps) < 1e-9:
        return int(keyframes)
    return int(math.floor((keyframes - 1) / keyframe_fps * fps + 1e-6)) + 1


# ---- chained intents (`segments`; service/runtime/chain.py; limits in service/limits.py) ------------
def chain_limits() -> dict[str, Any]:
    return {"segments": {"min": SEGMENTS_MIN, "max": SEGMENTS_MAX},
            "segment_keyframes": {"min": SEGMENT_KEYFRAMES_MIN, "max": SEGMENT_KEYFRAMES_MAX,
                                  "default": "the request's keyframes (15 by default)"},
            "chain_keyframes": {"max": CHAIN_KEYFRAMES_MAX, "note": "1 + the sum of (keyframes - 1) over the "
                                "segments: each segment's first keyframe is the previous one's last"}}


# object: a library name, or an uploaded object's id (service.objects.upload.ID_PATTERN)
UPLOAD_ID_RE, UPLOAD_ID_PATTERN = ID_PATTERN, ID_SCHEMA_PATTERN
OBJECT_SCHEMA = {"anyOf": [{"type": "string", "enum": list(OBJECTS)}, {"type": "string", "pattern": UPLOAD_ID_PATTERN}]}


# intent: a vocabulary word, or free text (resolved by meaning; 422 intent_unresolved when near none)
INTENT_SCHEMA = {"anyOf": [{"type": "string", "enum": list(INTENTS)}, {"type": "string", "minLength": 1,
                                                                        "maxLength": 64}]}


MOTION_ID_PATTERN = r"^[0-9a-f]{32}$"  # matched with re.fullmatch (a "$" alone would pass a final newline)


class Convention(BaseModel):
    handedness: str = Field(description="right")
    up: str = Field(description="+Y")
    forward: str = Field(description="+Z (the character faces +Z)")
    left: str = Field(description="+X (the character's left hand side)")
    units: str = Field(description="metres")
    rotations: str = Field(description="unit quaternions [x, y, z, w], local to the parent joint")


class Skeleton(BaseModel):
    joints: list[str] = Field(description="joint names; joint j is glTF node j")
    parents: list[int] = Field(description="parent index per joint, -1 for the root")
    bind_translations: list[Vec3] = Field(description="rest (bind) local translation of each joint in its parent, metres")
    bind_rotations: list[Quat] = Field(description="rest (bind) local rotation of each joint in its parent")


class ModelInfo(BaseModel):
    name: str
    version: str
    fingerprint: str = Field(description="hash of the model bundle's manifest")
    body_model: str
    rig: str
    keyframe_fps: float = Field(description="the rate of the model's keyframes (output frames are interpolated)")


class ErrorItem(BaseModel):
    loc: list[str | int] = Field(description="where: e.g. [\"body\", \"fps\"]")
    msg: str
    type: str
    accepted: Any | None = Field(None, description="what is accepted there")
    nearest: list[str] | None = Field(None, description="nearest valid names")
    scores: list[dict[str, Any]] | None = Field(None, description="intent_unresolved: the nearest intents with their "
                                                "cosine similarity to the text ([{intent, similarity}])")


class ErrorResponse(BaseModel):
    error: str = Field(description="a short code: invalid_request, unknown_motion, not_ready, ...")
    message: str
    details: list[ErrorItem] = Field(default_factory=list)
    accepted: dict[str, Any] | None = Field(None, description="what the endpoint accepts")


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    ready: bool
    state: Literal["starting", "loading", "warming", "ready", "failed"]
    error: str | None = None
    model: ModelInfo | None = None
    load_s: float | None = None
