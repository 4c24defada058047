"""The stream messages (POST /v1/motions/stream, one a line; /v1/motions/ws, one a message)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from service.api.schemas.common import (
    MOTION_ID_PATTERN,
    Quat,
    Vec3,
)
from service.api.schemas.motions import MotionSummary
from service.limits import Holding


class StreamObject(BaseModel):
    name: str
    mesh: str = Field(description="URL of the object's mesh (glb)")


class StreamHeaderMessage(MotionSummary):
    """The first message: what the frames need and what the motion is."""

    type: Literal["header"]
    object: StreamObject
    num_samples: int


class StreamFrameSample(BaseModel):
    root_translation: Vec3 = Field(description="world position of the root joint")
    rotations: list[Quat] = Field(description="per joint: node-local rotation")
    positions: list[Vec3] | None = Field(None, description="per joint: world position (only with include_positions)")
    object: dict[str, list[float]] = Field(description="translation [3] and rotation [4] of the object frame")
    holding: Holding


class StreamFrameMessage(BaseModel):
    """One output frame of every sample, sent as soon as it exists; frames come in order."""

    type: Literal["frame"]
    frame: int = Field(description="the frame's number, from 0")
    time_s: float
    samples: list[StreamFrameSample]


class StreamEndMessage(BaseModel):
    """The last message: the motion is stored; the links fetch what POST /v1/motions returns."""

    type: Literal["end"]
    id: str = Field(pattern=MOTION_ID_PATTERN)
    links: dict[str, str] = Field(description="URLs of this motion as json, glb and gltf")
    flags: list[list[str]] = Field(description="per sample: flags from the object optimizer and the runtime")
    cached: bool = Field(description="streamed from the motion store (not generated for this request)")
    timings_ms: dict[str, float] = Field(description="server time per stage; first_frame: from the request's "
                                         "arrival to the first frame's bytes handed to the socket")
