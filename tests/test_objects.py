"""The object library: 51 watertight ~300-vertex meshes in the object frame, grasp sites, points."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from service.objects import OBJECT_LIBRARY, all_objects, get_object, object_summary
from service.objects.library import GRASP_TYPES, HANDS, load_meshes, save_meshes
from service.vocabulary import ASSISTED_PAIRS, OBJECTS, TWO_HANDED_PAIRS

SPECS = all_objects()
IDS = [s.name for s in SPECS]


def footprint_centre(vertices: np.ndarray) -> np.ndarray:
    """(x, z) area centroid of the support polygon: the convex hull of the vertices within 2 mm
    of the lowest one (their mean when they are collinear)."""
    feet = vertices[vertices[:, 1] <= vertices[:, 1].min() + 0.002][:, [0, 2]]
    try:
        ring = feet[ConvexHull(feet).vertices]
    except Exception:  # a point or a line
        return feet.mean(axis=0)
    a, b = ring, np.roll(ring, -1, axis=0)
    cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    return ((a + b) * cross[:, None]).sum(axis=0) / (3 * cross.sum())


def width_at_height(mesh: trimesh.Trimesh, y: float) -> float:
    """Horizontal x-width of the mesh's cross-section at height y."""
    segments = trimesh.intersections.mesh_plane(mesh, [0, 1, 0], [0, y, 0])
    return float(np.ptp(segments.reshape(-1, 3)[:, 0]))


def test_library_holds_exactly_the_vocabulary():
    assert tuple(OBJECT_LIBRARY) == OBJECTS
    assert len(OBJECT_LIBRARY) == 51
    assert tuple(s.name for s in SPECS) == OBJECTS


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_mesh_is_a_closed_300_vertex_solid(spec):
    mesh = spec.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert 250 <= len(mesh.vertices) <= 400
    assert mesh.vertices.dtype == np.float64


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_object_rests_on_its_centred_base(spec):
    vertices = spec.mesh.vertices
    assert abs(vertices[:, 1].min()) < 1e-5
    assert np.all(np.abs(footprint_centre(vertices)) < 0.005)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_sizes_are_real_world(spec):
    assert 0.02 <= max(spec.extents) <= 0.80
    assert np.allclose(spec.extents, spec.mesh.extents)


def test_particular_sizes_and_shapes():
    mug = get_object("mug")
    assert 0.08 <= mug.extents[1] <= 0.13
    body_radius = mug.extents[2] / 2  # the handle adds no depth along z
    assert mug.mesh.vertices[:, 0].max() > body_radius + 0.015  # a handle on +X ...
    assert mug.mesh.vertices[:, 0].min() > -body_radius - 0.002  # ... and nothing on -X

    glass = get_object("wineglass")
    assert 0.17 <= glass.extents[1] <= 0.23
    stem, bowl = width_at_height(glass.mesh, 0.05), width_at_height(glass.mesh, 0.15)
    assert stem < 0.3 * bowl

    flute = get_object("flute")
    assert 0.5 <= flute.extents[0] <= 0.7 and max(flute.extents[1:]) < 0.04
    knife = get_object("knife")
    assert 0.25 <= knife.extents[0] <= 0.30 and knife.extents[1] < 0.03  # lies flat along X
    phone = get_object("phone")
    assert phone.extents[1] < 0.012  # a thin slab, screen up
    assert get_object("spheresmall").extents[0] < get_object("spheremedium").extents[0] < get_object("spherelarge").extents[0]
    assert get_object("cubesmall").extents[0] == pytest.approx(0.05, abs=0.002)

    teapot = get_object("teapot")  # spout on -X, handle on +X
    assert teapot.points["spout"][0] < -0.08 and teapot.site("handle").position[0] > 0.08
    for name in ("knife", "hammer", "toothbrush", "flashlight", "toothpaste"):  # held end +X, working end -X
        spec = get_object(name)
        assert spec.points["use"][0] < spec.sites[0].position[0]


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_grasp_sites_sit_on_the_palm_outside_the_surface(spec):
    assert spec.sites
    positions = np.array([s.position for s in spec.sites])
    distance = trimesh.proximity.signed_distance(spec.mesh, positions)  # negative outside
    assert np.all((distance < -0.005) & (distance > -0.03)), dict(zip([s.name for s in spec.sites], distance))
    for site in spec.sites:
        assert site.hand in HANDS
        assert np.linalg.norm(site.palm_normal) == pytest.approx(1.0)
        assert np.linalg.norm(site.thumb_dir) == pytest.approx(1.0)
        assert abs(site.palm_normal @ site.thumb_dir) < 1e-9
        hits, _, _ = spec.mesh.ray.intersects_location([site.position], [site.palm_normal])
        assert len(hits) and np.linalg.norm(hits - site.position, axis=1).min() < 0.04, site.name
        # reachable on a table: above it, not pushing up from underneath
        assert site.position[1] > 0 and site.palm_normal[1] < 0.5
        for hand in ("left", "right"):
            fingers = site.finger_dir(hand)
            assert abs(fingers @ site.palm_normal) < 1e-9 and abs(fingers @ site.thumb_dir) < 1e-9


def test_a_right_hand_takes_a_side_site_with_fingers_round_the_far_side():
    site = get_object("cup").site("side")  # from +X, palm facing -X, thumb up
    assert np.allclose(site.palm_normal, [-1, 0, 0]) and np.allclose(site.thumb_dir, [0, 1, 0])
    assert np.allclose(site.finger_dir("right"), [0, 0, -1])
    assert np.allclose(site.finger_dir("left"), [0, 0, 1])


def test_mug_is_held_by_its_handle_from_plus_x():
    site = get_object("mug").site("handle")
    assert np.allclose(site.palm_normal, [-1, 0, 0]) and np.allclose(site.thumb_dir, [0, 1, 0])
    assert site.position[0] > 0.06


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_hands_needed_have_sites(spec):
    hands = {s.hand for s in spec.sites}
    assert "any" in hands  # every object can be taken by one hand (pass, offhand, lift, inspect)
    two_handed_use = any(obj == spec.name for _, obj in TWO_HANDED_PAIRS)
    if spec.two_handed or two_handed_use:
        left = [s for s in spec.sites if s.hand == "left"]
        right = [s for s in spec.sites if s.hand == "right"]
        assert left and right
        assert all(s.position[0] < 0 for s in left) and all(s.position[0] > 0 for s in right)


def test_default_two_handed_objects():
    two = {s.name for s in SPECS if s.two_handed}
    assert {"binoculars", "gamecontroller", "headphones", "cubelarge", "spherelarge"} <= two
    assert not two & {"mug", "cup", "apple", "phone", "knife", "cubesmall"}
    assert all(obj in OBJECTS for _, obj in ASSISTED_PAIRS)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_points_and_labels(spec):
    assert spec.grasp_type in GRASP_TYPES
    assert spec.category in {"vessel", "tool", "toiletry", "food", "device", "wearable", "instrument", "toy", "shape"}
    assert {"use", "top"} <= set(spec.points)
    assert spec.points["top"] == pytest.approx([0, spec.mesh.vertices[:, 1].max(), 0])
    lo, hi = spec.mesh.bounds
    for name, point in spec.points.items():
        assert point.shape == (3,)
        assert np.all(point >= lo - 0.01) and np.all(point <= hi + 0.01), name


def test_functional_points_are_where_they_are_used():
    mug = get_object("mug")
    assert mug.points["use"][1] == pytest.approx(mug.extents[1], abs=0.002)  # on the rim ...
    assert mug.points["use"][2] > 0.03  # ... at the lips side, +Z
    knife = get_object("knife")
    assert abs(trimesh.proximity.signed_distance(knife.mesh, [knife.points["use"]])[0]) < 1e-4  # on the edge
    assert knife.points["use"][2] < -0.01  # the edge faces -Z
    binoculars = get_object("binoculars")
    assert binoculars.points["use"][2] > 0.03  # eyepieces towards the user


def test_unknown_name_suggests_the_nearest():
    with pytest.raises(KeyError, match="mug"):
        get_object("mugg")
    with pytest.raises(KeyError):
        object_summary("spaceship")


def test_summary_is_json():
    summary = object_summary("binoculars")
    assert json.loads(json.dumps(summary)) == summary
    assert summary["name"] == "binoculars" and summary["two_handed"] is True
    assert summary["grasp_type"] == "power" and len(summary["extents"]) == 3
    assert summary["vertices"] == len(get_object("binoculars").mesh.vertices)


def test_committed_asset_equals_a_fresh_build(tmp_path):
    committed = load_meshes()
    fresh = load_meshes(tmp_path / "absent.npz")  # no file: built from the recipes, as shipped
    assert list(committed) == list(fresh) == list(OBJECTS)
    for name in OBJECTS:
        (old, old_offset), (new, new_offset) = committed[name], fresh[name]
        assert np.array_equal(old.faces, new.faces), name
        assert np.allclose(old.vertices, new.vertices, atol=1e-6), name
        assert np.allclose(old_offset, new_offset, atol=1e-6), name

    save_meshes(fresh, tmp_path / "meshes.npz")
    again = load_meshes(tmp_path / "meshes.npz")
    assert all(np.array_equal(again[n][0].vertices, fresh[n][0].vertices) for n in OBJECTS)
