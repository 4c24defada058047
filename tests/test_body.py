import json
import subprocess
import sys

import pytest
import roma
import torch

from service.body import rotations as R
from service.body.frame import ANNY_TO_PUBLIC, anny_to_public
from service.body.landmarks import hand_frame
from service.body.shape import ShapeError, shape_vector
from service.body.skeleton import ARM_JOINTS, BODY_JOINTS, FINGER_JOINTS, JOINT_INDEX, JOINT_NAMES, PARENTS


def _anny_reference(body, shape, rot, transl):
    """Anny's own forward pass ('local-bone': each delta relative to the bone's rest pose)."""
    b = shape.shape[0]
    delta = torch.eye(4, dtype=torch.float64).repeat(b, len(JOINT_NAMES), 1, 1)
    delta[..., :3, :3] = rot.double()
    delta[:, 0, :3, 3] = transl.double() @ ANNY_TO_PUBLIC.double()  # public -> Anny frame
    out = body.backend_module(pose_parameters=delta, phenotype_kwargs=shape.double(),
                              pose_parameterization="local-bone")
    return anny_to_public(out["bone_poses"]).float(), out["vertices"].float() @ ANNY_TO_PUBLIC.T


def test_skeleton_matches_anny(body):
    assert body.joint_names == JOINT_NAMES and body.parents == PARENTS
    assert len(JOINT_NAMES) == 53
    assert (len(ARM_JOINTS), len(BODY_JOINTS), len(FINGER_JOINTS)) == (6, 16, 30)
    groups = set(ARM_JOINTS) | set(BODY_JOINTS) | set(FINGER_JOINTS)
    assert groups == set(JOINT_NAMES) - {"Root"}


def test_fk_and_skinning_equal_anny(body):
    gen = torch.Generator().manual_seed(0)
    shape = torch.rand(3, 6, generator=gen)
    rot = roma.rotvec_to_rotmat(0.5 * torch.randn(3, 53, 3, generator=gen))
    transl = 0.3 * torch.randn(3, 3, generator=gen)
    rest = body.rest(shape)
    world = body.forward_kinematics(rest, rot, transl)
    ref_world, ref_verts = _anny_reference(body, shape, rot, transl)
    assert (world[..., :3, 3] - ref_world[..., :3, 3]).abs().max() < 1e-5
    assert (world[..., :3, :3] - ref_world[..., :3, :3]).abs().max() < 1e-5
    assert (body.skin(rest, world) - ref_verts).abs().max() < 1e-5


def test_chain_fk_equals_full_fk_on_the_chain(body):
    """The runtime's per-frame numpy FK of the arms against the torch FK of the whole body."""
    gen = torch.Generator().manual_seed(2)
    rest = body.rest(torch.rand(6, generator=gen))
    rot = roma.rotvec_to_rotmat(0.5 * torch.randn(4, 53, 3, generator=gen))
    transl = 0.3 * torch.randn(4, 3, generator=gen)
    chain = body.chain_closure([body.joint("hand_l"), body.joint("lowerarm_r"), body.joint("hand_r")])
    assert chain[0] == 0 and body.joint("spine_03") in chain and body.joint("index_01_l") not in chain
    full = body.forward_kinematics(rest, rot[None], transl[None])[0]
    part = torch.from_numpy(body.forward_kinematics_chain(rest, rot.numpy(), transl.numpy(), chain))
    assert (part[:, chain] - full[:, chain]).abs().max() < 1e-5
    others = [j for j in range(53) if j not in chain]
    assert torch.equal(part[:, others], torch.eye(4).expand(4, len(others), 4, 4))


def test_fk_accepts_6d_and_quaternions_and_time_axis(body):
    gen = torch.Generator().manual_seed(1)
    rot = roma.rotvec_to_rotmat(0.4 * torch.randn(2, 5, 53, 3, generator=gen))  # (B, T, J, 3, 3)
    transl = torch.randn(2, 5, 3, generator=gen)
    rest = body.rest(torch.rand(2, 6, generator=gen))
    w = body.forward_kinematics(rest, rot, transl)
    assert w.shape == (2, 5, 53, 4, 4)
    w6 = body.forward_kinematics(rest, R.matrix_to_rot6d(rot), transl)
    wq = body.forward_kinematics(rest, R.matrix_to_quat(rot), transl)
    assert torch.allclose(w, w6, atol=1e-5) and torch.allclose(w, wq, atol=1e-5)
    per_frame = body.forward_kinematics(rest, rot[:, 3], transl[:, 3])
    assert torch.allclose(w[:, 3], per_frame, atol=1e-6)
    assert torch.allclose(w[..., 0, :3, 3], transl)  # the root sits at the root translation


def test_rotation_round_trips():
    gen = torch.Generator().manual_seed(2)
    m = roma.random_rotmat(100, generator=gen)
    assert torch.allclose(R.rot6d_to_matrix(R.matrix_to_rot6d(m)), m, atol=1e-5)
    assert torch.allclose(R.quat_to_matrix(R.matrix_to_quat(m)), m, atol=1e-5)
    assert torch.allclose(R.axis_angle_to_matrix(R.matrix_to_axis_angle(m)), m, atol=1e-5)
    q = R.matrix_to_quat(m)
    assert torch.allclose(q.norm(dim=-1), torch.ones(100)) and (q[:, 3] >= 0).all()
    # xyzw: a rotation of 90 degrees about +Y is [0, sin45, 0, cos45]
    ry = R.axis_angle_to_matrix(torch.tensor([0.0, torch.pi / 2, 0.0]))
    assert torch.allclose(R.matrix_to_quat(ry), torch.tensor([0, 2**-0.5, 0, 2**-0.5]), atol=1e-6)
    # slerp halfway between identity and 90 degrees is 45 degrees
    half = R.slerp_quat(R.matrix_to_quat(torch.eye(3)), R.matrix_to_quat(ry), torch.tensor(0.5))
    assert torch.allclose(R.matrix_to_axis_angle(R.quat_to_matrix(half)), torch.tensor([0, torch.pi / 4, 0]), atol=1e-5)
    # one t per pair, the shortest arc, and the numpy fast path (the served one) agrees
    q0, q1 = (roma.quat_normalize(roma.random_unitquat(200, generator=gen).double()) for _ in range(2))
    t = torch.rand(200, generator=gen, dtype=torch.float64)
    q = R.slerp_quat(q0, q1, t)
    assert torch.allclose(R.slerp_quat(q0, -q1, t), q, atol=1e-12)
    assert torch.allclose(q, torch.from_numpy(R.slerp_np(q0.numpy(), q1.numpy(), t.numpy())), atol=1e-12)
    angle = lambda a, b: 2 * torch.acos((a * b).sum(-1).abs().clamp(max=1.0))  # noqa: E731
    assert torch.allclose(angle(q0, q), t * angle(q0, q1), atol=1e-6)


def test_public_frame(body):
    rest = body.rest(shape_vector())
    v = rest.vertices[0]
    assert v[:, 1].min().abs() < 0.01  # feet on the floor, +Y up
    head = rest.bone_poses[0, JOINT_INDEX["head"], :3, 3]
    assert head[1] > 1.3
    # facing +Z: the toes are in front of the heels; the left hand is at +X
    assert rest.bone_poses[0, JOINT_INDEX["ball_l"], 2, 3] > rest.bone_poses[0, JOINT_INDEX["foot_l"], 2, 3]
    assert rest.bone_poses[0, JOINT_INDEX["hand_l"], 0, 3] > 0.3


def test_taller_phenotype_is_taller(body):
    short = shape_vector({"height": 0.1})
    tall = shape_vector({"height": 0.9})
    rest = body.rest(torch.stack([short, tall]))
    h = rest.vertices[..., 1].max(-1).values
    assert h[1] > h[0] + 0.1


def test_a_single_shape_rest_body_is_kept_whole_and_equals_a_batch_row(body):
    a = torch.tensor([0.3, 0.6, 0.5, 0.5, 0.5, 0.5])
    first = body.rest(a)
    assert body.rest(a.clone()) is first  # the same values: the kept RestBody
    other = body.rest(a + 0.1)
    assert other is not first and not torch.equal(other.local, first.local)
    batch = body.rest(torch.stack([a + 0.1, a]))  # batches are assembled, their rows equal
    assert torch.equal(batch.local[1], first.local[0]) and torch.equal(batch.vertices[0], other.vertices[0])


def test_shape_validation():
    assert torch.equal(shape_vector({}), torch.full((6,), 0.5))
    with pytest.raises(ShapeError, match="accepted"):
        shape_vector({"height": 1.5})
    with pytest.raises(ShapeError, match="unknown"):
        shape_vector({"heigth": 0.5})
    with pytest.raises(ShapeError):
        shape_vector({"age": float("nan")})


def test_hand_vertex_sets_are_mirror_images(body, landmarks):
    v = body.rest(shape_vector()).vertices[0]
    for sets in (landmarks.hand_vertices, landmarks.hand_vertices_sparse):
        left, right = v[sets["left"]], v[sets["right"]] * torch.tensor([-1.0, 1.0, 1.0])
        d = torch.cdist(left, right).min(1).values
        assert d.max() < 0.005
    assert 250 <= len(landmarks.hand_vertices_sparse["left"]) <= 350


def test_palm_landmarks_lie_on_the_palm(body, landmarks):
    rest = body.rest(shape_vector())
    v = rest.vertices[0]
    for side, s in (("left", "l"), ("right", "r")):
        palm = landmarks.position(f"palm_{s}", v)
        frame = {k: x[0] for k, x in hand_frame(rest.bone_poses, side).items()}
        hand = v[landmarks.hand_vertices[side]]
        assert torch.cdist(palm[None], hand).min() < 0.005  # on the skin
        centre = 0.5 * (frame["wrist"] + rest.bone_poses[0, JOINT_INDEX[f"middle_01_{s}"], :3, 3])
        assert (palm - centre) @ frame["normal"] > 0.005  # on the palm side, not the back
        assert (palm - centre).norm() < 0.03
    # every fingertip is further from the wrist than its finger's middle joint
    for f in ("thumb", "index", "middle", "ring", "pinky"):
        tip = landmarks.position(f"tip_{f}_l", v)
        wrist = rest.bone_poses[0, JOINT_INDEX["hand_l"], :3, 3]
        mid = rest.bone_poses[0, JOINT_INDEX[f"{f}_02_l"], :3, 3]
        assert (tip - wrist).norm() > (mid - wrist).norm()


def test_face_landmarks(body, landmarks):
    v = body.rest(shape_vector()).vertices[0]
    mouth, nose = landmarks.position("mouth", v), landmarks.position("nose", v)
    eye_l, ear_l, ear_r = (landmarks.position(n, v) for n in ("eye_l", "ear_l", "ear_r"))
    assert 0.015 < nose[1] - mouth[1] < 0.05 and mouth[2] > 0.1
    assert eye_l[1] > nose[1] and eye_l[0] > 0
    assert ear_l[0] > 0.05 and ear_r[0] < -0.05
    for s in ("l", "r"):
        assert landmarks.position(f"sole_toe_{s}", v)[2] > landmarks.position(f"sole_heel_{s}", v)[2] + 0.15
        assert landmarks.position(f"sole_heel_{s}", v)[1] < 0.01


def test_gradients_flow_through_finger_joints(body, landmarks):
    rest = body.rest(shape_vector())
    rot = torch.zeros(1, 53, 3, requires_grad=True)
    world = body.forward_kinematics(rest, roma.rotvec_to_rotmat(rot), torch.zeros(1, 3))
    tip = landmarks.skin_points(body, rest, world, ["tip_index_r"])
    tip.sum().backward()
    assert rot.grad[0, JOINT_INDEX["index_02_r"]].abs().sum() > 0
    assert rot.grad[0, JOINT_INDEX["index_01_l"]].abs().sum() == 0


def test_cache_keeps_only_compact_data():
    from service.config import get_settings

    files = list(get_settings().anny_cache_dir.glob("v*/*.safetensors"))
    assert files and all(f.name.startswith("build_compact_model_data_") for f in files)


def test_body_info_cli():
    out = subprocess.run([sys.executable, "-m", "service.cli", "body", "info", "--json"],
                         capture_output=True, text=True, check=True)
    info = json.loads(out.stdout)
    assert info["model"] == "anny" and info["rig"] == "game_engine"
    assert len(info["joints"]) == 53 and len(info["parents"]) == 53
    assert {k: len(v) for k, v in info["groups"].items()} == {"arms": 6, "body": 16, "fingers": 30}
    assert info["vertices"] == 13718
    assert info["shape_params"]["height"] == [0.0, 1.0, 0.5]


def test_the_anny_cache_is_built_by_one_process_at_a_time(tmp_path):
    """Two workers on a cold cache: the second waits for the first's build (build_lock) instead of
    reading files the first removes afterwards."""
    import subprocess
    import sys
    import time

    from service.body.anny_backend import build_lock

    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom pathlib import Path\nfrom service.body.anny_backend import "
         f"build_lock\nwith build_lock(Path({str(tmp_path)!r})):\n    print('held', flush=True)\n    time.sleep(2.0)\n"],
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    t = time.perf_counter()
    with build_lock(tmp_path):
        waited = time.perf_counter() - t
    holder.wait(10)
    assert waited > 1.0, f"the lock was taken after {waited:.2f} s while another process held it"
