"""The object library: GRAB's 51 objects with meshes, grasp sites and functional points.

Object frame (a fixed project convention):

- right-handed, +Y up, metres; the object upright in its resting pose, lying flat where it
  lies on a table (knife, phone, flute, ...); origin at the centre of its base footprint, so
  min y = 0 and the base is centred on x = z = 0;
- objects are modelled as seen by their user standing at +Z and facing -Z: the user's right
  is +X, their left -X. So handles point +X (mug, teapot, frying pan); the side one drinks
  from, reads or looks through faces +Z (mug lips, clock face, camera viewfinder, binocular
  eyepieces); elongated objects lie along X with the held end at +X and the working end at -X
  (knife blade, hammer head, toothbrush bristles, flashlight beam, toothpaste cap, flute head
  joint); blades and striking faces point -Z; figurines face +Z. To set an object in front of
  a character that faces +Z (the glTF output frame), turn it 180 degrees about +Y.

A `GraspSite` is where the centre of the palm goes: `position` about 1.5 cm outside the
surface, `palm_normal` pointing from the palm into the object, `thumb_dir` across the palm
from the little-finger side to the thumb/index side. The fingers then run along
`site.finger_dir(hand)`. Sites with hand "any" are oriented so that a right hand takes them
naturally; two-handed objects (and objects with a two-handed use) also have "left" and
"right" sites meant to be used together.

Sites and points below are written in each builder's design frame; the build moves the mesh
by a small offset to centre its base exactly, stores that offset with the mesh, and sites and
points follow it. Site positions are found by casting the palm's approach ray onto the mesh.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from service.objects import shapes, solids
from service.objects.ids import is_upload_id
from service.vocabulary import OBJECTS, nearest

log = logging.getLogger(__name__)

ASSET = Path(__file__).with_name("meshes.npz")
STANDOFF = 0.015  # palm centre distance outside the surface, metres
HANDS = ("left", "right", "any")
GRASP_TYPES = ("power", "pinch", "spherical", "handle")

X, Y, Z = np.eye(3)


@dataclass(frozen=True, eq=False)
class GraspSite:
    name: str
    hand: str  # "left", "right" or "any"
    position: np.ndarray  # (3,) target of the palm centre, object frame
    palm_normal: np.ndarray  # (3,) unit, from the palm into the object
    thumb_dir: np.ndarray  # (3,) unit, perpendicular to palm_normal, little finger -> thumb side

    def finger_dir(self, hand: str) -> np.ndarray:
        """The direction the fingers point for a `hand` ("left" or "right") taking this site."""
        if hand not in ("left", "right"):
            raise ValueError(f"hand must be 'left' or 'right', not {hand!r}")
        pair = (self.palm_normal, self.thumb_dir) if hand == "right" else (self.thumb_dir, self.palm_normal)
        return _cross(*pair)

    def to_dict(self) -> dict:
        return {"name": self.name, "hand": self.hand, "position": self.position.tolist(),
                "palm_normal": self.palm_normal.tolist(), "thumb_dir": self.thumb_dir.tolist()}


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    name: str
    category: str  # vessel, tool, toiletry, food, device, wearable, instrument, toy, shape
    grasp_type: str  # power, pinch, spherical, handle
    two_handed: bool  # held with both hands by default
    extents: tuple[float, float, float]  # x, y, z size, metres
    mesh: trimesh.Trimesh = field(repr=False)  # shared: copy before modifying
    sites: tuple[GraspSite, ...] = field(repr=False)
    # "use" (the point brought to the body target), "top" = (0, height, 0) (the centre of the
    # top, in the air over a mug's opening), and per object extras such as "spout", "lens"
    points: dict[str, np.ndarray] = field(repr=False)

    def site(self, name: str) -> GraspSite:
        for s in self.sites:
            if s.name == name:
                return s
        raise KeyError(f"{self.name} has no grasp site {name!r}; it has {[s.name for s in self.sites]}")

    def sites_for(self, hand: str) -> tuple[GraspSite, ...]:
        """Sites a `hand` ("left"/"right") can take: its own, then the "any" sites."""
        return tuple(s for s in self.sites if s.hand == hand) + tuple(s for s in self.sites if s.hand == "any")


# --------------------------------------------------------------------------------------------
# Recipes: how each object is built, held and used (design-frame coordinates)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Aim:
    """A grasp site before it meets the mesh: the palm comes along `palm` towards `at`."""
    name: str
    hand: str
    at: tuple[float, float, float]
    palm: np.ndarray
    thumb: np.ndarray
    standoff: float = STANDOFF


@dataclass(frozen=True)
class _OnSurface:
    """A point found on the surface: where a ray travelling along `towards` meets it on its
    way to `at`."""
    at: tuple[float, float, float]
    towards: np.ndarray


@dataclass(frozen=True)
class _Recipe:
    build: Callable[[], shapes.Solid]
    category: str
    grasp_type: str
    sites: tuple[_Aim, ...]
    points: dict
    two_handed: bool = False


def side(at, name="side", hand="any"):
    """A side grasp from +X (palm facing -X, thumb up): the right hand's fingers wrap the far side."""
    return _Aim(name, hand, at, -X, Y)


def front(at, name="front", hand="any"):
    """A grasp from the user's side (+Z): palm facing -Z, thumb up."""
    return _Aim(name, hand, at, -Z, Y)


def top(at, name="top", hand="any", thumb=Z):
    """A grasp from above: palm down, thumb towards the user by default."""
    return _Aim(name, hand, at, -Y, thumb)


def pair(at_left, at_right, thumb=Y, name="side"):
    """Left and right sites facing each other across the object (left hand on -X)."""
    return (_Aim(f"{name}_left", "left", at_left, X, thumb), _Aim(f"{name}_right", "right", at_right, -X, thumb))


def held_along_x(at, name="handle"):
    """A tool lying along X with its handle at +X, taken from above with the index towards
    the working end (-X)."""
    return _Aim(name, "any", at, -Y, -X)


def _shape(build, grasp_type, grip_height, height, large, use=None, top_at=None, top_thumb=Z):
    """A basic shape: a side grasp at `grip_height`, a grasp from above, and for large ones a
    left/right pair at the sides."""
    sites = (side((0, grip_height, 0)), top(top_at or (0, height, 0), thumb=top_thumb))
    if large:
        sites += pair((0, grip_height, 0), (0, grip_height, 0))
    return _Recipe(build, "shape", grasp_type, sites, {"use": use or (0, height, 0)}, two_handed=large)


def _cube(edge, large=False):
    return _shape(functools.partial(shapes.cube, edge), "power" if edge > 0.06 else "pinch", edge / 2, edge, large)


def _sphere(diameter, large=False):
    return _shape(functools.partial(shapes.sphere, diameter), "spherical", diameter / 2, diameter, large)


def _cylinder(diameter, height, large=False):
    return _shape(functools.partial(shapes.cylinder, diameter, height), "power", height / 2, height, large)


def _pyramid(base, height, large=False):
    return _shape(functools.partial(shapes.pyramid, base, height), "power" if base > 0.06 else "pinch",
                  height / 3, height, large)


def _torus(outer_diameter, tube_diameter, large=False):
    r, ring_r = tube_diameter / 2, outer_diameter / 2 - tube_diameter / 2
    return _shape(functools.partial(shapes.torus, outer_diameter, tube_diameter),
                  "power" if outer_diameter > 0.1 else "pinch", r, tube_diameter, large,
                  use=(0, tube_diameter, ring_r), top_at=(0, r, ring_r), top_thumb=-X)


_RECIPES: dict[str, _Recipe] = {
    # ---- vessels: lips side +Z, handle +X, pour over -X (or -Z for the two-handed bowl)
    "mug": _Recipe(shapes.mug, "vessel", "handle",
                   (side((0, 0.05, 0), "handle"), front((0, 0.05, 0), "body")),
                   {"use": (0, 0.095, 0.037)}),
    "cup": _Recipe(shapes.cup, "vessel", "power",
                   (side((0, 0.06, 0)), front((0, 0.06, 0))),
                   {"use": (0, 0.10, 0.038), "spout": (-0.038, 0.10, 0)}),
    "bowl": _Recipe(shapes.bowl, "vessel", "power",
                    (*pair((0, 0.045, 0), (0, 0.045, 0)), side((0, 0.045, 0))),
                    {"use": (0, 0.065, 0.0725), "spout": (0, 0.065, -0.0725)}, two_handed=True),
    "wineglass": _Recipe(shapes.wineglass, "vessel", "power",
                         (side((0, 0.05, 0), "stem"), side((0, 0.14, 0), "bowl")),
                         {"use": (0, 0.2, 0.034)}),
    "teapot": _Recipe(shapes.teapot, "vessel", "handle",
                      (side((0, 0.062, 0), "handle"), front((0, 0.05, 0), "body"),
                       top((0, 0.14, 0), "lid")),
                      {"use": (-0.1219, 0.1072, 0), "spout": (-0.1219, 0.1072, 0)}),
    "waterbottle": _Recipe(shapes.waterbottle, "vessel", "power",
                           (side((0, 0.11, 0), "body"), top((0, 0.215, 0), "cap")),
                           {"use": (0, 0.215, 0), "cap": (0, 0.215, 0)}),
    "fryingpan": _Recipe(shapes.fryingpan, "vessel", "handle",
                         (held_along_x((0.21, 0.045, 0)),),
                         {"use": (0, 0.005, 0)}),
    # ---- tools and toiletries: handle +X, working end -X
    "knife": _Recipe(shapes.knife, "tool", "power", (held_along_x((0.0, 0.009, 0)),),
                     {"use": _OnSurface((-0.12, 0.009, 0), Z), "tip": (-0.225, 0.009, 0.006)}),
    "hammer": _Recipe(shapes.hammer, "tool", "power", (held_along_x((0.09, 0.014, 0)),),
                      {"use": (-0.13, 0.014, -0.05)}),
    "toothbrush": _Recipe(shapes.toothbrush, "toiletry", "power", (held_along_x((0.04, 0.0045, 0)),),
                          {"use": (-0.077, 0.018, 0)}),
    "toothpaste": _Recipe(shapes.toothpaste, "toiletry", "power", (held_along_x((0.0, 0.01, 0), "body"),),
                          {"use": (-0.095, 0.018, 0)}),
    "flashlight": _Recipe(shapes.flashlight, "tool", "power", (held_along_x((0.03, 0.021, 0), "body"),),
                          {"use": (-0.09, 0.021, 0), "switch": (-0.015, 0.0375, 0)}),
    "doorknob": _Recipe(shapes.doorknob, "tool", "spherical",
                        (top((0, 0.085, 0), "knob"), side((0, 0.058, 0))),
                        {"use": (0, 0.058, 0)}),
    "lightbulb": _Recipe(shapes.lightbulb, "tool", "spherical",
                         (top((0, 0.106, 0), "bulb"), side((0, 0.076, 0))),
                         {"use": (0, 0, 0), "bulb": (0, 0.106, 0)}),  # use: the contact that goes in the socket
    "stamp": _Recipe(shapes.stamp, "tool", "power",
                     (top((0, 0.084, 0), "knob"), side((0, 0.065, 0))),
                     {"use": (0, 0, 0)}),
    "stapler": _Recipe(shapes.stapler, "tool", "power", (held_along_x((-0.03, 0.054, 0), "top"),),
                       {"use": (-0.065, 0.03, 0)}),
    "scissors": _Recipe(shapes.scissors, "tool", "pinch", (held_along_x((0.01, 0.004, 0), "rings"),),
                        {"use": (-0.05, 0.004, 0)}),
    # ---- food
    "apple": _Recipe(shapes.apple, "food", "spherical", (side((0, 0.04, 0)), top((0, 0.07, 0))),
                     {"use": _OnSurface((0, 0.04, 0), -Z)}),
    "banana": _Recipe(shapes.banana, "food", "power", (held_along_x((0.05, 0.03, 0), "grip"),),
                      {"use": _OnSurface((-0.085, 0.036, 0), X), "stem": (0.113, 0.083, 0)}),
    # ---- devices
    "phone": _Recipe(shapes.phone, "device", "pinch", (held_along_x((0, 0.0075, 0.02), "back"),),
                     {"use": (0, 0.0075, -0.063), "screen": (0, 0.0075, 0)}),
    "camera": _Recipe(shapes.camera, "device", "power",
                      (_Aim("grip", "right", (0.06, 0.04, -0.01), -X, Y), _Aim("end_left", "left", (-0.06, 0.04, 0), X, Y),
                       top((0.04, 0.08, 0), "body")),
                      {"use": (-0.005, 0.088, 0.031), "lens": (-0.005, 0.042, -0.075)}),
    "binoculars": _Recipe(shapes.binoculars, "device", "power",
                          (_Aim("barrel_left", "left", (-0.034, 0.024, -0.03), -Y, X),  # a palm on each barrel,
                           _Aim("barrel_right", "right", (0.034, 0.024, -0.03), -Y, -X),  # fingers along it
                           top((0, 0.04, -0.005), "bridge", thumb=-X)),
                          {"use": (0, 0.024, 0.062), "eyepiece_left": (-0.034, 0.024, 0.062),
                           "eyepiece_right": (0.034, 0.024, 0.062)}, two_handed=True),
    "mouse": _Recipe(shapes.mouse, "device", "power", (top((0, 0.038, 0.015), "palm", thumb=-X),),
                     {"use": _OnSurface((-0.012, 0.02, -0.03), -Y)}),
    "gamecontroller": _Recipe(shapes.gamecontroller, "device", "power",
                              (*pair((-0.06, 0.02, 0.03), (0.06, 0.02, 0.03), name="grip"), top((0, 0.045, -0.01))),
                              {"use": _OnSurface((0, 0.02, -0.01), -Y)}, two_handed=True),
    "alarmclock": _Recipe(shapes.alarmclock, "device", "power",
                          (side((0, 0.062, 0)), top((0, 0.125, 0))),
                          {"use": (0, 0.062, 0.022), "key": (0, 0.062, -0.03)}),
    # ---- wearables and the flute
    "eyeglasses": _Recipe(shapes.eyeglasses, "wearable", "pinch",
                          (*pair((-0.063, 0.029, 0.06), (0.063, 0.029, 0.06), name="temple"),
                           top((0.063, 0.029, 0.04), "temple")),
                          {"use": (0, 0.02, 0), "lens_left": (-0.033, 0.02, 0), "lens_right": (0.033, 0.02, 0)}),
    "headphones": _Recipe(shapes.headphones, "wearable", "power",
                          (*pair((-0.075, 0.04, 0), (0.075, 0.04, 0), name="cup"), top((0, 0.17, 0), "band", thumb=-X)),
                          {"use": (0, 0.04, 0), "cup_left": (-0.0625, 0.04, 0), "cup_right": (0.0625, 0.04, 0)},
                          two_handed=True),
    "watch": _Recipe(shapes.watch, "wearable", "pinch",
                     (top((0, 0.066, 0), "face"), front((0, 0.029, 0), "strap")),
                     {"use": (0, 0.066, 0)}),
    "flute": _Recipe(shapes.flute, "instrument", "power",
                     (_Aim("body_left", "left", (-0.15, 0.01, 0), -Y, X), _Aim("body_right", "right", (0.12, 0.01, 0), -Y, -X),
                      held_along_x((0.02, 0.01, 0), "body")),
                     {"use": _OnSurface((-0.25, 0.01, 0), -Y)}, two_handed=True),
    # ---- figurines, facing +Z
    "airplane": _Recipe(shapes.airplane, "toy", "power", (top((0, 0.019, -0.045), "fuselage"),),
                        {"use": (0, 0.019, 0.1)}),
    "duck": _Recipe(shapes.duck, "toy", "spherical", (side((0, 0.035, 0)), top((0, 0.107, 0.025))),
                    {"use": _OnSurface((0, 0.073, 0.05), -Z)}),
    "elephant": _Recipe(shapes.elephant, "toy", "power", (top((0, 0.1, -0.01), "back"), side((0, 0.075, -0.01))),
                        {"use": (0, 0.025, 0.094)}),
    "hand": _Recipe(shapes.hand, "toy", "power", (side((0, 0.035, 0), "wrist"), front((0, 0.1, 0), "palm")),
                    {"use": _OnSurface((0, 0.095, 0), -Z)}),
    "stanfordbunny": _Recipe(shapes.stanfordbunny, "toy", "spherical",
                             (top((0, 0.09, -0.02), "back"), side((0, 0.045, -0.01))),
                             {"use": _OnSurface((0, 0.098, 0.045), -Z)}),
    "train": _Recipe(shapes.train, "toy", "power", (top((0, 0.095, -0.05), "cab"), side((0, 0.05, 0.03), "boiler")),
                     {"use": (0, 0.03, 0.09)}),
    "piggybank": _Recipe(shapes.piggybank, "toy", "spherical",
                         (top((0, 0.119, 0.02), "back"), side((0, 0.067, 0))),
                         {"use": (0, 0.119, -0.005)}),
    # ---- basic shapes, small / medium / large (large ones are held with both hands)
    "cubesmall": _cube(0.05), "cubemedium": _cube(0.08), "cubelarge": _cube(0.12, large=True),
    "spheresmall": _sphere(0.05), "spheremedium": _sphere(0.09), "spherelarge": _sphere(0.14, large=True),
    "cylindersmall": _cylinder(0.045, 0.08), "cylindermedium": _cylinder(0.06, 0.12),
    "cylinderlarge": _cylinder(0.09, 0.18, large=True),
    "pyramidsmall": _pyramid(0.05, 0.05), "pyramidmedium": _pyramid(0.08, 0.075),
    "pyramidlarge": _pyramid(0.12, 0.11, large=True),
    "torussmall": _torus(0.08, 0.018), "torusmedium": _torus(0.12, 0.025), "toruslarge": _torus(0.18, 0.035, large=True),
}


# --------------------------------------------------------------------------------------------
# Building, loading and fitting sites to the meshes
# --------------------------------------------------------------------------------------------

def build_meshes(names=OBJECTS) -> dict[str, tuple[trimesh.Trimesh, np.ndarray]]:
    """Build meshes fresh from the recipes: name -> (mesh in the object frame, offset that was
    added to the design frame). Deterministic; a few seconds for all."""
    return {name: solids.finish(_RECIPES[name].build) for name in names}


def save_meshes(meshes: dict[str, tuple[trimesh.Trimesh, np.ndarray]], path: Path = ASSET) -> None:
    """Write meshes as one compressed file: float32 vertices and int32 faces of all objects
    end to end, with per-object counts and offsets."""
    parts = list(meshes.values())
    np.savez_compressed(
        path,
        names=np.array(list(meshes)),
        vertex_counts=np.array([len(m.vertices) for m, _ in parts], np.int32),
        face_counts=np.array([len(m.faces) for m, _ in parts], np.int32),
        vertices=np.concatenate([m.vertices for m, _ in parts]).astype(np.float32),
        faces=np.concatenate([m.faces for m, _ in parts]).astype(np.int32),
        offsets=np.array([offset for _, offset in parts], np.float32),
    )


def load_meshes(path: Path = ASSET) -> dict[str, tuple[trimesh.Trimesh, np.ndarray]]:
    """The committed meshes (float32 vertices, as shipped); rebuilt from the recipes if the
    file is missing or does not hold every object."""
    try:
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
        names = [str(n) for n in arrays["names"]]
        if set(names) != set(OBJECTS):
            raise KeyError("the file does not hold exactly the vocabulary's objects")
    except (OSError, KeyError, ValueError) as err:
        log.warning("object meshes not loadable from %s (%s); building them", path, err)
        return {name: (_as_shipped(mesh), offset.astype(np.float32).astype(np.float64))
                for name, (mesh, offset) in build_meshes().items()}
    v_ends, f_ends = np.cumsum(arrays["vertex_counts"]), np.cumsum(arrays["face_counts"])
    meshes = {}
    for i, name in enumerate(names):
        vertices = arrays["vertices"][v_ends[i] - arrays["vertex_counts"][i]:v_ends[i]].astype(np.float64)
        faces = arrays["faces"][f_ends[i] - arrays["face_counts"][i]:f_ends[i]]
        meshes[name] = (trimesh.Trimesh(vertices, faces, process=False), arrays["offsets"][i].astype(np.float64))
    return {name: meshes[name] for name in OBJECTS}


def _as_shipped(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh as it comes back from the file: float32 vertices."""
    return trimesh.Trimesh(np.asarray(mesh.vertices, np.float32).astype(np.float64), mesh.faces, process=False)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _ray_hit(triangles: np.ndarray, at: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Where a ray travelling along `direction` towards `at` first meets the triangles (n, 3, 3),
    coming from outside them (Moller-Trumbore over all triangles; the meshes are small). Kept
    over trimesh's ray query, which misses hits on an edge or a vertex, where the recipes aim in
    a symmetric object's mid-plane: a pyramid's apex (7.5 cm off), the piggybank's back (10 cm),
    the frying pan's handle (1.7 cm); the test here has a tolerance and finds them."""
    origin = at - direction * 10.0
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = _cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    s = origin - triangles[:, 0]
    q = _cross(s, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v, t = (np.einsum("ij,ij->i", s, p) / det, q @ direction / det, np.einsum("ij,ij->i", e2, q) / det)
        eps = 1e-9
        hit = (np.abs(det) > 1e-15) & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 0)
    if not hit.any():
        raise ValueError(f"a ray towards {at.round(4).tolist()} along {direction.tolist()} misses the mesh")
    return origin + t[hit].min() * direction


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _frozen(a) -> np.ndarray:
    a = np.array(a, float)
    a.setflags(write=False)
    return a


def _fit_site(aim: _Aim, triangles: np.ndarray, offset: np.ndarray) -> GraspSite:
    normal = _unit(aim.palm)
    surface = _ray_hit(triangles, np.asarray(aim.at, float) + offset, normal)
    thumb = np.asarray(aim.thumb, float)
    thumb = _unit(thumb - thumb @ normal * normal)
    return GraspSite(aim.name, aim.hand, _frozen(surface - normal * aim.standoff), _frozen(normal), _frozen(thumb))


def _fit_point(point, triangles: np.ndarray, offset: np.ndarray) -> np.ndarray:
    if isinstance(point, _OnSurface):
        return _frozen(_ray_hit(triangles, np.asarray(point.at, float) + offset, _unit(point.towards)))
    return _frozen(np.asarray(point, float) + offset)


def _spec(name: str, mesh: trimesh.Trimesh, offset: np.ndarray) -> ObjectSpec:
    recipe = _RECIPES[name]
    triangles = mesh.vertices[mesh.faces]
    points = {key: _fit_point(p, triangles, offset) for key, p in recipe.points.items()}
    points["top"] = _frozen([0.0, mesh.vertices[:, 1].max(), 0.0])
    return ObjectSpec(
        name=name, category=recipe.category, grasp_type=recipe.grasp_type, two_handed=recipe.two_handed,
        extents=tuple(float(e) for e in mesh.extents), mesh=mesh,
        sites=tuple(_fit_site(a, triangles, offset) for a in recipe.sites), points=points,
    )


@functools.cache
def _specs() -> dict[str, ObjectSpec]:
    return {name: _spec(name, mesh, offset) for name, (mesh, offset) in load_meshes().items()}


class _Library(Mapping):
    """name -> ObjectSpec for all 51 objects, in vocabulary order; loaded on first use."""

    def __getitem__(self, name: str) -> ObjectSpec:
        return _specs()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(OBJECTS)

    def __len__(self) -> int:
        return len(OBJECTS)

    def __repr__(self) -> str:
        return f"<object library: {len(self)} objects>"


OBJECT_LIBRARY: Mapping[str, ObjectSpec] = _Library()


def get_object(name: str) -> ObjectSpec:
    """The object called `name`, or an uploaded object by its id (service.objects.upload); a
    KeyError names the nearest valid objects."""
    if name not in _RECIPES and is_upload_id(name):
        from service.objects.store import uploaded_object

        uploaded = uploaded_object(name)
        if uploaded is None:
            raise KeyError(f"unknown object {name!r}: no uploaded object has this id (POST /v1/objects)")
        return uploaded.spec
    if name not in _RECIPES:
        raise KeyError(f"unknown object {name!r}; nearest valid names: {', '.join(nearest(str(name), OBJECTS))}")
    return OBJECT_LIBRARY[name]


def all_objects() -> tuple[ObjectSpec, ...]:
    return tuple(OBJECT_LIBRARY[name] for name in OBJECTS)


def object_summary(name: str) -> dict:
    """A JSON-able description of an object, for the vocabulary endpoint."""
    spec = get_object(name)
    return {
        "name": spec.name,
        "category": spec.category,
        "grasp_type": spec.grasp_type,
        "two_handed": spec.two_handed,
        "extents": [round(e, 4) for e in spec.extents],
        "vertices": len(spec.mesh.vertices),
        "faces": len(spec.mesh.faces),
        "sites": [{"name": s.name, "hand": s.hand} for s in spec.sites],
        "points": sorted(spec.points),
    }
