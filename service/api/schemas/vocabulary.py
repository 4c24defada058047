"""GET /v1/vocabulary: the intents, objects, body shape, hands, formats and limits."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from service.api.schemas.common import Vec3


class ShapeParam(BaseModel):
    min: float
    max: float
    default: float
    description: str


class ObjectInfo(BaseModel):
    name: str
    category: str
    grasp_type: str
    two_handed: bool
    extents: Vec3 = Field(description="x, y, z size, metres")
    vertices: int
    faces: int
    sites: list[dict[str, str]]
    points: list[str]
    intents: list[str]
    mesh: str = Field(description="URL of the mesh (glb)")


class IntentInfo(BaseModel):
    name: str
    objects: list[str]
    two_handed_objects: list[str]


class BodyInfo(BaseModel):
    model: str
    rig: str
    shape: dict[str, ShapeParam]


class Vocabulary(BaseModel):
    intents: list[IntentInfo]
    objects: list[ObjectInfo]
    pairs: list[list[str]]
    body: BodyInfo
    hands: list[str]
    formats: dict[str, str]
    limits: dict[str, Any]
