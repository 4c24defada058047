"""Uploaded objects: a user's mesh read, checked, decimated and given what the library objects
carry by hand (size, frame, grasp sites, functional points, intents, a condition).

    prepare(data, options) -> UploadedObject      (pure: bytes in, object out; raises UploadError)

What is inferred, in the object frame of `service.objects.library` (+Y up, metres, origin at the
base centre, handles +X, the drinking side +Z, long objects along X with the held end at +X):

- size: the file's units (given, or the first of m, cm, mm, in that makes the largest side a
  hand-held size, HAND_HELD_M) times an optional scale, checked against HAND_HELD_M;
- rest orientation: the given up axis (default: the format's convention) turned onto +Y, then
  tilted onto the nearest flat side of the convex hull within FLAT_TILT_DEG (a flat side down);
  `up="auto"` takes the hull's most stable flat side;
- turn about +Y: a handle (a thin loop: genus >= 1 and a radial protrusion) to +X, else the
  longest horizontal axis along X, the thinner end (the handle) at +X;
- origin: the base centre (`solids.base_centre`, as the library's meshes);
- a kind (mug, vessel, bottle, tool, stick, ball, box) from the shape, which picks the grasp sites
  (principal axes, the handle, the narrowest graspable section) and the functional points (a rim
  to drink from, a cap, the working end), unless the user gives the `use` point;
- the intents the kind supports (the basic four plus its natural ones), unless given.

The optimizer and the grasp initialiser get the mesh decimated to the library's ~300 vertices
(`fast_simplification`, after vertex clustering for very dense meshes); the full mesh is kept for
the outputs (glTF). Limits (README, "Your own objects"): service/objects/upload_limits.py; reading,
repair and decimation: service/objects/upload_mesh.py.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from service.objects import library as L
from service.objects.ids import ID_PATTERN, ID_PREFIX, is_upload_id  # noqa: F401 (re-exported)
from service.objects.solids import base_centre
from service.objects.upload_limits import (  # noqa: F401 (FORMATS, LIMITS, TARGET_VERTICES re-exported)
    BASIC_INTENTS,
    DEFAULT_UP,
    FLAT_SHARE,
    FLAT_TILT_DEG,
    FORMATS,
    GRASPS,
    GRIP_WIDTH_M,
    HAND_HELD_M,
    KIND_INTENTS,
    LIMITS,
    MIN_THICKNESS_M,
    TARGET_VERTICES,
    TWO_HAND_LENGTH_M,
    TWO_HAND_WIDTH_M,
    UNITS,
    UP_AXES,
    UploadError,
)
from service.objects.upload_mesh import (  # noqa: F401 (sniff_format re-exported)
    clean,
    decimate,
    open_edge_fraction,
    read_mesh,
    sniff_format,
)
from service.vocabulary import INTENTS, nearest


@dataclass(frozen=True)
class UploadOptions:
    format: str  # one of FORMATS
    name: str | None = None
    units: str | None = None  # None: inferred
    scale: float = 1.0  # times the units
    up: str | None = None  # None: the format's convention
    grasp: str | None = None  # None: inferred from the size
    intents: tuple[str, ...] | None = None
    use_point: tuple[float, float, float] | None = None  # in the file's coordinates and units

    def canonical(self) -> dict:
        """What the id is made of besides the bytes (the name is a label, not part of the id)."""
        return {"format": self.format, "units": self.units, "scale": round(float(self.scale), 9), "up": self.up,
                "grasp": self.grasp, "intents": None if self.intents is None else sorted(self.intents),
                "use_point": None if self.use_point is None else [round(float(v), 9) for v in self.use_point]}


def object_id(data: bytes, options: UploadOptions) -> str:
    """Content-addressed: sha256 of the file's bytes and the options that change the object."""
    h = hashlib.sha256(data)
    h.update(json.dumps(options.canonical(), sort_keys=True).encode())
    return ID_PREFIX + h.hexdigest()[:24]


@dataclass(eq=False)
class UploadedObject:
    id: str
    name: str
    spec: L.ObjectSpec  # the decimated mesh, sites and points: what the grasp and optimizer use
    full_mesh: trimesh.Trimesh  # in the same object frame: what the outputs show
    kind: str
    intents: tuple[str, ...]
    library_distances: dict[str, float]  # shape-descriptor distance to each library object
    inferred: dict = field(default_factory=dict)  # JSON-able: what was found and how
    source: dict = field(default_factory=dict)  # JSON-able: format, bytes, input counts


# ---- size and orientation --------------------------------------------------------------------------


def metres_per_unit(extent: float, units: str | None, scale: float) -> tuple[float, str]:
    """The factor to metres and the units used (given, or inferred from the largest side)."""
    if units is not None:
        if units not in UNITS:
            raise UploadError(422, "invalid_units", f"units {units!r}; accepted: {', '.join(UNITS)}")
        return UNITS[units] * scale, units
    for name, k in UNITS.items():
        if HAND_HELD_M[0] <= extent * k * scale <= HAND_HELD_M[1]:
            return k * scale, name
    return scale, "m"  # refused by the size check, which says what was found


_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


def rotation_between(a, b) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit vector a to unit vector b."""
    a, b = np.asarray(a, float) / np.linalg.norm(a), np.asarray(b, float) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-9:  # opposite: half a turn about any perpendicular axis
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def flat_sides(points: np.ndarray) -> list[tuple[np.ndarray, float, bool]]:
    """Flat sides of the convex hull of points (N, 3): (outward normal, share of the hull's area,
    stable), largest first; stable when the centroid's projection falls inside the side."""
    hull = trimesh.convex.convex_hull(points)
    centre = hull.center_mass if hull.is_volume else points.mean(0)
    out = []
    for facet, normal, area in zip(hull.facets, hull.facets_normal, hull.facets_area):
        tri = hull.triangles[facet]  # (k, 3, 3)
        foot = centre - ((centre - tri[0, 0]) @ normal) * normal
        inside = trimesh.triangles.points_to_barycentric(tri, np.repeat(foot[None], len(tri), 0))
        out.append((normal, float(area) / hull.area, bool(((inside >= -1e-6).all(1)).any())))
    return sorted(out, key=lambda s: -s[1])


def rest_rotation(points: np.ndarray, up: str) -> tuple[np.ndarray, str]:
    """The rotation (3, 3) putting the object on a flat side, and how it was chosen."""
    if up == "auto":
        sides = [s for s in flat_sides(points) if s[2]]
        if not sides:
            return np.eye(3), "auto: no stable flat side; kept as given with +y up"
        return rotation_between(sides[0][0], [0, -1, 0]), "auto: the largest stable flat side down"
    r = rotation_between(_AXES[up], [0, 1, 0])
    turned = points @ r.T
    cos_max = math.cos(math.radians(FLAT_TILT_DEG))
    for normal, share, stable in flat_sides(turned):
        if stable and -normal[1] >= cos_max and share >= FLAT_SHARE:
            tilt = math.degrees(math.acos(min(1.0, -normal[1])))
            how = f"{up} up" + (f", tilted {tilt:.1f} degrees onto its flat side" if tilt > 0.05 else ", on its flat side")
            return rotation_between(normal, [0, -1, 0]) @ r, how
    return r, f"{up} up (no flat side within {FLAT_TILT_DEG:g} degrees: rests on a curved base)"


def yaw_matrix(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # about +Y: +X towards -Z for angle > 0


# ---- sections and kinds ----------------------------------------------------------------------------


@dataclass
class Profile:
    """The object's cross-sections along an axis: per band, the centre and the width."""

    axis: int  # 0 = x, 1 = y
    lo: float
    hi: float
    centres: np.ndarray  # (B,) band centres along the axis
    widths: np.ndarray  # (B,) largest extent across the axis within the band (nan when empty)
    mid: np.ndarray  # (B, 3) centre of the band's points


def profile(points: np.ndarray, axis: int, bands: int = 20) -> Profile:
    lo, hi = float(points[:, axis].min()), float(points[:, axis].max())
    edges = np.linspace(lo, hi, bands + 1)
    idx = np.clip(np.searchsorted(edges, points[:, axis], side="right") - 1, 0, bands - 1)
    widths, mids = np.full(bands, np.nan), np.zeros((bands, 3))
    others = [a for a in range(3) if a != axis]
    for b in range(bands):
        p = points[idx == b]
        if len(p):
            widths[b] = float(np.ptp(p[:, others], 0).max())
            mids[b] = (p.min(0) + p.max(0)) / 2
    return Profile(axis, lo, hi, (edges[:-1] + edges[1:]) / 2, widths, mids)


def narrowest_graspable(prof: Profile, lo_frac: float, hi_frac: float) -> int:
    """The band of the narrowest section a hand can close around within [lo_frac, hi_frac] of the
    axis; the narrowest there when none is graspable (a hand then holds it as it can)."""
    t = (prof.centres - prof.lo) / max(prof.hi - prof.lo, 1e-9)
    inside = np.nonzero((t >= lo_frac) & (t <= hi_frac) & np.isfinite(prof.widths))[0]
    if len(inside) == 0:
        inside = np.nonzero(np.isfinite(prof.widths))[0]
    ok = [b for b in inside if GRIP_WIDTH_M[0] <= prof.widths[b] <= GRIP_WIDTH_M[1]]
    return int(min(ok or list(inside), key=lambda b: prof.widths[b]))


def genus(mesh: trimesh.Trimesh) -> int:
    """Handles (through-holes) of a closed mesh, from its Euler number, summed over its bodies."""
    if not mesh.is_watertight:
        return 0
    bodies = max(1, len(mesh.split(only_watertight=False)))
    return max(0, (2 * bodies - int(mesh.euler_number)) // 2)


def find_handle(points: np.ndarray, loops: int) -> tuple[float, float] | None:
    """(azimuth about +Y, height) of a handle: points standing out radially from the body in one
    direction, on a mesh with a through-hole. None when there is none."""
    if loops < 1:
        return None
    r = np.hypot(points[:, 0], points[:, 2])
    prof_bands = np.clip(((points[:, 1] - points[:, 1].min()) / max(np.ptp(points[:, 1]), 1e-9) * 10).astype(int), 0, 9)
    body_r = np.array([np.percentile(r[prof_bands == b], 50) if (prof_bands == b).any() else 0 for b in range(10)])
    out = r > 1.3 * body_r[prof_bands] + 0.006
    share = out.mean()
    if not 0.01 <= share <= 0.4:
        return None
    az = np.arctan2(points[out, 2], points[out, 0])
    resultant = np.hypot(np.cos(az).mean(), np.sin(az).mean())
    if resultant < 0.7:  # all round: a rim or a flange, not a handle
        return None
    return float(np.arctan2(np.sin(az).mean(), np.cos(az).mean())), float(np.median(points[out, 1]))


def open_top(mesh: trimesh.Trimesh, height: float) -> float:
    """Depth of the cavity under the top's centre (0 when the top is closed): a ray down the axis."""
    hits, _, _ = mesh.ray.intersects_location([[0, height + 1.0, 0]], [[0, -1.0, 0]])
    if len(hits) == 0:
        return height  # nothing on the axis: a ring or a tube, open through
    return float(height - hits[:, 1].max())


# ---- the object ------------------------------------------------------------------------------------


def _unit_aim(name, hand, at, palm, thumb):
    return L._Aim(name, hand, tuple(float(v) for v in at), np.asarray(palm, float), np.asarray(thumb, float))


X, Y, Z = np.eye(3)


def classify(mesh: trimesh.Trimesh, points: np.ndarray, loops: int) -> tuple[str, dict]:
    """The kind of object and the facts it was told by."""
    ext = mesh.extents
    height, horiz = float(ext[1]), float(max(ext[0], ext[2]))
    facts = {"extents_m": [round(float(e), 4) for e in ext], "loops": loops}
    depth = open_top(mesh, height)
    facts["top_cavity_m"] = round(depth, 4)
    if find_handle(points, loops) is not None and height > 0.3 * horiz:
        return "mug", facts
    if horiz > 2.2 * max(height, float(min(ext[0], ext[2]))) and ext[0] >= ext[2]:
        prof = profile(points, 0)
        ends = np.nanmean(prof.widths[:4]), np.nanmean(prof.widths[-4:])
        facts["end_widths_m"] = [round(float(e), 4) for e in ends]
        return ("tool" if max(ends) > 1.5 * min(ends) else "stick"), facts
    if depth > 0.3 * height and height > 0.015:
        return "vessel", facts
    prof = profile(points, 1)
    top_w = np.nanmean(prof.widths[-3:])
    body_w = np.nanmax(prof.widths)
    if height > 1.6 * horiz and top_w < 0.7 * body_w:
        return "bottle", facts
    # Sphericity (Wadell): the area of the ball of the same volume over the area; 1 for a ball, 0.81 a cube.
    sphericity = math.pi ** (1 / 3) * (6 * mesh.volume) ** (2 / 3) / mesh.area if mesh.is_watertight else 0.0
    facts["sphericity"] = round(float(sphericity), 3)
    if ext.min() > 0.8 * float(ext.max()) and sphericity > 0.9:
        return "ball", facts
    return "box", facts


def canonical_yaw(points: np.ndarray, loops: int) -> tuple[float, str]:
    """The turn about +Y that puts the handle at +X, else the longest horizontal axis along X with
    the thinner end at +X."""
    handle = find_handle(points, loops)
    if handle is not None:
        return handle[0], "handle to +X"
    xz = points[:, [0, 2]] - points[:, [0, 2]].mean(0)
    w, v = np.linalg.eigh(np.cov(xz.T))
    major = v[:, -1]
    angle = math.atan2(major[1], major[0])  # yaw_matrix(angle): x' = cos(a) x + sin(a) z = the major axis
    if w[-1] < 1.1 * w[0]:
        return 0.0, "round in plan: turn kept"
    turned = points @ yaw_matrix(angle).T
    prof = profile(turned, 0)
    head, tail = np.nanmean(prof.widths[:5]), np.nanmean(prof.widths[-5:])
    if tail > head:  # the thinner end (the handle) goes to +X
        angle += math.pi
    return angle, "longest horizontal axis along X, thinner end at +X"


def _rim(points: np.ndarray, height: float, towards: np.ndarray) -> np.ndarray:
    """A point on the top rim on the side `towards` (a horizontal unit vector)."""
    top = points[points[:, 1] > height - max(0.004, 0.04 * height)]
    reach = float((top[:, [0, 2]] @ towards[[0, 2]]).max())
    return np.array([0.0, height, 0.0]) + towards * max(reach - 0.003, 0.0)


def sites_and_points(kind: str, mesh: trimesh.Trimesh, points: np.ndarray, two_hands: bool):
    """The aims (palm approach rays) and functional points of a kind, object frame."""
    ext = mesh.extents
    h = float(ext[1])
    aims, pts = [], {}
    if kind in ("tool", "stick"):
        prof = profile(points, 0)
        band = narrowest_graspable(prof, 0.55, 0.9) if kind == "tool" else narrowest_graspable(prof, 0.4, 0.75)
        grip = prof.mid[band]
        head = prof.mid[int(np.nanargmax(np.where(np.arange(len(prof.widths)) < 5, prof.widths, -np.inf)))] \
            if kind == "tool" else prof.mid[1]
        if two_hands:
            span = 0.3 * float(ext[0])
            aims += [_unit_aim("body_left", "left", (grip[0] - span, grip[1], grip[2]), -Y, X),
                     _unit_aim("body_right", "right", (grip[0], grip[1], grip[2]), -Y, -X)]
        aims.append(_unit_aim("handle", "any", grip, -Y, -X))
        pts["use"] = L._OnSurface((float(head[0]), float(head[1]), float(head[2])), -Y)
        return aims, pts, "narrowest graspable section of the handle end, taken from above"
    prof = profile(points, 1)
    if kind == "mug":
        handle_y = find_handle(points, genus(mesh))[1]
        aims += [_unit_aim("handle", "any", (0, handle_y, 0), -X, Y), _unit_aim("body", "any", (0, 0.5 * h, 0), -Z, Y)]
        pts["use"] = _rim(points, h, Z)
        return aims, pts, "the handle (a thin loop) from +X; the rim at +Z to drink from"
    if kind == "bottle":
        band = narrowest_graspable(prof, 0.2, 0.65)
        y = float(prof.centres[band])
        aims += [_unit_aim("body", "any", (0, y, 0), -X, Y), _unit_aim("cap", "any", (0, h, 0), -Y, Z)]
        pts["use"] = np.array([0.0, h, 0.0])
        pts["cap"] = np.array([0.0, h, 0.0])
        how = "the narrowest graspable section of the body; the cap at the top"
    elif kind == "vessel":
        band = narrowest_graspable(prof, 0.25, 0.7)
        y = float(prof.centres[band])
        aims += [_unit_aim("side", "any", (0, y, 0), -X, Y), _unit_aim("front", "any", (0, y, 0), -Z, Y)]
        pts["use"] = _rim(points, h, Z)
        pts["spout"] = _rim(points, h, -X)
        how = "the narrowest graspable section; the rim at +Z to drink from, at -X to pour"
    else:  # ball, box: the palm along the shorter horizontal axis, or from above
        y = 0.5 * h if kind == "ball" else float(prof.centres[narrowest_graspable(prof, 0.3, 0.7)])
        palm, name = (-Z, "front") if ext[0] > 1.15 * ext[2] else (-X, "side")
        aims += [_unit_aim(name, "any", (0, y, 0), palm, Y), _unit_aim("top", "any", (0, h, 0), -Y, Z)]
        pts["use"] = np.array([0.0, h, 0.0])
        how = "principal axes: the palm across the shorter horizontal side; the top as the use point"
    if two_hands:
        aims = [_unit_aim("side_left", "left", (0, y, 0), X, Y), _unit_aim("side_right", "right", (0, y, 0), -X, Y)] + aims
    return aims, pts, how


def inferred_intents(kind: str, given: tuple[str, ...] | None) -> tuple[str, ...]:
    if given is None:
        return BASIC_INTENTS + KIND_INTENTS[kind]
    bad = [i for i in given if i not in INTENTS]
    if bad:
        raise UploadError(422, "unknown_intent", f"unknown intent {bad[0]!r}; nearest valid: "
                          f"{', '.join(nearest(bad[0], INTENTS))}", accepted={"intents": list(INTENTS)})
    return tuple(dict.fromkeys(given))


def _to_frame(m: trimesh.Trimesh, r: np.ndarray, k: float, offset: np.ndarray) -> trimesh.Trimesh:
    out = trimesh.Trimesh(np.asarray(m.vertices) @ (k * r).T + offset, m.faces, process=False)
    return out


def prepare(data: bytes, options: UploadOptions) -> UploadedObject:
    """An upload in, the object out (nothing stored). Raises UploadError."""
    from service.objects.resemblance import library_distances

    raw = read_mesh(data, options.format)
    full = clean(raw)
    if not (isinstance(options.scale, (int, float)) and math.isfinite(options.scale) and options.scale > 0):
        raise UploadError(422, "invalid_scale", f"scale {options.scale!r}; accepted: a positive number")
    up = options.up or DEFAULT_UP[options.format]
    if up not in UP_AXES:
        raise UploadError(422, "invalid_up", f"up {up!r}; accepted: {', '.join(UP_AXES)}")
    if options.grasp is not None and options.grasp not in GRASPS:
        raise UploadError(422, "invalid_grasp", f"grasp {options.grasp!r}; accepted: {', '.join(GRASPS)}")
    k, units = metres_per_unit(float(full.extents.max()), options.units, float(options.scale))
    largest = float(full.extents.max()) * k
    if not HAND_HELD_M[0] <= largest <= HAND_HELD_M[1]:
        raise UploadError(422, "implausible_size", f"the largest side is {largest:.4g} m in {units} (x {options.scale:g}); "
                          f"a hand-held object is {HAND_HELD_M[0]}-{HAND_HELD_M[1]} m: give units or scale")
    if float(full.extents.min()) * k < MIN_THICKNESS_M:
        raise UploadError(422, "degenerate", f"the thinnest side is {1000 * float(full.extents.min()) * k:.2g} mm; "
                          f"a solid needs at least {1000 * MIN_THICKNESS_M:g} mm")
    small = decimate(full)
    # Rest orientation and turn from the small mesh (its hull and sections), applied to both.
    centre = full.bounds.mean(0)
    pts0 = (np.asarray(small.vertices) - centre) * k
    r_up, how_up = rest_rotation(pts0, up)
    pts1 = pts0 @ r_up.T
    pts1 -= base_centre(pts1)
    small1 = trimesh.Trimesh(pts1, small.faces, process=False)
    loops = genus(small1)
    sample = _surface_points(small1)
    yaw, how_yaw = canonical_yaw(sample, loops)
    rot = yaw_matrix(yaw) @ r_up
    small2 = _to_frame(small, rot, k, -k * centre @ rot.T)
    offset = -base_centre(np.asarray(small2.vertices))
    small2.apply_translation(offset)
    full2 = _to_frame(full, rot, k, -k * centre @ rot.T + offset)
    sample = _surface_points(small2)
    kind, facts = classify(small2, sample, loops)
    narrow = float(min(small2.extents[0], small2.extents[2]))
    long_ = kind in ("tool", "stick")
    two = options.grasp == "two_hands" if options.grasp else bool(
        small2.extents[0] > TWO_HAND_LENGTH_M if long_ else narrow > TWO_HAND_WIDTH_M)
    aims, points, how_sites = sites_and_points(kind, small2, sample, two)
    if options.use_point is not None:
        p = np.asarray(options.use_point, float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise UploadError(422, "invalid_point", "use_point must be three finite numbers x,y,z (file units)")
        points["use"] = ((p - centre) * k) @ rot.T + offset
    oid = object_id(data, options)
    spec = _spec(oid, small2, aims, points, kind, two)
    intents = inferred_intents(kind, options.intents)
    name = options.name or oid
    distances = library_distances(small2)
    inferred = {
        "units": units, "metres_per_unit": k, "scale": options.scale, "up": up,
        "orientation": f"{how_up}; {how_yaw}", "rotation": rot.round(6).tolist(),
        "translation": (-k * centre @ rot.T + offset).round(6).tolist(),
        "extents_m": [round(float(e), 4) for e in small2.extents],
        "size_check": {"largest_side_m": round(largest, 4), "hand_held_range_m": list(HAND_HELD_M), "ok": True},
        "kind": kind, "kind_facts": facts, "grasp": "two_hands" if two else "one_hand",
        "sites_from": how_sites, "use_point": "given" if options.use_point is not None else "inferred",
    }
    source = {"format": options.format, "bytes": len(data), "vertices": int(len(raw.vertices)),
              "faces": int(len(raw.faces)), "open_edge_fraction": round(open_edge_fraction(full), 5),
              "watertight": bool(full.is_watertight)}
    return UploadedObject(id=oid, name=name, spec=spec, full_mesh=full2, kind=kind, intents=intents,
                          library_distances=distances, inferred=inferred, source=source)


def _surface_points(mesh: trimesh.Trimesh, count: int = 3000) -> np.ndarray:
    """Deterministic surface samples (area-weighted, seed 0) with the vertices: (N, 3)."""
    pts, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
    return np.concatenate([np.asarray(mesh.vertices), pts])


def _spec(oid: str, mesh: trimesh.Trimesh, aims, points: dict, kind: str, two: bool) -> L.ObjectSpec:
    tri = mesh.vertices[mesh.faces]
    zero = np.zeros(3)
    sites = []
    for aim in aims:
        try:
            sites.append(L._fit_site(aim, tri, zero))
        except ValueError:  # the approach misses a thin part: that site is left out
            continue
    if not sites:
        raise UploadError(422, "no_grasp_site", "no grasp site could be placed on the mesh (every palm approach "
                          "misses it); is it a solid object?")
    fitted = {}
    for key, p in points.items():
        try:
            fitted[key] = L._fit_point(p, tri, zero)
        except ValueError:
            fitted[key] = L._frozen(p.at if isinstance(p, L._OnSurface) else p)
    fitted["top"] = L._frozen([0.0, float(mesh.vertices[:, 1].max()), 0.0])
    grasp_type = {"mug": "handle", "ball": "spherical"}.get(kind, "power")
    return L.ObjectSpec(name=oid, category=f"uploaded:{kind}", grasp_type=grasp_type, two_handed=two,
                        extents=tuple(float(e) for e in mesh.extents), mesh=mesh, sites=tuple(sites), points=fitted)
