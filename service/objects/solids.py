"""The modelling kit of the object library's meshes: closed solids (`manifold3d.Manifold`) made of
primitives, sizes in metres, and `finish`, which turns a solid into the ~300-vertex trimesh the
library ships with its base centred on the origin (service/objects/shapes.py builds GRAB's 51
objects from these).

Every segment count is scaled by one level of detail (`detail`, `n_segments`): `finish` picks the
level that gives about TARGET_VERTICES vertices rather than decimating a dense mesh.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence

import manifold3d as mf
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

Solid = mf.Manifold

TARGET_VERTICES = 300  # the paper decimates every object to 300 vertices
BASE_BAND = 0.002  # vertices within 2 mm of the lowest point form the base footprint
_detail = 1.0  # scales every segment count; `finish` picks it to reach TARGET_VERTICES


def n_segments(segments: int, least: int = 4) -> int:
    """A segment count at the current level of detail."""
    return max(least, round(segments * _detail))


@contextlib.contextmanager
def detail(level: float):
    global _detail
    previous, _detail = _detail, level
    try:
        yield
    finally:
        _detail = previous


# ---- primitives (segment counts are at detail 1) -------------------------------------------------

def union(*solids: Solid) -> Solid:
    return mf.Manifold.batch_boolean(list(solids), mf.OpType.Add)


def hull(*solids: Solid) -> Solid:
    return mf.Manifold.batch_hull(list(solids))


def lathe(outline: Sequence[tuple[float, float]], axis: str = "y", segments: int = 24) -> Solid:
    """Revolve an outline of (radius, height) points about an axis through the origin.

    The outline runs from the bottom to the top with radius > 0; it is closed through the axis,
    so a vessel's outline goes up the outside wall, over the rim and down the inside wall.
    """
    pts = np.asarray(outline, float)
    closed = np.vstack([[0.0, pts[0, 1]], pts, [0.0, pts[-1, 1]]])
    solid = mf.CrossSection([closed], mf.FillRule.EvenOdd).revolve(n_segments(segments, 8))  # about Z
    return {"z": solid, "y": solid.rotate([-90, 0, 0]), "x": solid.rotate([0, 90, 0])}[axis]


def ball(center, radius: float, segments: int = 16) -> Solid:
    return mf.Manifold.sphere(radius, n_segments(segments)).translate(center)


def ellipsoid(center, radii, segments: int = 20) -> Solid:
    return mf.Manifold.sphere(1.0, n_segments(segments)).scale(radii).translate(center)


def box(center, size) -> Solid:
    return mf.Manifold.cube(size, True).translate(center)


def rounded_box(center, size, radius: float = 0.003, segments: int = 8) -> Solid:
    """A box with edges and corners rounded by `radius` (the hull of eight corner balls)."""
    half = np.asarray(size, float) / 2 - radius
    corners = [np.asarray(center) + half * s for s in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3)]
    return hull(*(ball(c, radius, segments) for c in corners))


def _z_to(direction) -> np.ndarray:
    """A rotation taking +Z onto `direction`."""
    z = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def rod(p0, p1, radius: float, radius1: float | None = None, segments: int = 12) -> Solid:
    """A cylinder (or truncated cone to `radius1`) with flat ends from p0 to p1."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    r1 = radius if radius1 is None else radius1
    cyl = mf.Manifold.cylinder(float(np.linalg.norm(p1 - p0)), radius, r1, n_segments(segments, 6))
    return cyl.transform(np.column_stack([_z_to(p1 - p0), p0]))


def tube(points, radius, segments: int = 12) -> Solid:
    """A round-ended tube along a polyline (union of hulls of consecutive balls); `radius` may
    be a scalar or one radius per point (for tapering)."""
    radii = np.broadcast_to(np.asarray(radius, float), (len(points),))
    balls = [ball(p, r, segments) for p, r in zip(points, radii)]
    return union(*(hull(a, b) for a, b in zip(balls, balls[1:])))


def ring(major: float, minor: float, axis: str = "y", segments: int = 24, tube_segments: int = 10,
         degrees: float = 360.0) -> Solid:
    """A torus (or an arc of one, starting at +X and turning about the axis) centred on the origin."""
    solid = mf.CrossSection.circle(minor, n_segments(tube_segments, 6)).translate([major, 0])
    solid = solid.revolve(n_segments(segments, 8), degrees)
    return {"z": solid, "y": solid.rotate([-90, 0, 0]), "x": solid.rotate([0, 90, 0])}[axis]


def slab(polygon, thickness: float, axis: str = "y") -> Solid:
    """A flat plate: a polygon extruded `thickness` along an axis, centred on the origin.

    axis "y": polygon points are (x, z); "z": (x, y); "x": (z, y).
    """
    plate = mf.CrossSection([np.asarray(polygon, float)], mf.FillRule.EvenOdd).extrude(thickness)
    plate = plate.translate([0, 0, -thickness / 2])  # polygon (a, b) in XY, thickness along Z
    if axis == "y":
        return plate.transform(np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0]]))
    if axis == "x":
        return plate.transform(np.array([[0.0, 0, 1, 0], [0, 1, 0, 0], [1, 0, 0, 0]]))
    return plate


def floor_cut(solid: Solid, height: float) -> Solid:
    """Slice a flat bottom off at `height` and set the cut on y = 0."""
    return solid.trim_by_plane([0, 1, 0], height).translate([0, -height, 0])


# ---- basic shapes (the library's small / medium / large ones) ------------------------------------

def cube(edge: float) -> Solid:
    return rounded_box((0, edge / 2, 0), (edge,) * 3, 0.002 + 0.02 * edge)


def sphere(diameter: float) -> Solid:
    return ball((0, diameter / 2, 0), diameter / 2, 24)


def cylinder(diameter: float, height: float) -> Solid:
    r, e = diameter / 2, 0.002 + 0.02 * diameter  # edge rounding
    return lathe([(r - e, 0), (r - 0.3 * e, 0.3 * e), (r, e), (r, height - e), (r - 0.3 * e, height - 0.3 * e),
                  (r - e, height)], segments=32)


def pyramid(base: float, height: float) -> Solid:
    """A square pyramid with slightly rounded edges."""
    e = 0.002 + 0.02 * base
    corners = [ball((sx * (base / 2 - e), e, sz * (base / 2 - e)), e, 12) for sx in (-1, 1) for sz in (-1, 1)]
    return hull(*corners, ball((0, height - e, 0), e, 12))


def torus(outer_diameter: float, tube_diameter: float) -> Solid:
    """A ring lying flat on the table."""
    r = tube_diameter / 2
    return ring(outer_diameter / 2 - r, r, segments=40, tube_segments=16).translate([0, r, 0])


# ---- from a solid to the shipped mesh ------------------------------------------------------------

def base_centre(vertices: np.ndarray) -> np.ndarray:
    """Centre of the footprint, at the lowest height: the area centroid of the convex hull of
    the vertices within BASE_BAND of the lowest one (their mean where they are collinear)."""
    bottom = vertices[:, 1].min()
    feet = vertices[vertices[:, 1] <= bottom + BASE_BAND][:, [0, 2]]
    try:
        ring_ = feet[ConvexHull(feet).vertices]
    except QhullError:  # a point or a line
        x, z = feet.mean(axis=0)
    else:
        a, b = ring_, np.roll(ring_, -1, axis=0)
        cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
        x, z = ((a + b) * cross[:, None]).sum(axis=0) / (3 * cross.sum())
    return np.array([x, bottom, z])


def finish(build: Callable[[], Solid], target_vertices: int = TARGET_VERTICES) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Build a solid at the level of detail that gives about `target_vertices` vertices, and set
    its base centre on the origin.

    Rather than decimating a dense mesh (which folds thin walls and blades), every segment count
    is scaled by one factor, found by bisection. Returns the watertight mesh and the offset that
    was added to the design-frame coordinates.
    """
    best, lo, hi = None, np.log(0.15), np.log(6.0)
    for _ in range(14):
        level = float(np.exp((lo + hi) / 2))
        with detail(level):
            solid = build().simplify(1e-5)  # drop vertices that shape nothing (coplanar fans)
        count = solid.num_vert()
        if best is None or abs(count - target_vertices) < abs(best.num_vert() - target_vertices):
            best = solid
        if abs(count - target_vertices) <= 0.05 * target_vertices:
            break
        if count < target_vertices:
            lo = np.log(level)
        else:
            hi = np.log(level)
    if len(best.decompose()) != 1:
        raise ValueError("the parts of the object do not all touch")
    raw = best.to_mesh()
    mesh = trimesh.Trimesh(np.array(raw.vert_properties)[:, :3], np.array(raw.tri_verts), process=True)
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise ValueError("parts touch at a point or an edge (the surface is pinched)")
    offset = -base_centre(mesh.vertices)
    mesh.apply_translation(offset)
    return mesh, offset
