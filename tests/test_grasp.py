import pytest
import torch

from service.body.landmarks import hand_frame
from service.body.shape import shape_vector
from service.body.skeleton import JOINT_INDEX
from service.geometry import MeshQuery, signed_distance
from service.grasp import GraspInitialiser, default_placement
from service.objects import get_object


def _grasp(body, landmarks, name, hands=("right",), shape=None):
    gi = GraspInitialiser(body, landmarks)
    rest = body.rest(shape_vector(shape))
    return gi, rest, gi(rest, get_object(name), default_placement(rest), hands=hands)


def test_grasp_puts_the_palm_on_the_object_without_penetration(body, landmarks):
    for name in ("waterbottle", "mug", "cubesmall"):
        gi, rest, g = _grasp(body, landmarks, name)
        assert g.reach_error < 2e-3
        assert g.metrics["right_contact_mm"] < 2.0  # touching the surface
        assert g.metrics["right_penetration_mm"] < 2.0
        assert g.metrics["right_touching_vertices"] >= 2  # of the ~300 sparse hand vertices
        # the object is at rest and upright on the table
        assert torch.allclose(g.object_pose[:3, 1], torch.tensor([0.0, 1.0, 0.0]), atol=1e-6)
        assert abs(float(g.object_pose[1, 3]) - float(default_placement(rest).position[1])) < 1e-6


def test_the_default_table_scales_with_the_body(body):
    from service.grasp import TABLE_HEIGHT_PER_PELVIS_HEIGHT

    heights = []
    for h in (0.1, 0.9):
        rest = body.rest(shape_vector({"height": h}))
        pelvis_y = float(rest.bone_poses[0, JOINT_INDEX["pelvis"], 1, 3])
        heights.append(float(default_placement(rest).position[1]))
        assert heights[-1] == pytest.approx(TABLE_HEIGHT_PER_PELVIS_HEIGHT * pelvis_y)
    assert heights[0] < heights[1] - 0.05


def test_grasp_is_deterministic(body, landmarks):
    _, _, a = _grasp(body, landmarks, "mug")
    _, _, b = _grasp(body, landmarks, "mug")
    assert torch.equal(a.rotations, b.rotations) and torch.equal(a.object_pose, b.object_pose)


def test_two_handed_grasp_uses_both_hands(body, landmarks):
    _, rest, g = _grasp(body, landmarks, "binoculars", hands=("left", "right"))
    assert set(g.hands) == {"left", "right"}
    world = body.forward_kinematics(rest, g.rotations[None], g.root[None])[0]
    obj_x = float(g.object_pose[0, 3])
    assert world[JOINT_INDEX["hand_l"], 0, 3] > obj_x > world[JOINT_INDEX["hand_r"], 0, 3]
    for side in ("left", "right"):
        assert g.metrics[f"{side}_contact_mm"] < 3.0


def test_fingers_close_around_the_object(body, landmarks):
    _, rest, g = _grasp(body, landmarks, "waterbottle")
    # the closed fingers are flexed (rotated away from rest) and the palm faces the object
    curl = torch.arccos(((g.hands["right"].finger_rotations.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
    assert curl.mean() > 0.3
    world = body.forward_kinematics(rest, g.rotations[None], g.root[None])
    frame = hand_frame(world, "right")
    to_obj = g.object_pose[:3, 3] + torch.tensor([0.0, 0.1, 0.0]) - frame["wrist"][0]
    assert (frame["normal"][0] @ to_obj) > 0


def test_taller_subject_still_reaches(body, landmarks):
    for height in (0.1, 0.9):
        _, _, g = _grasp(body, landmarks, "cup", shape={"height": height})
        assert g.reach_error < 2e-3 and g.metrics["right_penetration_mm"] < 2.0


@pytest.mark.parametrize("name,spread", [("mug", 0.01), ("elephant", 0.03)])
def test_mesh_query_is_exact(name, spread):
    """Against brute force, near the surface and a few centimetres off it around concave parts
    (the elephant's legs and trunk), where a nearby face's normal points the wrong way."""
    obj = get_object(name)
    v = torch.as_tensor(obj.mesh.vertices, dtype=torch.float32)
    f = torch.as_tensor(obj.mesh.faces, dtype=torch.long)
    gen = torch.Generator().manual_seed(0)
    p = v[torch.randint(len(v), (500,), generator=gen)] + spread * torch.randn(500, 3, generator=gen)
    ref = signed_distance(p, v, f)
    q = MeshQuery(v, f)
    assert (q.signed_distance(p) - ref).abs().max() < 1e-4
    capped = q.signed_distance(p, max_distance=0.005)
    near = ref.abs() < 0.005
    assert (capped[near] - ref[near]).abs().max() < 1e-4
    assert (capped[~near].abs() >= 0.005 - 1e-6).all()
    # Far points keep their true side of the surface: a far point reported inside would read
    # as a deep penetration.
    assert (torch.sign(capped[~near]) == torch.sign(ref[~near])).all()
