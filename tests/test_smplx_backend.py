"""The SMPL-X backend against the `smplx` package itself, on a fabricated tiny SMPL-X-layout file.

No real SMPL-X model is used (its licence forbids shipping it): `fixtures_smplx` writes a fake
one in the exact `.npz` layout, with zero pose correctives so plain LBS must match `smplx` exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
import roma
import torch

smplx = pytest.importorskip("smplx")

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.fixtures_smplx import PARENTS, fabricate_smplx_arrays, joint_positions, write_tiny_smplx
except ImportError:  # pragma: no cover
    from fixtures_smplx import PARENTS, fabricate_smplx_arrays, joint_positions, write_tiny_smplx

from service.body.model import BodyModel
from service.body.smplx_backend import REQUIRED_KEYS, load_smplx_body

torch.set_num_threads(1)
TOL = 1e-5  # metres


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> str:
    return str(write_tiny_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz"))


@pytest.fixture(scope="module")
def body(model_file) -> BodyModel:
    return load_smplx_body(model_file)


def reference_model(model_file: str, batch: int) -> torch.nn.Module:
    """The smplx package's own model of the file, in float64, flat hands, axis-angle hand pose."""
    sm = smplx.SMPLX(model_path=model_file, ext="npz", num_betas=10, use_pca=False,
                     flat_hand_mean=True, dtype=torch.float64, batch_size=batch)
    # smplx appends joints at fixed real-SMPL-X vertex ids (up to 9929) after the 55 skeleton
    # joints; the tiny file has 440 vertices, so point those extra joints at valid vertices.
    sel = sm.vertex_joint_selector
    sel.extra_joints_idxs = sel.extra_joints_idxs % sm.get_num_verts()
    return sm


def random_case(seed: int, batch: int):
    g = torch.Generator().manual_seed(seed)
    aa = (torch.rand(batch, 55, 3, generator=g, dtype=torch.float64) * 2 - 1) * 1.2  # up to ~2 rad
    betas = (torch.rand(batch, 10, generator=g, dtype=torch.float64) * 2 - 1) * 2.5
    transl = torch.randn(batch, 3, generator=g, dtype=torch.float64)
    return aa, betas, transl


@torch.no_grad()
def smplx_output(sm, aa, betas, transl):
    return sm(
        betas=betas, global_orient=aa[:, 0], body_pose=aa[:, 1:22].reshape(-1, 63),
        jaw_pose=aa[:, 22], leye_pose=aa[:, 23], reye_pose=aa[:, 24],
        left_hand_pose=aa[:, 25:40].reshape(-1, 45), right_hand_pose=aa[:, 40:55].reshape(-1, 45),
        expression=torch.zeros(aa.shape[0], sm.num_expression_coeffs, dtype=torch.float64),
        transl=transl,
    )


def test_fabricated_file_is_deterministic_and_complete(tmp_path):
    a = write_tiny_smplx(tmp_path / "a.npz")
    b = write_tiny_smplx(tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    with np.load(a, allow_pickle=True) as data:
        keys = set(data.files)
        assert set(REQUIRED_KEYS) <= keys
        assert {"dynamic_lmk_faces_idx", "dynamic_lmk_bary_coords", "joint2num", "part2num",
                "vt", "ft", "hands_coeffsl", "hands_coeffsr"} <= keys
        assert data["shapedirs"].shape == (440, 3, 400)
        assert data["posedirs"].shape == (440, 3, 486)
        assert data["J_regressor"].shape == (55, 440)
        np.testing.assert_allclose(data["weights"].sum(1), 1.0, atol=1e-12)
    # The smplx package itself accepts it, face contour included.
    sm = smplx.SMPLX(model_path=str(a), ext="npz", use_face_contour=True)
    assert sm.get_num_verts() == 440 and sm.J_regressor.shape == (55, 440)


def test_loads_with_smplx_skeleton(body, model_file):
    from smplx.joint_names import JOINT_NAMES

    assert (body.name, body.rig) == ("smplx", "smplx")
    assert body.num_joints == 55
    assert body.joint_names == tuple(JOINT_NAMES[:55])
    assert body.joint_names[0] == "pelvis" and body.joint_names[22] == "jaw"
    assert body.parents == PARENTS
    kintree = np.load(model_file)["kintree_table"]
    assert list(body.parents[1:]) == kintree[0, 1:].tolist()
    assert body.parents[body.joint("left_index1")] == body.joint("left_wrist")
    assert body.parents[body.joint("right_thumb1")] == body.joint("right_wrist")
    assert body.num_vertices == 440
    assert body.faces.dtype == np.int64 and body.faces.shape == (660, 3)
    assert body.faces.max() < body.num_vertices
    arrays = fabricate_smplx_arrays()
    np.testing.assert_allclose(body.skin_weights.numpy(), arrays["weights"], atol=1e-7)
    assert body.shape_params == {f"beta_{i}": [-3.0, 3.0, 0.0] for i in range(10)}


def test_num_betas(model_file):
    body = load_smplx_body(model_file, num_betas=16)
    assert list(body.shape_params) == [f"beta_{i}" for i in range(16)]
    assert body.rest(torch.zeros(16)).vertices.shape == (1, 440, 3)


def test_rest_body(body, model_file):
    arrays = fabricate_smplx_arrays()
    rest0 = body.rest(torch.zeros(10))
    # Identity rest orientations; joints at the regressed template joints; pelvis NOT at the origin.
    eye = torch.eye(3).expand(55, 3, 3)
    assert torch.equal(rest0.bone_poses[0, :, :3, :3], eye)
    np.testing.assert_allclose(rest0.bone_poses[0, :, :3, 3].numpy(), joint_positions(), atol=1e-6)
    np.testing.assert_allclose(rest0.vertices[0].numpy(), arrays["v_template"], atol=1e-6)
    assert rest0.bone_poses[0, 0, :3, 3].norm() > 0.3

    betas = torch.tensor([[1.5, -2.0, 0.5, 3.0, -1.0, 0.25, 0.0, -3.0, 2.0, 1.0]], dtype=torch.float64)
    sm = reference_model(model_file, 1)
    with torch.no_grad():
        ref = sm(betas=betas, return_verts=True)
    shaped = arrays["v_template"] + np.einsum("l,vkl->vk", betas[0].numpy(), arrays["shapedirs"][..., :10])
    rest = body.rest(betas.float())
    np.testing.assert_allclose(rest.vertices[0].numpy(), shaped, atol=TOL)
    np.testing.assert_allclose(rest.vertices[0].numpy(), ref.v_shaped[0].numpy(), atol=TOL)
    np.testing.assert_allclose(rest.bone_poses[0, :, :3, 3].numpy(), ref.joints[0, :55].numpy(), atol=TOL)
    assert (rest.vertices - rest0.vertices).abs().max() > 0.01  # the betas do change the body


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fk_and_skinning_match_smplx(body, model_file, seed):
    batch = 4
    aa, betas, transl = random_case(seed, batch)
    ref = smplx_output(reference_model(model_file, batch), aa, betas, transl)

    rest = body.rest(betas.float())
    rotations = roma.rotvec_to_rotmat(aa.float())  # (B, 55, 3, 3)
    # smplx adds transl to everything; BodyModel's root translation is the pelvis's world position.
    root_translation = rest.bone_poses[:, 0, :3, 3] + transl.float()
    world = body.forward_kinematics(rest, rotations, root_translation)
    joints = body.joint_positions(world)
    verts = body.skin(rest, world)

    joint_err = (joints.double() - ref.joints[:, :55]).abs().max().item()
    vert_err = (verts.double() - ref.vertices).abs().max().item()
    print(f"seed {seed}: max joint error {joint_err:.2e} m, max vertex error {vert_err:.2e} m")
    assert joint_err < TOL and vert_err < TOL
    # Non-trivial: the pose moves the body well away from rest.
    assert (verts - rest.vertices).abs().max() > 0.1
    # World rotations equal the chained SMPL-X rotations.
    r = torch.zeros_like(rotations)
    for j, p in enumerate(body.parents):
        r[:, j] = rotations[:, j] if p < 0 else r[:, p] @ rotations[:, j]
    assert (world[..., :3, :3] - r).abs().max() < 1e-5
    # Subset skinning agrees with full skinning.
    ids = torch.tensor([0, 7, 200, 439])
    assert torch.allclose(body.skin(rest, world, vertex_ids=ids), verts[:, ids], atol=1e-6)


def test_time_batched_fk_matches_smplx(body, model_file):
    """(B, T, J, 3, 3) rotations with one rest shape per batch element."""
    b, t = 2, 3
    aa, betas, transl = random_case(7, b * t)
    betas = betas.reshape(b, t, 10)[:, :1].expand(b, t, 10).reshape(b * t, 10).contiguous()
    ref = smplx_output(reference_model(model_file, b * t), aa, betas, transl)
    rest = body.rest(betas.reshape(b, t, 10)[:, 0].float())
    rot = roma.rotvec_to_rotmat(aa.float()).reshape(b, t, 55, 3, 3)
    root = rest.bone_poses[:, None, 0, :3, 3] + transl.float().reshape(b, t, 3)
    world = body.forward_kinematics(rest, rot, root)
    verts = body.skin(rest, world).reshape(b * t, -1, 3)
    joints = body.joint_positions(world).reshape(b * t, 55, 3)
    assert (joints.double() - ref.joints[:, :55]).abs().max() < TOL
    assert (verts.double() - ref.vertices).abs().max() < TOL


def test_identity_pose_is_rest(body):
    betas = torch.tensor([0.3, -0.7, 1.1, 0.0, 0.0, 0.5, -0.2, 0.0, 0.9, -1.4])
    rest = body.rest(betas)
    world = body.forward_kinematics(rest, torch.eye(3).expand(1, 55, 3, 3), rest.bone_poses[:, 0, :3, 3])
    assert torch.allclose(body.joint_positions(world), rest.bone_poses[..., :3, 3], atol=1e-6)
    assert torch.allclose(body.skin(rest, world), rest.vertices, atol=1e-6)


def test_missing_path_raises_clear_error(tmp_path):
    missing = tmp_path / "nowhere" / "SMPLX_NEUTRAL.npz"
    with pytest.raises(FileNotFoundError) as e:
        load_smplx_body(missing)
    msg = str(e.value)
    assert str(missing) in msg and "SMPL-X" in msg and ".npz" in msg and "licence" in msg
    with pytest.raises(FileNotFoundError, match="SMPLX_NEUTRAL.npz"):
        load_smplx_body(tmp_path)  # a folder without the model


def test_folder_holding_the_model(tmp_path):
    write_tiny_smplx(tmp_path / "SMPLX_NEUTRAL.npz")
    assert load_smplx_body(tmp_path).num_joints == 55


def test_wrong_suffix_raises(tmp_path):
    p = tmp_path / "SMPLX_NEUTRAL.pkl"
    p.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"\.npz"):
        load_smplx_body(p)


def test_missing_keys_raise_clear_error(tmp_path):
    p = write_tiny_smplx(tmp_path / "broken.npz", drop=("J_regressor", "weights", "hands_meanr"))
    with pytest.raises(ValueError) as e:
        load_smplx_body(p)
    msg = str(e.value)
    assert str(p) in msg and "missing keys" in msg
    for key in ("J_regressor", "weights", "hands_meanr"):
        assert key in msg
    assert "v_template" not in msg.split("missing keys")[1].split("(found")[0]


def test_truncated_file_raises_clear_error(tmp_path, model_file):
    data = open(model_file, "rb").read()
    p = tmp_path / "truncated.npz"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="could not be read as an SMPL-X model .npz"):
        load_smplx_body(p)
    q = tmp_path / "garbage.npz"
    q.write_bytes(b"\x00" * 100)
    with pytest.raises(ValueError, match=str(q).replace("\\", "\\\\")):
        load_smplx_body(q)


def test_wrong_joint_count_raises(tmp_path):
    arrays = fabricate_smplx_arrays()
    arrays["J_regressor"] = arrays["J_regressor"][:52]
    p = tmp_path / "smplh_like.npz"
    np.savez(p, **arrays)
    with pytest.raises(ValueError, match="J_regressor"):
        load_smplx_body(p)


def test_backend_selection(monkeypatch, model_file):
    """service.body.load_body_model picks this backend from IMOS_SMPLX_MODEL (cache bypassed)."""
    import service.body as body_pkg

    monkeypatch.setenv("IMOS_SMPLX_MODEL", model_file)
    model = body_pkg.load_body_model.__wrapped__("smplx")
    assert model.rig == "smplx" and model.num_joints == 55
    monkeypatch.delenv("IMOS_SMPLX_MODEL")
    with pytest.raises(RuntimeError, match="IMOS_SMPLX_MODEL"):
        body_pkg.load_body_model.__wrapped__("smplx")
