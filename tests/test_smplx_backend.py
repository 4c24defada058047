"""The SMPL-X backend against the `smplx` package itself, on a fabricated SMPL-X-layout file.

No real SMPL-X model is used (its licence forbids shipping it): `fixtures_smplx` writes a fake
one in the exact `.npz` layout and vertex count, with zero pose correctives so plain LBS must
match `smplx` exactly. Covered: the rig layout and the paper's joint groups, the rest body and
the public frame, FK and skinning against `smplx`, the landmarks at SMPL-X's vertex ids, the
glTF joint names, and the errors for bad files and for a bundle of the other body.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import roma
import torch

smplx = pytest.importorskip("smplx")

try:  # tests/ as a package or as a plain folder on sys.path
    from tests.fixtures_smplx import (
        NUM_VERTICES,
        PARENTS,
        fabricate_smplx_arrays,
        joint_positions,
        write_tiny_smplx,
    )
except ImportError:  # pragma: no cover
    from fixtures_smplx import (
        NUM_VERTICES,
        PARENTS,
        fabricate_smplx_arrays,
        joint_positions,
        write_tiny_smplx,
    )

from service.body import skeleton
from service.body.model import BodyModel
from service.body.smplx_backend import (
    FINGERTIP_IDS,
    KEYPOINT_IDS,
    NUM_BETAS,
    REQUIRED_KEYS,
    SMPLX_GROUPS,
    SMPLX_TO_RIG,
    load_smplx_body,
    smplx_vertex_ids,
)

torch.set_num_threads(1)
TOL = 1e-5  # metres


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> str:
    return str(write_tiny_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz"))


@pytest.fixture(scope="module")
def body(model_file) -> BodyModel:
    return load_smplx_body(model_file)


@pytest.fixture(scope="module")
def landmarks(body):
    from service.body.landmarks import compute_landmarks

    return compute_landmarks(body)


@pytest.fixture(scope="module")
def sources(body) -> list[int]:
    return list(body.smplx_joint_of_rig)


def reference_model(model_file: str, batch: int) -> torch.nn.Module:
    """The smplx package's own model of the file, in float64, flat hands, axis-angle hand pose."""
    return smplx.SMPLX(model_path=model_file, ext="npz", num_betas=NUM_BETAS, use_pca=False,
                       flat_hand_mean=True, dtype=torch.float64, batch_size=batch)


def random_case(seed: int, batch: int):
    g = torch.Generator().manual_seed(seed)
    aa = (torch.rand(batch, 55, 3, generator=g, dtype=torch.float64) * 2 - 1) * 1.2  # up to ~2 rad
    aa[:, 22:25] = 0.0  # jaw and eyes are not rig joints (skinned to the head)
    betas = (torch.rand(batch, NUM_BETAS, generator=g, dtype=torch.float64) * 2 - 1) * 2.5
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


def rig_rotations(aa: torch.Tensor, sources: list[int]) -> torch.Tensor:
    """(B, 55, 3) SMPL-X axis-angle -> (B, 53, 3, 3) rig rotations (the Root at rest)."""
    rot = roma.rotvec_to_rotmat(aa.float())
    eye = torch.eye(3).expand(aa.shape[0], 1, 3, 3)
    return torch.cat([eye if s < 0 else rot[:, s:s + 1] for s in sources], 1)


# ---- the file --------------------------------------------------------------------------------


def test_fabricated_file_is_deterministic_and_complete(tmp_path):
    a = fabricate_smplx_arrays()
    b = fabricate_smplx_arrays()
    assert all(np.array_equal(a[k], b[k]) for k in a if a[k].dtype != object)
    p = write_tiny_smplx(tmp_path / "a.npz")
    with np.load(p, allow_pickle=True) as data:
        keys = set(data.files)
        assert set(REQUIRED_KEYS) <= keys
        assert {"dynamic_lmk_faces_idx", "dynamic_lmk_bary_coords", "joint2num", "part2num",
                "vt", "ft", "hands_coeffsl", "hands_coeffsr"} <= keys
        assert data["v_template"].shape == (NUM_VERTICES, 3) == (10475, 3)
        assert data["shapedirs"].shape == (NUM_VERTICES, 3, 20)
        assert data["posedirs"].shape == (NUM_VERTICES, 3, 486)
        assert data["J_regressor"].shape == (55, NUM_VERTICES)
        assert data["f"].dtype == np.uint32 and data["f"].max() < NUM_VERTICES
        np.testing.assert_allclose(data["weights"].sum(1), 1.0, atol=1e-12)
        assert len(np.unique(data["f"])) == NUM_VERTICES  # every vertex is on a face
    sm = smplx.SMPLX(model_path=str(p), ext="npz", use_face_contour=True)  # the smplx package reads it
    assert sm.get_num_verts() == NUM_VERTICES


# ---- the rig layout and the paper's groups -----------------------------------------------------


def test_rig_layout_is_smplx_tree(body, sources, model_file):
    from smplx.joint_names import JOINT_NAMES

    assert (body.name, body.rig) == ("smplx", "smplx-rig53")
    assert body.joint_names == skeleton.JOINT_NAMES and body.parents == skeleton.PARENTS
    # Every SMPL-X joint but the jaw and the eyes is one rig joint, and SMPL-X's parents are the rig's.
    assert sorted(s for s in sources if s >= 0) == [j for j in range(55) if j not in (22, 23, 24)]
    for rig_j, sx in enumerate(sources):
        if sx > 0:
            assert sources.index(PARENTS[sx]) == skeleton.PARENTS[rig_j], skeleton.JOINT_NAMES[rig_j]
    assert sources[0] == -1 and sources[skeleton.JOINT_INDEX["pelvis"]] == 0
    # glTF names: SMPL-X's own.
    assert body.export_joint_names[0] == "root"
    assert body.export_joint_names[1:] == tuple(JOINT_NAMES[s] for s in sources[1:])
    assert body.export_joint_names[skeleton.JOINT_INDEX["hand_l"]] == "left_wrist"
    assert body.num_vertices == NUM_VERTICES


def test_paper_joint_groups(sources):
    """Arms 16-21, body 0-15, fingers 25-54 of SMPL-X are the rig's arm, body and finger joints."""
    def rig(ids):
        return {SMPLX_TO_RIG[i] for i in ids}

    assert rig(SMPLX_GROUPS["arms"]) == set(skeleton.ARM_JOINTS)
    assert rig(SMPLX_GROUPS["body"]) == set(skeleton.BODY_JOINTS)
    assert rig(SMPLX_GROUPS["fingers"]) == set(skeleton.FINGER_JOINTS)
    assert len(SMPLX_GROUPS["arms"]) == 6 and len(SMPLX_GROUPS["body"]) == 16


# ---- rest body and the public frame ----------------------------------------------------------


def test_rest_body_and_frame(body, model_file, sources):
    arrays = fabricate_smplx_arrays()
    rest0 = body.rest(torch.zeros(NUM_BETAS))
    poses = rest0.bone_poses[0]
    assert torch.equal(poses[:, :3, :3], torch.eye(3).expand(53, 3, 3))
    # Re-rooted: the Root at the origin, on the floor under the pelvis; the feet on y = 0.
    assert torch.equal(poses[0, :3, 3], torch.zeros(3))
    assert abs(float(rest0.vertices[0, :, 1].min())) < 1e-6
    offset = body.smplx_root_offset(torch.zeros(1, NUM_BETAS))[0].numpy()
    np.testing.assert_allclose(poses[1:, :3, 3].numpy(), joint_positions()[sources[1:]] - offset, atol=1e-6)
    np.testing.assert_allclose(rest0.vertices[0].numpy(), arrays["v_template"] - offset, atol=1e-6)
    # The public frame (+Y up, facing +Z, the left at +X): head above pelvis, nose in front, left at +X.
    j = {n: poses[skeleton.JOINT_INDEX[n], :3, 3] for n in ("pelvis", "head", "hand_l", "hand_r", "foot_l")}
    assert j["head"][1] > j["pelvis"][1] > j["foot_l"][1]
    assert j["hand_l"][0] > 0.5 > -0.5 > j["hand_r"][0]
    nose = rest0.vertices[0, smplx_vertex_ids()["nose"]]
    assert nose[2] > j["head"][2] + 0.05

    betas = torch.tensor([[1.5, -2.0, 0.5, 3.0, -1.0, 0.25]], dtype=torch.float64)
    with torch.no_grad():
        ref = reference_model(model_file, 1)(betas=betas, return_verts=True)
    rest = body.rest(betas.float())
    offset = body.smplx_root_offset(betas)[0].numpy()
    np.testing.assert_allclose(rest.vertices[0].numpy() + offset, ref.v_shaped[0].numpy(), atol=TOL)
    np.testing.assert_allclose(rest.bone_poses[0, 1:, :3, 3].numpy() + offset,
                               ref.joints[0, sources[1:]].numpy(), atol=TOL)
    assert (rest.vertices - rest0.vertices).abs().max() > 0.01  # the betas do change the body


@pytest.mark.parametrize("seed", [0, 1])
def test_fk_and_skinning_match_smplx(body, model_file, sources, seed):
    batch = 3
    aa, betas, transl = random_case(seed, batch)
    ref = smplx_output(reference_model(model_file, batch), aa, betas, transl)
    rest = body.rest(betas.float())
    root_translation = transl.float() + body.smplx_root_offset(betas).float()
    world = body.forward_kinematics(rest, rig_rotations(aa, sources), root_translation)
    joints = body.joint_positions(world)[:, 1:]
    verts = body.skin(rest, world)
    joint_err = (joints.double() - ref.joints[:, sources[1:]]).abs().max().item()
    vert_err = (verts.double() - ref.vertices).abs().max().item()
    print(f"seed {seed}: max joint error {joint_err:.2e} m, max vertex error {vert_err:.2e} m")
    assert joint_err < TOL and vert_err < TOL
    assert (verts - rest.vertices).abs().max() > 0.1  # the pose moves the body well away from rest


def test_identity_pose_is_rest(body):
    rest = body.rest(torch.tensor([0.3, -0.7, 1.1, 0.0, 0.0, 0.5]))
    world = body.forward_kinematics(rest, torch.eye(3).expand(1, 53, 3, 3), torch.zeros(1, 3))
    assert torch.allclose(body.joint_positions(world), rest.bone_poses[..., :3, 3], atol=1e-6)
    assert torch.allclose(body.skin(rest, world), rest.vertices, atol=1e-6)


# ---- landmarks -------------------------------------------------------------------------------


def test_landmark_vertex_ids_are_smplx_and_defined_once(body, landmarks):
    ids = smplx_vertex_ids()
    from smplx.vertex_ids import vertex_ids

    assert ids == vertex_ids["smplx"] and max(ids.values()) < NUM_VERTICES
    for label, key in KEYPOINT_IDS.items():
        assert body.keypoint_vertices[label][0].tolist() == [ids[key]]
    assert landmarks.points["nose"][0].tolist() == [ids["nose"]]
    assert landmarks.points["eye_l"][0].tolist() == [ids["leye"]]
    assert landmarks.points["ear_r"][0].tolist() == [ids["rear"]]
    assert landmarks.points["heel_l"][0].tolist() == [ids["LHeel"]]
    assert landmarks.points["toe_r"][0].tolist() == [ids["RBigToe"]]
    for name, key in FINGERTIP_IDS.items():
        assert landmarks.points[name][0].tolist() == [ids[key]]


def test_landmarks_sit_where_the_features_are(body, landmarks):
    rest = body.rest(torch.zeros(NUM_BETAS))
    v, j = rest.vertices[0], rest.bone_poses[0, :, :3, 3]
    p = {n: landmarks.position(n, v) for n in landmarks.points}
    head, neck = j[skeleton.JOINT_INDEX["head"]], j[skeleton.JOINT_INDEX["neck_01"]]
    # Face: eyes above the nose, mouth 2.5-4.5 cm below it, all in front of the head; ears lateral.
    assert p["eye_l"][1] > p["nose"][1] > p["mouth"][1] > neck[1]
    assert 0.025 < float(p["nose"][1] - p["mouth"][1]) < 0.045
    assert min(float(p[n][2]) for n in ("nose", "mouth", "eye_l", "eye_r")) > float(head[2]) + 0.05
    assert p["eye_l"][0] > 0 > p["eye_r"][0] and p["ear_l"][0] > p["eye_l"][0] and p["ear_r"][0] < p["eye_r"][0]
    assert p["chest"][2] > j[skeleton.JOINT_INDEX["spine_03"]][2]
    for s, sign in (("l", 1), ("r", -1)):
        # Fingertips beyond their distal joints; the palm on the palm side of the hand (T-pose: down).
        for f in skeleton.FINGER_NAMES:
            tip, j3 = p[f"tip_{f}_{s}"], j[skeleton.JOINT_INDEX[f"{f}_03_{s}"]]
            j2 = j[skeleton.JOINT_INDEX[f"{f}_02_{s}"]]
            assert float((tip - j3) @ (j3 - j2)) > 0, (f, s)
        from service.body.landmarks import hand_frame

        frame = {k: x[0] for k, x in hand_frame(rest.bone_poses, "left" if s == "l" else "right").items()}
        assert float((p[f"palm_{s}"] - frame["wrist"]) @ frame["normal"]) > 0.005
        assert float(frame["normal"][1]) < -0.9
        # Feet: heel behind the toe, both on the floor.
        assert p[f"heel_{s}"][2] < p[f"toe_{s}"][2] and p[f"sole_heel_{s}"][2] < p[f"sole_toe_{s}"][2]
        assert max(abs(float(p[n][1])) for n in (f"heel_{s}", f"sole_heel_{s}", f"sole_toe_{s}")) < 0.01
        assert sign * float(p[f"heel_{s}"][0]) > 0
    assert all(len(landmarks.hand_vertices_sparse[side]) == 300 for side in ("left", "right"))


def test_gltf_uses_smplx_joint_names(body):
    import json

    from service.export.gltf import motion_to_gltf
    from service.motion import Motion

    rest = body.rest(torch.zeros(NUM_BETAS))
    f = 3
    quat = np.array([0, 0, 0, 1.0], np.float32)
    motion = Motion(fps=30.0, rotations=np.tile(quat, (f, 53, 1)), root_translation=np.zeros((f, 3), np.float32),
                    object_name="mug", object_translation=np.zeros((f, 3), np.float32),
                    object_rotation=np.tile(quat, (f, 1)), holding=np.zeros(f, np.int64), shape=np.zeros(NUM_BETAS))
    gltf = json.loads(motion_to_gltf([motion], body, rest, include_mesh=False, binary=False))
    names = [n["name"] for n in gltf["nodes"][:53]]
    assert names == list(body.export_joint_names) and "left_wrist" in names and "hand_l" not in names


def test_shape_from_a_request(body):
    from service.body.shape import DEFAULT_SHAPE, ShapeError, body_shape_vector

    params = body.shape_params
    assert list(params) == [f"beta_{i}" for i in range(NUM_BETAS)]
    assert torch.equal(body_shape_vector(None, params), torch.zeros(NUM_BETAS))
    assert torch.equal(body_shape_vector(DEFAULT_SHAPE, params), torch.zeros(NUM_BETAS))  # the API's default
    assert body_shape_vector({"beta_1": -2.5}, params).tolist() == [0.0, -2.5, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(ShapeError, match="its own shape parameters"):
        body_shape_vector({**DEFAULT_SHAPE, "height": 0.8}, params)
    with pytest.raises(ShapeError, match=r"beta_0 = 4.0 is out of range; accepted: a number in \[-3.0, 3.0\]"):
        body_shape_vector({"beta_0": 4.0}, params)
    with pytest.raises(ShapeError, match="unknown shape parameters"):
        body_shape_vector({"beta_0": 1.0, "height": 0.5}, params)


# ---- errors ----------------------------------------------------------------------------------


def test_bundle_of_the_other_body_refused(body):
    from service.runtime.bundle import BundleError, check_body

    manifest = {"body_model": {"name": "anny", "rig": "game_engine"}, "joint_names": list(skeleton.JOINT_NAMES)}
    with pytest.raises(BundleError, match=r"trained on the 'anny' body model.*runs 'smplx'.*IMOS_BODY_BACKEND=anny"):
        check_body(manifest, body, "B")
    check_body({**manifest, "body_model": {"name": "smplx"}}, body, "B")  # the same body loads


def test_missing_path_raises_clear_error(tmp_path):
    missing = tmp_path / "nowhere" / "SMPLX_NEUTRAL.npz"
    with pytest.raises(FileNotFoundError) as e:
        load_smplx_body(missing)
    msg = str(e.value)
    assert str(missing) in msg and "SMPL-X" in msg and ".npz" in msg and "licence" in msg
    with pytest.raises(FileNotFoundError, match="SMPLX_NEUTRAL.npz"):
        load_smplx_body(tmp_path)  # a folder without the model


def test_folder_holding_the_model(tmp_path, model_file):
    import shutil

    shutil.copy(model_file, tmp_path / "SMPLX_NEUTRAL.npz")
    assert load_smplx_body(tmp_path).num_joints == 53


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
    data = Path(model_file).read_bytes()
    p = tmp_path / "truncated.npz"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="could not be read as an SMPL-X model .npz"):
        load_smplx_body(p)


def test_wrong_joint_count_raises(tmp_path):
    arrays = fabricate_smplx_arrays()
    arrays["J_regressor"] = arrays["J_regressor"][:52]
    p = tmp_path / "smplh_like.npz"
    np.savez(p, **arrays)
    with pytest.raises(ValueError, match="J_regressor"):
        load_smplx_body(p)


def test_too_few_vertices_for_smplx_ids(tmp_path):
    arrays = fabricate_smplx_arrays()
    keep = 5000
    for k in ("v_template", "shapedirs", "posedirs", "weights"):
        arrays[k] = arrays[k][:keep]
    arrays["J_regressor"] = arrays["J_regressor"][:, :keep]
    arrays["f"] = arrays["f"][(arrays["f"] < keep).all(1)]
    p = tmp_path / "small.npz"
    np.savez(p, **arrays)
    with pytest.raises(ValueError, match=r"5000 vertices.*10475"):
        load_smplx_body(p)


def test_backend_selection(monkeypatch, model_file):
    """service.body.load_body_model takes the backend and the model file from the Settings it is
    given, whatever the environment says, and from the environment without one (cache bypassed)."""
    import service.body as body_pkg
    from service.config import Settings

    monkeypatch.setattr(body_pkg, "_load", body_pkg._load.__wrapped__)
    monkeypatch.delenv("IMOS_BODY_BACKEND", raising=False)  # the environment: anny, no SMPL-X file
    monkeypatch.delenv("IMOS_SMPLX_MODEL", raising=False)
    model = body_pkg.load_body_model(settings=Settings(body_backend="smplx", smplx_model_path=model_file))
    assert model.name == "smplx" and model.num_joints == 53
    monkeypatch.setenv("IMOS_BODY_BACKEND", "smplx")
    monkeypatch.setenv("IMOS_SMPLX_MODEL", model_file)
    assert body_pkg.load_body_model().name == "smplx"
    with pytest.raises(RuntimeError, match="IMOS_SMPLX_MODEL"):  # the given file (none) wins over the environment's
        body_pkg.load_body_model(settings=Settings(smplx_model_path=None))
    with pytest.raises(ValueError, match="unknown body backend 'nope'"):
        body_pkg.load_body_model(settings=Settings(body_backend="nope"))


def test_an_engine_serves_the_body_of_its_settings(monkeypatch, model_file, tmp_path):
    """Engine(Settings(body_backend="smplx", ...)) loads SMPL-X though the environment says anny."""
    import service.body as body_pkg
    from service.api.engine import Engine
    from service.config import Settings

    monkeypatch.setattr(body_pkg, "_load", body_pkg._load.__wrapped__)
    monkeypatch.delenv("IMOS_BODY_BACKEND", raising=False)
    monkeypatch.delenv("IMOS_SMPLX_MODEL", raising=False)
    seen = []

    class Synth:  # the networks are not what this checks
        name, version, manifest, keyframe_fps = "fake", "0", {"manifest_sha256": "0" * 16}, 8.0

    def factory(bundle_dir, body, landmarks, *, ort_threads=1):
        seen.append(body)
        return Synth()

    settings = Settings(body_backend="smplx", smplx_model_path=model_file, warmup=False, store_backend="memory",
                        object_dir=tmp_path)
    engine = Engine(settings, synthesizer_factory=factory)
    engine.load()
    assert engine.ready, engine.error
    assert [b.name for b in seen] == ["smplx"] and engine.identity.body_model == "smplx"
