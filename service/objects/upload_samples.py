"""Meshes that are not in the library, for the upload tests, `imos objects bench` and
`imos objects check`: everyday props built another way than the library's recipes (trimesh's
primitives, revolved profiles and its manifold booleans, not `service.objects.shapes`), in the
Y-up metre frame, each with the intents it is naturally used for and the kind the upload should
infer. `as_file` writes one in a format's own conventions (STL and PLY Z-up, optionally in mm).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

Y_UP_TO_Z_UP = trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0])  # +Y -> +Z


def _revolve(profile: list[tuple[float, float]], sections: int) -> trimesh.Trimesh:
    """A closed (radius, height) profile revolved about +Y."""
    m = trimesh.creation.revolve(np.asarray(profile, float), sections=sections)  # about +Z
    m.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))  # +Z -> +Y
    return m


def _union(*parts: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(parts), engine="manifold")


def _along_x(m: trimesh.Trimesh) -> trimesh.Trimesh:
    """A primitive made along +Z turned to lie along +X."""
    m.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    return m


def mug(radius=0.04, height=0.11, wall=0.004, handle=0.03, sections=48) -> trimesh.Trimesh:
    cup = _revolve([(0, 0), (radius, 0), (radius, height), (radius - wall, height), (radius - wall, 0.006),
                    (0, 0.006)], sections)
    ring = trimesh.creation.torus(handle / 2 + 0.004, 0.0055, major_sections=sections // 2, minor_sections=12)
    ring.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))  # loop in the XY plane
    ring.apply_translation([radius + handle / 2 - 0.004, 0.55 * height, 0])
    return _union(cup, ring)


def tumbler(bottom=0.031, top=0.041, height=0.12, wall=0.003, sections=48) -> trimesh.Trimesh:
    return _revolve([(0, 0), (bottom, 0), (top, height), (top - wall, height), (bottom - wall, 0.008), (0, 0.008)],
                    sections)


def bowl(radius=0.085, height=0.07, sections=64) -> trimesh.Trimesh:
    return _revolve([(0, 0), (0.045, 0), (radius, height), (radius - 0.005, height), (0.042, 0.006), (0, 0.006)],
                    sections)


def bottle(radius=0.034, height=0.24, sections=48) -> trimesh.Trimesh:
    return _revolve([(0, 0), (radius, 0), (radius, 0.15), (0.013, 0.2), (0.013, height), (0, height)], sections)


def flask(sections=32) -> trimesh.Trimesh:
    body = trimesh.creation.box([0.075, 0.14, 0.045])
    body.apply_translation([0, 0.07, 0])
    neck = trimesh.creation.cylinder(0.012, 0.05, sections=sections)
    neck.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    neck.apply_translation([0, 0.16, 0])
    return _union(body, neck)


def box(size=(0.09, 0.06, 0.14)) -> trimesh.Trimesh:
    m = trimesh.creation.box(size)
    m.apply_translation([0, size[1] / 2, 0])
    return m


def ball(radius=0.035, subdivisions=3) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_translation([0, radius, 0])
    return m


def mallet(sections=24) -> trimesh.Trimesh:
    handle = _along_x(trimesh.creation.cylinder(0.0125, 0.26, sections=sections))
    head = trimesh.creation.box([0.045, 0.045, 0.11])
    head.apply_translation([-0.13, 0, 0])
    m = _union(handle, head)
    m.apply_translation([0, 0.0225, 0])
    return m


def baton(radius=0.02, length=0.3, sections=32) -> trimesh.Trimesh:
    m = _along_x(trimesh.creation.cylinder(radius, length, sections=sections))
    m.apply_translation([0, radius, 0])
    return m


def torch_light(sections=32) -> trimesh.Trimesh:
    m = _along_x(trimesh.creation.capsule(height=0.15, radius=0.019, count=[sections, sections]))
    m.apply_translation([0, 0.019, 0])
    return m


def cone(radius=0.04, height=0.1, sections=48) -> trimesh.Trimesh:
    return _revolve([(0, 0), (radius, 0), (0, height)], sections)


@dataclass(frozen=True)
class Sample:
    name: str
    build: Callable[..., trimesh.Trimesh]
    intents: tuple[str, ...]  # its natural intents
    kind: str  # what the upload should infer
    grasp: str = "one_hand"


SAMPLES: tuple[Sample, ...] = (
    Sample("tall_mug", mug, ("drink", "lift"), "mug"),
    Sample("espresso_cup", lambda sections=48: mug(0.03, 0.06, 0.003, 0.022, sections), ("drink",), "mug"),
    Sample("tumbler", tumbler, ("drink", "pour"), "vessel"),
    Sample("salad_bowl", bowl, ("pour", "lift"), "vessel", "two_hands"),
    Sample("bottle", bottle, ("drink", "shake"), "bottle"),
    Sample("flask", flask, ("drink",), "bottle"),
    Sample("shoebox", box, ("lift", "pass"), "box"),
    Sample("dice", lambda: box((0.05, 0.05, 0.05)), ("lift", "pass"), "box"),
    Sample("ball", ball, ("pass", "inspect"), "ball"),
    Sample("beach_ball", lambda: ball(0.1), ("lift", "pass"), "ball", "two_hands"),
    Sample("mallet", mallet, ("use", "lift"), "tool"),
    Sample("baton", baton, ("lift", "inspect"), "stick"),
    Sample("torch_light", torch_light, ("inspect", "pass"), "stick"),
    Sample("cone", cone, ("lift", "pass"), "box"),
)


def sample(name: str) -> Sample:
    for s in SAMPLES:
        if s.name == name:
            return s
    raise KeyError(f"no sample {name!r}; samples: {', '.join(s.name for s in SAMPLES)}")


def dense_mug(faces: int = 50_000) -> trimesh.Trimesh:
    """A closed mug with about `faces` faces (within ~15 %): the segment count chosen so that whole
    midpoint subdivisions (which keep it watertight) land nearest the count."""
    per_section = len(mug(sections=48).faces) / 48
    best = None
    for k in range(0, 7):
        sections = int(round(faces / 4 ** k / per_section))
        if 16 <= sections <= 400:
            m = mug(sections=sections)
            for _ in range(k):
                m = m.subdivide()
            if best is None or abs(len(m.faces) - faces) < abs(len(best.faces) - faces):
                best = m
    return best


def as_file(mesh: trimesh.Trimesh, fmt: str, millimetres: bool = False) -> bytes:
    """The mesh as a file of `fmt` in that format's up convention (STL, PLY: +Z; glTF, OBJ: +Y)."""
    m = mesh.copy()
    if fmt in ("stl", "ply"):
        m.apply_transform(Y_UP_TO_Z_UP)
    if millimetres:
        m.apply_scale(1000.0)
    out = m.export(file_type=fmt, **({"embed_buffers": True} if fmt == "gltf" else {}))
    if isinstance(out, dict):  # glTF: one file with its buffers as data: URIs
        out = out["model.gltf"]
    return out if isinstance(out, bytes) else out.encode()
