"""The motion resource's schemas: the request (POST /v1/motions, chained intents), its normalised
form that determines the motion's id, and the JSON response."""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, Literal

from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, StrictBool, create_model, field_validator,
                      model_validator)
from pydantic_core import PydanticCustomError

from service.api.schemas.common import (CONVENTION_DOC, FPS_DECIMALS, INTENT_SCHEMA, MOTION_ID_PATTERN,
                                        OBJECT_SCHEMA, POSITION_DECIMALS, SHAPE_DECIMALS, UPLOAD_ID_RE, Convention,
                                        Coordinate, ModelInfo, Quat, Skeleton, StrictInt, Vec3, _json_integer)
from service.body.shape import DEFAULT_SHAPE, PHENOTYPES, SHAPE_DOC, SHAPE_RANGE
from service.limits import (CHAIN_KEYFRAMES_MAX, FPS_DEFAULT, FPS_MAX, FPS_MIN, KEYFRAMES_DEFAULT, KEYFRAMES_MAX,
                            KEYFRAMES_MIN, SAMPLES_MAX, SAMPLES_MIN, SEED_MAX, SEGMENT_KEYFRAMES_MAX,
                            SEGMENT_KEYFRAMES_MIN, SEGMENTS_MAX, SEGMENTS_MIN, WORK_MAX, PLACE, Hands, Holding,
                            chain_keyframes)
from service.vocabulary import INTENTS, OBJECTS, nearest


# ---- chained intents (`segments`; service/runtime/chain.py; limits in service/limits.py) ------------
class SegmentCreate(BaseModel):
    """One intent of a chain: it continues from where the previous segment left the body."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    intent: str = Field(..., max_length=64, description=f"an intent word (GET /v1/vocabulary), or {PLACE!r} as the "
                        "last segment: put the object back on the table (the hand returns to its grasp there and "
                        "lets go; not a trained intent)", json_schema_extra={"enum": [*INTENTS, PLACE]})
    keyframes: StrictInt = Field(None, ge=SEGMENT_KEYFRAMES_MIN, le=SEGMENT_KEYFRAMES_MAX, description=(
        "the segment's keyframes, its first being the previous segment's last (the join); default: the "
        "request's keyframes"))

    @field_validator("intent")
    @classmethod
    def _intent(cls, v: str) -> str:
        return _vocab_check("intent", v, (*INTENTS, PLACE))


SEGMENTS_DOC = (f"chained intents for the one object, instead of `intent`: {SEGMENTS_MIN} to {SEGMENTS_MAX} segments, "
                "each continuing from the last keyframes of the one before (the object stays in hand; offhand "
                "moves it to the other hand); the response is one motion with each segment's frame range "
                f"(`segments`). Each segment has {SEGMENT_KEYFRAMES_MIN}-{SEGMENT_KEYFRAMES_MAX} keyframes, the "
                f"chain at most {CHAIN_KEYFRAMES_MAX} (1 + the sum of keyframes - 1; else 422, type chain_limit); "
                f"the grasp's hands are the first segment's. {PLACE!r} as the last segment puts the object back on the "
                "table (anywhere else: 422, type chain_place)")


class SegmentRange(BaseModel):
    index: int
    intent: str
    keyframes: int
    keyframe_range: list[int] = Field(description="[first, last] keyframe of the chain (joins are shared)")
    frame_start: int = Field(description="first output frame of the segment")
    frame_end: int = Field(description="one past its last output frame (the next segment's frame_start)")
    start_s: float
    end_s: float


# ---- the request ----------------------------------------------------------------------------
Shape = create_model(
    "Shape",
    __config__=ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, json_schema_extra={
        "description": "Anny phenotype values, each in [0, 1]; any left out take the default 0.5."}),
    **{name: (float, Field(DEFAULT_SHAPE[name], ge=SHAPE_RANGE[0], le=SHAPE_RANGE[1], description=SHAPE_DOC[name]))
       for name in PHENOTYPES},
)


def _vocab_check(kind: str, value: str, choices: tuple[str, ...]) -> str:
    """Names as the vocabulary spells them (lower case, exactly: the schema's enum); an object may
    also be an uploaded object's id (POST /v1/objects), whose existence the runtime checks."""
    v = value
    if kind == "object" and UPLOAD_ID_RE.fullmatch(v):
        return v
    if v not in choices:
        near = nearest(v.strip().lower(), choices)
        raise PydanticCustomError(
            f"unknown_{kind}",
            "unknown {kind} {quoted}; nearest valid names: {nearest_text}; all names: GET /v1/vocabulary",
            {"kind": kind, "value": value, "quoted": repr(value), "nearest": near, "nearest_text": ", ".join(near)},
        )
    return v


class MotionCreate(BaseModel):
    """A motion synthesis request. Limits: keyframes 2-60, fps 1-120, num_samples 1-16,
    num_samples x keyframes <= 240, frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES (1000 by default),
    object_position within reach, request body <= IMOS_MAX_BODY_BYTES (16 KiB by default). Types are
    strict: integers are JSON integers, booleans JSON booleans, numbers JSON numbers."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, json_schema_extra={"examples": [
        {"intent": "drink", "object": "mug", "seed": 3},
        {"intent": "pass", "object": "camera", "shape": {"height": 0.8, "gender": 0.2}, "num_samples": 2,
         "format": "glb", "hands": "right", "object_position": [0.25, 0.9, 0.35]},
        {"segments": [{"intent": "lift"}, {"intent": "drink"}, {"intent": "pass", "keyframes": 20}], "object": "mug",
         "seed": 3},
    ], "oneOf": [{"required": ["intent"]}, {"required": ["segments"]}]})

    intent: str = Field(None, min_length=1, max_length=64, description="an intent word (GET /v1/vocabulary), or "
                        "free text (\"take a sip\"): resolved to the nearest intent by the shipped sentence encoder when "
                        "its cosine similarity reaches IMOS_INTENT_MIN_SIMILARITY (0.40), else 422 (type "
                        "intent_unresolved) with the nearest intents and their scores; the response says what it "
                        "understood (resolved_intent, intent_similarity)",
                        examples=["drink", "take a sip"], json_schema_extra=INTENT_SCHEMA)
    segments: list[SegmentCreate] = Field(None, min_length=SEGMENTS_MIN, max_length=SEGMENTS_MAX,
                                          description=SEGMENTS_DOC)
    object: str = Field(..., max_length=64, description="an object name (GET /v1/vocabulary), or the id of an "
                        "uploaded object (POST /v1/objects)", json_schema_extra=OBJECT_SCHEMA)
    shape: Shape = Field(default_factory=Shape, description="body shape (Anny phenotypes)")  # type: ignore[valid-type]
    object_position: Annotated[list[Coordinate], Field(min_length=3, max_length=3)] | None = Field(
        None, description="where the object stands at the start, metres, in the character's frame (origin on "
        "the floor under the root, +Y up, +Z ahead, +X the character's left); must be within reach for the "
        "body shape (else 422, type position_reach). Default: the model's own placement.")
    hands: Hands = Field("auto", description="which hand(s) grasp the object")
    keyframes: StrictInt = Field(KEYFRAMES_DEFAULT, ge=KEYFRAMES_MIN, le=KEYFRAMES_MAX,
                           description="keyframes the model synthesises (the motion's length)")
    fps: float = Field(FPS_DEFAULT, ge=FPS_MIN, le=FPS_MAX, description="output frame rate (interpolated)")
    seed: Annotated[int, Field(ge=0, le=SEED_MAX), BeforeValidator(_json_integer)] | None = Field(None, description="random seed; the server picks one when "
                             "left out and returns it. The same request, seed and model give the same motion and id.")
    num_samples: StrictInt = Field(1, ge=SAMPLES_MIN, le=SAMPLES_MAX, description="independent samples (animations)")
    format: Literal["json", "glb", "gltf", "fbx", "bvh"] | None = Field(
        None, description="response format; when left out, chosen by the Accept header (application/json, "
        "model/gltf-binary, model/gltf+json, application/vnd.autodesk.fbx, application/x-bvh), else json. "
        "fbx: binary FBX, one take per sample, the scene at fps (501 fbx_unavailable where the server has no "
        "Blender); bvh: one sample (`sample`) with a prop joint, metres")
    skeleton: Literal["game_engine", "mixamo"] = Field(
        "game_engine", description="glb, gltf, fbx, bvh: the rig the motion is written on: game_engine (Anny's, "
        "Unreal-mannequin bone names) or mixamo (Anny's Mixamo rig of the same body, mixamorig:* bone names)")
    sample: StrictInt = Field(0, ge=0, lt=SAMPLES_MAX, description="bvh: which sample the file holds (a BVH has "
                              "one take); below num_samples")
    include_mesh: StrictBool = Field(True, description="glb, gltf, fbx: the skinned body mesh (false: the rig and "
                                     "the object only)")
    include_positions: StrictBool = Field(False, description="JSON: world joint positions per frame")
    in_place: StrictBool = Field(False, description="remove the root's horizontal translation (both x and z: "
                                 "the root stays over the origin)")

    @field_validator("object")
    @classmethod
    def _object(cls, v: str) -> str:
        return _vocab_check("object", v, OBJECTS)

    @model_validator(mode="after")
    def _sample(self) -> MotionCreate:
        if self.format == "bvh" and self.sample >= self.num_samples:  # other formats hold every sample
            raise PydanticCustomError("sample_range", "sample {sample} is not below num_samples {n}",
                                      {"sample": self.sample, "n": self.num_samples})
        return self

    @model_validator(mode="after")
    def _intent_or_segments(self) -> MotionCreate:
        if (self.intent is None) == (self.segments is None):
            raise PydanticCustomError("intent_or_segments", "give either intent (one intent) or segments (chained "
                                      "intents), not both or neither")
        if self.segments is not None:
            places = [i for i, s in enumerate(self.segments) if s.intent == PLACE]
            if places and (places[0] == 0 or places != [len(self.segments) - 1]):
                raise PydanticCustomError("chain_place", "{place} puts the object back on the table: only as the "
                                          "last segment, after at least one other", {"place": PLACE})
            for i, seg in enumerate(self.segments):
                if seg.keyframes is None and self.keyframes > SEGMENT_KEYFRAMES_MAX:
                    raise PydanticCustomError(
                        "chain_limit", "segment {i} takes the request's keyframes {k}, over the segment limit of "
                        "{limit}", {"i": i, "k": self.keyframes, "limit": SEGMENT_KEYFRAMES_MAX})
            total = self.chain_keyframes
            if total > CHAIN_KEYFRAMES_MAX:
                raise PydanticCustomError(
                    "chain_limit", "the chain has {total} keyframes (1 + the sum of keyframes - 1 over its segments), "
                    "over the limit of {limit}; ask for fewer or shorter segments",
                    {"total": total, "limit": CHAIN_KEYFRAMES_MAX})
        return self

    def segment_keyframes(self) -> list[int]:
        return [self.keyframes if s.keyframes is None else s.keyframes for s in self.segments or []]

    @property
    def chain_keyframes(self) -> int:
        """The motion's keyframes: `keyframes`, or the chain's (its joins shared)."""
        return self.keyframes if self.segments is None else chain_keyframes(self.segment_keyframes())

    @model_validator(mode="after")
    def _work(self) -> MotionCreate:
        work = self.num_samples * self.chain_keyframes
        if work > WORK_MAX:
            raise PydanticCustomError(
                "work_limit", "num_samples x keyframes = {work} exceeds {limit}; ask for fewer samples or keyframes",
                {"work": work, "limit": WORK_MAX})
        return self


class MotionSpec(BaseModel):
    """A request normalised: every default filled in, numbers rounded. It (with the model's
    name, version and fingerprint) determines the motion and its id."""

    model_config = ConfigDict(extra="forbid")

    intent: str
    object: str
    shape: dict[str, float]
    object_position: list[float] | None
    hands: str
    keyframes: int
    fps: float
    seed: int
    num_samples: int
    in_place: bool
    intent_text: str | None = Field(None, description="the request's intent in the user's words, when it was not "
                                    "a vocabulary word (`intent` is what it was resolved to)")
    intent_similarity: float | None = Field(None, description="cosine similarity of intent_text to the resolved "
                                            "intent (not part of the id)")
    segments: list[dict[str, Any]] | None = Field(None, description="chained intents: [{intent, keyframes}] per "
                                                  "segment (`intent` is then theirs joined by '+', `keyframes` the "
                                                  "chain's)")

    @classmethod
    def from_request(cls, req: MotionCreate, seed: int, resolved: tuple[str, float] | None = None) -> MotionSpec:
        """resolved: (intent, similarity) when req.intent is free text resolved to a vocabulary intent."""
        shape = req.shape.model_dump()
        free = resolved is not None and resolved[0] != req.intent
        segments = None if req.segments is None else [
            {"intent": s.intent, "keyframes": k} for s, k in zip(req.segments, req.segment_keyframes())]
        return cls(
            intent="+".join(s["intent"] for s in segments) if segments else resolved[0] if free else req.intent,
            object=req.object, segments=segments,
            intent_text=req.intent if free else None, intent_similarity=round(float(resolved[1]), 4) if free else None,
            shape={n: round(float(shape[n]), SHAPE_DECIMALS) for n in PHENOTYPES},
            object_position=None if req.object_position is None else [
                round(float(x), POSITION_DECIMALS) + 0.0 for x in req.object_position],
            hands=req.hands, keyframes=req.chain_keyframes, fps=round(float(req.fps), FPS_DECIMALS), seed=seed,
            num_samples=req.num_samples, in_place=req.in_place,
        )

    def motion_id(self, model_name: str, model_version: str, model_fingerprint: str = "") -> str:
        """sha256 of the canonical JSON of this spec and the model identity: 32 hex digits. The
        similarity is left out, and intent_text when there is none (ids of vocabulary words as before)."""
        request = self.model_dump(exclude={"intent_similarity"})
        if request["intent_text"] is None:
            del request["intent_text"]
        if request["segments"] is None:  # ids of single-intent motions as before chains existed
            del request["segments"]
        doc = {"request": request, "model": [model_name, model_version, model_fingerprint]}
        canon = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canon.encode("utf-8")).hexdigest()[:32]


# ---- the response (documentation; handlers return pre-serialised bytes) --------------------------
class ObjectTrack(BaseModel):
    name: str
    mesh: str = Field(description="URL of the object's mesh (glb, object frame: origin at the base centre, +Y up)")
    translation: list[Vec3] = Field(description="per frame: the object frame's origin in the world")
    rotation: list[Quat] = Field(description="per frame: object frame -> world")


class Sample(BaseModel):
    index: int
    num_frames: int
    root_translation: list[Vec3] = Field(description="per frame: world position of the root joint")
    rotations: list[list[Quat]] = Field(description="per frame, per joint: node-local rotation")
    positions: list[list[Vec3]] | None = Field(None, description="per frame, per joint: world position "
                                               "(only with include_positions)")
    object: ObjectTrack
    holding: list[Holding] = Field(description="per frame: the hand(s) holding the object")
    flags: list[str] = Field(description="flags from the object optimizer and the runtime")


class MotionSummary(BaseModel):
    """What a motion is: the fields the JSON response and the stream's header both start with."""

    id: str = Field(description="deterministic id: same request, seed and model give the same id",
                    pattern=MOTION_ID_PATTERN)
    seed: int
    resolved_intent: str = Field(description="the intent the motion was made for (the request's word, or what its "
                                 "free text was resolved to)")
    intent_similarity: float = Field(description="cosine similarity of the request's free text to resolved_intent "
                                     "(1 for a vocabulary word)")
    intent_text: str | None = Field(None, description="the request's free text (null for a vocabulary word)")
    model: ModelInfo
    fps: float
    num_frames: int
    duration_s: float
    convention: Convention = Field(description=CONVENTION_DOC)
    request: MotionSpec
    skeleton: Skeleton


class MotionResponse(MotionSummary):
    samples: list[Sample]
    timings_ms: dict[str, float] = Field(description="server time per stage, milliseconds (generation stages "
                                         "as of when the motion was made; export and total for this response)")
    cached: bool = Field(description="served from the motion store (not generated for this request)")
    links: dict[str, str] = Field(description="URLs of this motion as json, glb and gltf")
    segments: list[SegmentRange] | None = Field(None, description="chained intents: each segment's intent and "
                                                "its keyframes and output frames on the motion's one time line")
