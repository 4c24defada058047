"""Uploaded objects (POST /v1/objects, GET /v1/objects/{id}; service/api/routers/objects.py)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from service.api.schemas.common import UPLOAD_ID_PATTERN, Vec3


class UploadedSite(BaseModel):
    name: str
    hand: Literal["left", "right", "any"]
    position: Vec3 = Field(description="palm centre target, object frame, metres")
    palm_normal: Vec3 = Field(description="unit, from the palm into the object")
    thumb_dir: Vec3 = Field(description="unit, across the palm from the little finger to the thumb")


class ConditionWeight(BaseModel):
    object: str = Field(description="a library object")
    weight: float


class ConditionNearest(BaseModel):
    object: str
    distance: float = Field(description="shape-descriptor distance (0: the same shape and size)")


class ObjectCondition(BaseModel):
    descriptor: str
    nearest: list[ConditionNearest] = Field(description="the library objects it resembles most, nearest first")
    by_intent: dict[str, list[ConditionWeight]] = Field(description="per supported intent: the blend of library "
                                                        "one-hots the networks are conditioned on")


class MeshCounts(BaseModel):
    vertices: int
    faces: int


class ObjectUpload(BaseModel):
    """An uploaded object: its id (use it as `object` in POST /v1/motions) and what was inferred."""

    id: str = Field(pattern=UPLOAD_ID_PATTERN, description="content-addressed: the same file and options give "
                    "the same id")
    name: str
    created: bool = Field(description="false when this file was already stored (the stored object is returned)")
    kind: Literal["mug", "vessel", "bottle", "tool", "stick", "ball", "box"]
    intents: list[str] = Field(description="the intents it supports (given, or inferred from its kind)")
    grasp: Literal["one_hand", "two_hands"]
    extents: Vec3 = Field(description="x, y, z size in the object frame, metres")
    mesh: MeshCounts = Field(description="the full mesh the outputs show")
    decimated: MeshCounts = Field(description="the mesh the grasp and the optimizer use (~300 vertices)")
    sites: list[UploadedSite]
    points: dict[str, Vec3] = Field(description="functional points, object frame: use (what the intent brings to "
                                    "the body), top, ...")
    condition: ObjectCondition
    inferred: dict[str, Any] = Field(description="units, up axis, orientation, size check, kind and how each was "
                                     "found; rotation and translation take the file's coordinates (times "
                                     "metres_per_unit) to the object frame")
    source: dict[str, Any] = Field(description="the file as uploaded: format, bytes, vertices, faces, repair")
    links: dict[str, str] = Field(description="self (this document) and mesh (glb)")
    timings_ms: dict[str, float] | None = Field(None, description="POST: server time per stage")
