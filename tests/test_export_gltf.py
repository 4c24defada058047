"""glTF and JSON export: the Khronos validator, the file's structure, and that the file's own
forward kinematics and skinning reproduce the body model's (i.e. the animation is the motion)."""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import roma
import torch
import trimesh

from service.export import motion_to_gltf, motion_to_json
from service.export.gltf import body_uv_layout
from service.motion import HOLD_NAMES, Motion
from service.runtime.interpolate import interpolate_motion

JS_DIR = Path(__file__).resolve().parent / "js"
NUM_JOINTS = 53
PROP = NUM_JOINTS  # the prop bone's node (service/export/gltf.py)
F, FPS = 30, 30.0


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def require_tool(ok: bool, what: str) -> None:
    """Missing test tools fail in CI (CI=true) and skip locally."""
    if ok:
        return
    msg = f"{what} is missing; scripts/install_test_tools.sh installs it"
    if in_ci():
        pytest.fail(msg)
    pytest.skip(msg)


def make_motion(seed: int, shape: torch.Tensor, frames: int = F, scale: float = 0.25) -> Motion:
    """Random small joint rotations (with random quaternion signs), a moving root and object."""
    g = torch.Generator().manual_seed(seed)
    rel = roma.rotvec_to_unitquat(scale * torch.randn(frames, NUM_JOINTS, 3, generator=g, dtype=torch.float64))
    rel = rel * torch.where(torch.rand(frames, NUM_JOINTS, 1, generator=g) < 0.5, -1.0, 1.0).double()
    t = np.linspace(0.0, 1.0, frames)
    root = np.stack([0.2 * t, 0.02 * np.sin(6 * t), 0.6 * t], -1)
    obj_t = np.stack([0.3 + 0.1 * t, 0.8 + 0.2 * t, 0.4 + 0.6 * t], -1)
    obj_r = roma.rotvec_to_unitquat(torch.tensor(np.stack([0.3 * t, 2.5 * t, 0.0 * t], -1)))
    obj_r = obj_r * torch.where(torch.arange(frames) % 3 == 0, -1.0, 1.0)[:, None].double()  # sign noise
    holding = np.array([0] * (frames // 3) + [2] * (frames // 3) + [3] * (frames - 2 * (frames // 3)))
    return Motion(fps=FPS, rotations=rel.float().numpy(), root_translation=root.astype(np.float32),
                  object_name="box", object_translation=obj_t.astype(np.float32),
                  object_rotation=obj_r.float().numpy(), holding=holding, shape=shape.numpy(),
                  flags=[f"seed_{seed}"])


def object_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box((0.3, 0.2, 0.25))
    box.apply_translation((0.0, 0.1, 0.0))  # object frame: origin at the base centre
    return box


@pytest.fixture(scope="module")
def glb(body, rest, motions):
    return motion_to_gltf(motions, body, rest, object_mesh=object_mesh())


# ---- reading a file back ---------------------------------------------------------------------
def load(data: bytes) -> tuple[pygltflib.GLTF2, bytes]:
    if data[:4] == b"glTF":
        g = pygltflib.GLTF2.load_from_bytes(data)
        return g, g.binary_blob()
    g = pygltflib.GLTF2().from_json(data.decode("utf-8"))
    uri = g.buffers[0].uri
    assert uri.startswith("data:application/octet-stream;base64,")
    return g, base64.b64decode(uri.split(",", 1)[1])


def accessor(g: pygltflib.GLTF2, blob: bytes, i: int) -> np.ndarray:
    a = g.accessors[i]
    v = g.bufferViews[a.bufferView]
    assert v.byteStride is None
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[a.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a.type]
    start = (v.byteOffset or 0) + (a.byteOffset or 0)
    assert start % 4 == 0 and start + a.count * width * np.dtype(dtype).itemsize <= v.byteOffset + v.byteLength
    out = np.frombuffer(blob, dtype, a.count * width, start).reshape(a.count, width)
    return out[:, 0] if width == 1 else out


def channels(g, blob, anim: int) -> dict[tuple[int, str], tuple[np.ndarray, np.ndarray]]:
    a = g.animations[anim]
    out = {}
    for ch in a.channels:
        s = a.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        out[(ch.target.node, ch.target.path)] = (accessor(g, blob, s.input), accessor(g, blob, s.output))
    return out


def quat_matrix(q: np.ndarray) -> np.ndarray:
    return roma.unitquat_to_rotmat(torch.as_tensor(np.asarray(q, dtype=np.float64))).numpy()


def gltf_world(g, blob, anim: int, frame: int, parents) -> np.ndarray:
    """World transforms (J, 4, 4) of the joint nodes at keyframe `frame`, composed in numpy."""
    ch = channels(g, blob, anim)
    world = np.zeros((NUM_JOINTS, 4, 4))
    for j in range(NUM_JOINTS):  # parents precede children in the joint order
        node = g.nodes[j]
        t = np.asarray(node.translation or [0, 0, 0], dtype=np.float64)
        q = np.asarray(node.rotation or [0, 0, 0, 1], dtype=np.float64)
        if (j, "translation") in ch:
            t = ch[(j, "translation")][1][frame].astype(np.float64)
        if (j, "rotation") in ch:
            q = ch[(j, "rotation")][1][frame].astype(np.float64)
        local = np.eye(4)
        local[:3, :3], local[:3, 3] = quat_matrix(q), t
        world[j] = local if parents[j] < 0 else world[parents[j]] @ local
    return world


def prop_world(g, blob, anim: int, frame: int) -> np.ndarray:
    """The prop bone's world transform (4, 4) at keyframe `frame`: the root node's animated
    transform @ the prop's animated local transform."""
    ch = channels(g, blob, anim)
    out = np.eye(4)
    for node in (0, PROP):
        local = np.eye(4)
        local[:3, :3] = quat_matrix(ch[(node, "rotation")][1][frame].astype(np.float64))
        local[:3, 3] = ch[(node, "translation")][1][frame]
        out = out @ local
    return out


def validate(*paths: Path) -> list[dict]:
    node = shutil.which("node")
    require_tool(node is not None, "node")
    require_tool((JS_DIR / "node_modules" / "gltf-validator").is_dir(), "tests/js/node_modules (npm install)")
    proc = subprocess.run([node, str(JS_DIR / "validate.mjs"), *map(str, paths)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 1), proc.stderr
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]


# ---- the Khronos validator -------------------------------------------------------------------
def test_khronos_validator_reports_no_errors(body, rest, motions, glb, tmp_path):
    files = {
        "full.glb": glb,
        "skeleton.glb": motion_to_gltf(motions[:1], body, rest, include_mesh=False, object_mesh=object_mesh()),
        "full.gltf": motion_to_gltf(motions, body, rest, object_mesh=object_mesh(), binary=False),
    }
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    reports = validate(*(tmp_path / n for n in files))
    assert len(reports) == len(files)
    for r in reports:
        assert r["errors"] == 0, r["messages"]
        # Warnings are allowed by the design, but this export has none; a new one deserves a look.
        assert r["warnings"] == 0, r["messages"]


def test_library_objects_export_and_validate(body, rest, shape, tmp_path):
    """object_mesh=None takes the mesh from the object library (service.objects)."""
    objects = pytest.importorskip("service.objects")
    names = ("mug", "teapot", "stanfordbunny", "toruslarge")
    for name in names:
        m = make_motion(4, shape)
        m.object_name = name
        data = motion_to_gltf([m], body, rest, include_mesh=False)
        g, blob = load(data)
        obj = g.nodes[-1]
        assert obj.name == f"object_{name}" and obj.skin == 0
        pos = accessor(g, blob, g.meshes[obj.mesh].primitives[0].attributes.POSITION)
        assert np.abs(pos - np.asarray(objects.get_object(name).mesh.vertices)).max() < 1e-6
        (tmp_path / f"{name}.glb").write_bytes(data)
    for r in validate(*(tmp_path / f"{n}.glb" for n in names)):
        assert r["errors"] == 0 and r["warnings"] == 0, r["messages"]
    with pytest.raises(KeyError):
        bad = make_motion(4, shape)
        bad.object_name = "no_such_object"
        motion_to_gltf([bad], body, rest, include_mesh=False)


def test_object_to_glb_is_the_mesh_alone(tmp_path):
    """GET /v1/objects/{name}.glb's writer: one node, the mesh's vertices and faces, a valid file."""
    from service.export.gltf import object_to_glb

    mesh = object_mesh()
    g, blob = load(object_to_glb("box_2", mesh))
    assert [n.name for n in g.nodes] == ["object:box_2"] and g.scenes[0].nodes == [0]
    prim = g.meshes[g.nodes[0].mesh].primitives[0]
    assert np.abs(accessor(g, blob, prim.attributes.POSITION) - np.asarray(mesh.vertices)).max() < 1e-6
    assert (accessor(g, blob, prim.indices).reshape(-1, 3) == np.asarray(mesh.faces)).all()
    assert g.materials[prim.material].name == "object"
    (tmp_path / "object.glb").write_bytes(object_to_glb("box_2", mesh))
    (r,) = validate(tmp_path / "object.glb")
    assert r["errors"] == 0 and r["warnings"] == 0, r["messages"]


def test_validator_harness_sees_errors(glb, tmp_path):
    """The harness really validates: a file with a wrong POSITION min must be reported."""
    g, blob = load(glb)
    pos = g.meshes[0].primitives[0].attributes.POSITION
    g.accessors[pos].min = [v - 1.0 for v in g.accessors[pos].min]
    g.set_binary_blob(blob)
    (tmp_path / "bad.glb").write_bytes(b"".join(g.save_to_bytes()))
    (r,) = validate(tmp_path / "bad.glb")
    assert r["errors"] > 0 and any(m["code"] == "ACCESSOR_MIN_MISMATCH" for m in r["messages"])


# ---- structure -------------------------------------------------------------------------------
def test_structure(body, rest, motions, glb):
    g, blob = load(glb)
    assert g.asset.version == "2.0" and g.asset.generator.startswith("imos-service")
    assert len(g.nodes) == NUM_JOINTS + 3  # joints, the prop bone, body mesh node, object node
    assert [n.name for n in g.nodes[:NUM_JOINTS]] == list(body.joint_names)
    assert g.nodes[PROP].name == "prop" and PROP in g.nodes[0].children and g.nodes[PROP].mesh is None
    assert g.nodes[NUM_JOINTS + 1].mesh is not None and g.nodes[NUM_JOINTS + 1].skin == 0
    assert g.nodes[NUM_JOINTS + 2].name == "object_box" and g.nodes[NUM_JOINTS + 2].skin == 0
    assert sorted(g.scenes[g.scene].nodes) == [0, NUM_JOINTS + 1, NUM_JOINTS + 2]
    for j, p in enumerate(body.parents):  # the hierarchy
        if p >= 0:
            assert j in g.nodes[p].children
    # bind pose on the nodes = rest local transforms
    local = rest.local[0].double().numpy()
    for j in range(NUM_JOINTS):
        assert np.allclose(g.nodes[j].translation, local[j, :3, 3], atol=1e-6)
        assert np.allclose(quat_matrix(g.nodes[j].rotation), local[j, :3, :3], atol=1e-6)
    # skin
    (skin,) = g.skins
    assert skin.joints == list(range(NUM_JOINTS + 1)) and skin.skeleton == 0
    ibm = accessor(g, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    inv_rest = torch.linalg.inv(rest.bone_poses[0].double()).numpy()
    assert ibm.shape == (NUM_JOINTS + 1, 4, 4) and np.abs(ibm[:NUM_JOINTS] - inv_rest).max() < 1e-5
    assert np.array_equal(ibm[PROP], np.eye(4))  # the prop's bind pose: the world origin
    # the object: rigidly bound to the prop
    oprim = g.meshes[g.nodes[NUM_JOINTS + 2].mesh].primitives[0]
    assert (accessor(g, blob, oprim.attributes.JOINTS_0)[:, 0] == PROP).all()
    assert (accessor(g, blob, oprim.attributes.WEIGHTS_0) == [1, 0, 0, 0]).all()
    # body mesh: rest vertices of this shape, two influence sets summing to 1
    prim = g.meshes[g.nodes[NUM_JOINTS + 1].mesh].primitives[0]
    attrs = prim.attributes
    pos = accessor(g, blob, attrs.POSITION)
    ids, uvs, faces = body_uv_layout(body)  # the body split at its UV seams
    assert len(np.unique(ids)) == body.num_vertices and len(ids) < 1.2 * body.num_vertices
    assert np.abs(pos - rest.vertices[0].numpy()[ids]).max() < 1e-6
    uv = accessor(g, blob, attrs.TEXCOORD_0)
    assert np.array_equal(uv, uvs) and uv.min() >= 0 and uv.max() <= 1
    assert np.array_equal(ids[faces], body.faces)  # the same triangles
    assert g.accessors[attrs.POSITION].min is not None and g.accessors[attrs.POSITION].max is not None
    normals = accessor(g, blob, attrs.NORMAL)
    assert np.abs(np.linalg.norm(normals, axis=1) - 1).max() < 1e-5
    weights = accessor(g, blob, attrs.WEIGHTS_0).astype(np.float64)
    w1 = accessor(g, blob, attrs.WEIGHTS_1)
    assert np.abs(weights.sum(1) + w1.sum(1) - 1).max() < 1e-5
    assert (weights[:, :-1] >= weights[:, 1:]).all() and (weights[:, 3] >= w1[:, 0]).all()  # sorted
    idx = accessor(g, blob, prim.indices).reshape(-1, 3)
    assert np.array_equal(idx, faces)
    # animations
    assert [a.name for a in g.animations] == ["sample_0", "sample_1"]
    assert g.animations[1].extras["holding"] == [HOLD_NAMES[h] for h in motions[1].holding]
    assert g.animations[1].extras["flags"] == ["seed_1"] and g.animations[1].extras["fps"] == FPS
    for a, m in enumerate(motions):
        ch = channels(g, blob, a)
        assert len(ch) == NUM_JOINTS + 3
        assert all((j, "rotation") in ch for j in range(NUM_JOINTS))
        times, root = ch[(0, "translation")]
        assert np.allclose(times, np.arange(F) / FPS, atol=1e-6)
        sampler = g.animations[a].samplers[g.animations[a].channels[0].sampler]
        assert g.accessors[sampler.input].min == [0.0] and g.accessors[sampler.input].max[0] == pytest.approx((F - 1) / FPS)
        assert np.array_equal(root, m.root_translation)  # the Root's translation = the motion's
        for j in (0, 7, 27, 47):  # node-local rotation = bind local rotation @ relative rotation
            q = ch[(j, "rotation")][1]
            expected = local[j, :3, :3] @ quat_matrix(m.rotations[:, j])
            assert np.abs(quat_matrix(q) - expected).max() < 1e-5
        for j in range(NUM_JOINTS):  # sign continuity
            q = ch[(j, "rotation")][1].astype(np.float64)
            assert ((q[1:] * q[:-1]).sum(1) >= 0).all()
            assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-6
        obj_q = ch[(PROP, "rotation")][1].astype(np.float64)
        assert ((obj_q[1:] * obj_q[:-1]).sum(1) >= 0).all()
        for k in (0, 11, F - 1):  # the prop's world transform (root @ prop local) = the object's pose
            world = prop_world(g, blob, a, k)
            assert np.abs(world[:3, 3] - m.object_translation[k]).max() < 1e-5
            assert np.abs(world[:3, :3] - quat_matrix(m.object_rotation[k])).max() < 1e-5


def test_gltf_json_form_matches_glb(body, rest, motions, glb):
    g, blob = load(glb)
    g2, blob2 = load(motion_to_gltf(motions, body, rest, object_mesh=object_mesh(), binary=False))
    assert blob2 == blob[: len(blob2)] and len(blob) - len(blob2) < 4
    assert len(g2.accessors) == len(g.accessors) and len(g2.nodes) == len(g.nodes)


def test_gltf_forward_kinematics_and_skinning_reproduce_the_motion(body, rest, motions, glb):
    g, blob = load(glb)
    prim = g.meshes[0].primitives[0]
    joints = np.concatenate([accessor(g, blob, prim.attributes.JOINTS_0), accessor(g, blob, prim.attributes.JOINTS_1)], 1)
    weights = np.concatenate([accessor(g, blob, prim.attributes.WEIGHTS_0), accessor(g, blob, prim.attributes.WEIGHTS_1)], 1)
    ibm = accessor(g, blob, g.skins[0].inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
    ibm = ibm[:NUM_JOINTS]  # the body's joints (the body has no weight on the prop)
    verts = accessor(g, blob, prim.attributes.POSITION).astype(np.float64)
    for a, m in enumerate(motions):
        with torch.no_grad():
            world = body.forward_kinematics(rest, torch.as_tensor(m.rotations)[None],
                                            torch.as_tensor(m.root_translation)[None])[0]
        for k in (0, 13, F - 1):
            mine = gltf_world(g, blob, a, k, body.parents)
            assert np.abs(mine[:, :3, 3] - world[k, :, :3, 3].numpy()).max() < 1e-4
            assert np.abs(mine[:, :3, :3] - world[k, :, :3, :3].numpy()).max() < 1e-4
        k = 21  # glTF skinning (jointMatrix = world @ inverseBind, weighted) = body.skin
        jm = gltf_world(g, blob, a, k, body.parents) @ ibm
        blend = np.einsum("vi,vixy->vxy", weights.astype(np.float64), jm[joints])
        skinned = (blend[:, :3, :3] @ verts[:, :, None])[..., 0] + blend[:, :3, 3]
        with torch.no_grad():
            ref = body.skin(rest, world[k][None])[0].numpy()[body_uv_layout(body)[0]]
        assert np.abs(skinned - ref).max() < 1e-4


def test_skeleton_only(body, rest, motions):
    g, blob = load(motion_to_gltf(motions, body, rest, include_mesh=False, object_mesh=object_mesh()))
    # No body mesh, but the skin stays (the object is bound to the prop), so tools import a rig.
    assert len(g.nodes) == NUM_JOINTS + 2 and len(g.skins) == 1 and g.skins[0].joints == list(range(NUM_JOINTS + 1))
    assert all(n.mesh is None for n in g.nodes[:NUM_JOINTS + 1])
    assert len(g.meshes) == 1 and g.nodes[-1].skin == 0
    assert len(g.animations) == 2
    world = gltf_world(g, blob, 0, 5, body.parents)
    with torch.no_grad():
        ref = body.forward_kinematics(rest, torch.as_tensor(motions[0].rotations[5]),
                                      torch.as_tensor(motions[0].root_translation[5]))[0]
    assert np.abs(world[:, :3, 3] - ref[:, :3, 3].numpy()).max() < 1e-4


def test_export_rejects_mixed_samples(body, rest, motions, shape):
    other = make_motion(2, shape)
    other.object_name = "mug"
    with pytest.raises(ValueError, match="one object"):
        motion_to_gltf([motions[0], other], body, rest, object_mesh=object_mesh())
    with pytest.raises(ValueError, match="body shape"):
        motion_to_gltf([make_motion(3, shape + 0.1)], body, rest, object_mesh=object_mesh())


# ---- JSON --------------------------------------------------------------------------------------
def test_motion_json(body, rest, motions, glb):
    out = motion_to_json(motions, body, rest, include_positions=True)
    json.dumps(out)  # plain JSON types only
    assert out["fps"] == FPS and out["num_frames"] == F
    assert out["convention"]["up"] == "+Y"
    sk = out["skeleton"]
    assert sk["joints"] == list(body.joint_names) and sk["parents"] == list(body.parents)
    bind_t, bind_q = np.array(sk["bind_translations"]), np.array(sk["bind_rotations"])
    local = rest.local[0].double().numpy()
    assert bind_t.shape == (NUM_JOINTS, 3) and np.abs(bind_t - local[:, :3, 3]).max() < 1e-6
    assert np.abs(quat_matrix(bind_q) - local[:, :3, :3]).max() < 1e-5
    g, blob = load(glb)
    assert len(out["samples"]) == 2
    for a, (s, m) in enumerate(zip(out["samples"], motions)):
        rot, root = np.array(s["rotations"]), np.array(s["root_translation"])
        pos = np.array(s["positions"])
        assert rot.shape == (F, NUM_JOINTS, 4) and root.shape == (F, 3) and pos.shape == (F, NUM_JOINTS, 3)
        assert np.abs(np.linalg.norm(rot, axis=-1) - 1).max() < 1e-5
        assert np.abs(root - m.root_translation).max() < 1e-6
        ch = channels(g, blob, a)  # the same rotations as the glTF animation
        assert np.abs(rot[:, 7] - ch[(7, "rotation")][1]).max() < 2e-6
        with torch.no_grad():
            world = body.forward_kinematics(rest, torch.as_tensor(m.rotations)[None],
                                            torch.as_tensor(m.root_translation)[None])[0]
        assert np.abs(pos - world[..., :3, 3].numpy()).max() < 2e-6
        # the documented FK over the JSON alone gives the same positions
        w = np.zeros((F, NUM_JOINTS, 4, 4))
        for j, p in enumerate(body.parents):
            lt = np.tile(np.eye(4), (F, 1, 1))
            lt[:, :3, :3] = quat_matrix(rot[:, j])
            lt[:, :3, 3] = root if p < 0 else bind_t[j]
            w[:, j] = lt if p < 0 else w[:, p] @ lt
        assert np.abs(w[..., :3, 3] - pos).max() < 1e-4
        obj = s["object"]
        assert obj["name"] == "box"
        assert np.array(obj["translation"]).shape == (F, 3) and np.array(obj["rotation"]).shape == (F, 4)
        assert np.abs(quat_matrix(obj["rotation"]) - quat_matrix(m.object_rotation)).max() < 1e-5
        assert s["holding"] == [HOLD_NAMES[h] for h in m.holding] and set(s["holding"]) <= set(HOLD_NAMES)
        assert s["flags"] == m.flags
    assert "positions" not in motion_to_json(motions, body, rest)["samples"][0]


def test_resampling(body, rest, motions):
    out = motion_to_json(motions[:1], body, rest, fps=15.0)
    assert out["fps"] == 15.0 and out["num_frames"] == 15
    full = motion_to_json(motions[:1], body, rest)
    s, f = out["samples"][0], full["samples"][0]
    assert np.allclose(s["rotations"][3], f["rotations"][6], atol=1e-5)  # t = 0.2 s
    assert np.allclose(s["root_translation"][5], f["root_translation"][10], atol=1e-6)
    assert s["holding"][7] == f["holding"][14]
    m = interpolate_motion(motions[0], 60.0)
    assert m.num_frames == 2 * F - 1 and m.fps == 60.0
    mid = roma.unitquat_slerp(torch.as_tensor(motions[0].rotations[4], dtype=torch.float64),
                              torch.as_tensor(motions[0].rotations[5], dtype=torch.float64),
                              torch.tensor([0.5], dtype=torch.float64), shortest_arc=True)[0]
    assert np.abs(quat_matrix(m.rotations[9]) - quat_matrix(mid)).max() < 1e-5
    g, _ = load(motion_to_gltf(motions[:1], body, rest, object_mesh=object_mesh(), fps=60.0))
    assert g.animations[0].extras["num_frames"] == 2 * F - 1
