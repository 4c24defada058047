"""glTF 2.0 export of synthesised motions: a skinned body, the joint hierarchy, the held object
as part of the rig, and one animation per sample. Binary (.glb) or JSON (.gltf with the buffer as
a data URI). The FBX and BVH writers start from this file (service/export/fbx.py, bvh.py).
`object_to_glb` writes an object's mesh alone (GET /v1/objects/{name}.glb): this file is the
service's only glTF writer.

Layout of the file (node indices are stable; consumers and tests rely on them):
    nodes[0 .. J-1]  the joints, node j = body joint j, named by joint name; TRS = the bind pose
                     (rest local transform of the joint in its parent; the Root's is its rest
                     world transform). Node 0 (the skeleton's root) is a scene root.
    nodes[J]         "prop" (service/export/rig.py PROP_BONE), the held object's bone: a child of
                     node 0, bind pose at the world origin (its TRS = the inverse of node 0's).
    nodes[J+1]       "body": the skinned body mesh (no transform, a scene root, as glTF asks);
                     absent with include_mesh=False (the skin is kept: the object uses it, so
                     every tool still imports an armature).
    next node        the object ("object_<name>"), its mesh skinned rigidly to the prop bone
                     (JOINTS_0 = prop, weight 1), a scene root.
    skins[0]         joints 0 .. J (J = the prop), skeleton = node 0, inverse bind matrices =
                     inverse rest world transforms P^-1 (the root at the origin; the prop's is
                     the identity, its mesh being in the object frame).
    animations[i]    clip_names[i] (default "sample_i"): a rotation channel per joint (node-local
                     rotation q_bind * q_rel, as in the JSON output), a translation channel on
                     node 0 (its world position, since it has no parent), the prop's translation
                     and rotation (the object's pose in node 0's frame); LINEAR, keyframe times
                     frame / fps. extras: fps, num_frames, holding (per frame), flags.
Names hold only [A-Za-z0-9_] (service/export/names.py) except the body's own joint names.

Skin weights: Anny has up to 6 influences per vertex, so the body carries two sets,
JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1 (as many sets of 4 as the body needs), influences
sorted by weight, largest first, weights summing to 1 across the sets. Viewers that read all
sets (Blender, Babylon.js, the glTF spec) reproduce `BodyModel.skin` exactly; three.js reads
only set 0 and renormalises it, i.e. it shows the top 4 influences (visually indistinguishable
at the joints we tried).

UVs: TEXCOORD_0 on the body where the backend has them (Anny: MakeHuman's layout), the mesh
split at the UV seams (`body_uv_layout`: each glTF vertex's body vertex, 13,718 -> 14,898 for
Anny); SMPL-X has none.

Materials: simple PBR colours, materials[0] "object" OBJECT_COLOUR, materials[1] "body"
BODY_COLOUR (linear RGBA; no body material without the mesh).
Everything is float32 (joint indices uint8/uint16, vertex indices uint16/uint32), buffer views
4-byte aligned.
"""

from __future__ import annotations

import base64
import json
import weakref
from collections.abc import Sequence

import numpy as np
import pygltflib as G

from service import __version__
from service.body.frame import CONVENTION
from service.export.motion_json import (
    bind_local,
    check_motions,
    node_local_rotations,
    quat_continuity,
)
from service.export.names import safe_name
from service.export.rig import ARMATURE, PROP_BONE, inverse_pose, relative_pose
from service.motion import HOLD_NAMES, Motion
from service.runtime.interpolate import interpolate_motion

GENERATOR = f"imos-service {__version__} (pygltflib {G.__version__})"
BODY_COLOUR = (0.80, 0.52, 0.40, 1.0)  # linear RGBA, a skin tone
OBJECT_COLOUR = (0.15, 0.35, 0.85, 1.0)  # linear RGBA, blue

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_COMPONENT = {np.dtype(np.float32): _FLOAT, np.dtype(np.uint8): _UBYTE,
              np.dtype(np.uint16): _USHORT, np.dtype(np.uint32): _UINT}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class _Buffer:
    """One binary buffer, its buffer views (each 4-byte aligned) and accessors."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[G.BufferView] = []
        self.accessors: list[G.Accessor] = []

    def _view(self, raw: bytes, target: int | None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        self.views.append(G.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw), target=target))
        self.data += raw
        return len(self.views) - 1

    def _accessor(self, view: int, offset: int, a: np.ndarray, minmax: bool) -> int:
        width = int(np.prod(a.shape[1:])) if a.ndim > 1 else 1
        acc = G.Accessor(bufferView=view, byteOffset=offset, componentType=_COMPONENT[a.dtype],
                         count=int(a.shape[0]), type=_TYPE[width])
        if minmax:
            flat = a.reshape(a.shape[0], width)
            acc.min = [v.item() for v in flat.min(0)]
            acc.max = [v.item() for v in flat.max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def add(self, a: np.ndarray, *, target: int | None = None, minmax: bool = False) -> int:
        a = np.ascontiguousarray(a)
        return self._accessor(self._view(a.tobytes(), target), 0, a, minmax)

    def add_many(self, arrays: Sequence[np.ndarray], *, minmax: bool = False) -> list[int]:
        """Several accessors of one shape and type packed in one (non-vertex) buffer view."""
        arrays = [np.ascontiguousarray(a) for a in arrays]
        view = self._view(b"".join(a.tobytes() for a in arrays), None)
        out, offset = [], 0
        for a in arrays:
            out.append(self._accessor(view, offset, a, minmax))
            offset += a.nbytes
        return out


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3) float32; +Y for vertices on no face."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2 * area * unit normal
    n = np.stack([np.bincount(f.ravel(), np.repeat(fn[:, k], 3), minlength=len(v)) for k in range(3)], -1)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 1e-20, n / np.maximum(length, 1e-30), np.array([0.0, 1.0, 0.0]))
    return n.astype(np.float32)


def skin_influences(weights: np.ndarray, max_sets: int = 2) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Dense (V, J) skin weights -> sets of 4 (joints uint8/uint16 (V, 4), weights float32 (V, 4)),
    influences sorted by weight (largest first), as many sets as the densest vertex needs (at
    most `max_sets`; extra influences are dropped and the rest renormalised); zero-weight slots
    point at joint 0; the weights of a vertex sum to 1 across the sets."""
    w = np.asarray(weights, dtype=np.float64)
    w = np.where(w > 0, w, 0.0)
    n_sets = min(max(1, -(-int((w > 0).sum(1).max()) // 4)), max_sets)
    k = 4 * n_sets
    idx = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, idx, 1)
    top /= top.sum(1, keepdims=True)
    top32 = top.astype(np.float32)
    # Put the float32 rounding residue on the largest weight so each row sums to 1 in float32.
    top32[:, 0] += (1.0 - top32.astype(np.float64).sum(1)).astype(np.float32)
    idx = np.where(top32 > 0, idx, 0).astype(np.uint8 if w.shape[1] <= 256 else np.uint16)
    return [idx[:, 4 * s:4 * s + 4] for s in range(n_sets)], [top32[:, 4 * s:4 * s + 4] for s in range(n_sets)]


_INFLUENCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def body_influences(body) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """`skin_influences` of a body model's weights, computed once per body: they depend on the
    weights alone and cost ~15 ms, half of a skinned glb export."""
    if body not in _INFLUENCES:
        _INFLUENCES[body] = skin_influences(body.skin_weights.detach().numpy())
    return _INFLUENCES[body]


_UV_LAYOUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def body_uv_layout(body) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The body's texture layout as glTF needs it (one UV per vertex), or None when the backend
    has no UVs (SMPL-X). Anny (MakeHuman's base mesh) has UVs per face corner with seams, so the
    mesh is split where a vertex has several UVs: returns vertex_ids (N,) (each glTF vertex's body
    vertex), uvs (N, 2) float32 (glTF's origin at the top left: v flipped) and faces (F, 3) into
    the N vertices. Computed once per body."""
    if body in _UV_LAYOUTS:
        return _UV_LAYOUTS[body]
    anny = getattr(body, "backend_module", None)
    uv, corner_uv = getattr(anny, "texture_coordinates", None), getattr(anny, "face_texture_coordinate_indices", None)
    layout = None
    if uv is not None and corner_uv is not None and tuple(corner_uv.shape) == np.asarray(body.faces).shape:
        pairs = np.stack([np.asarray(body.faces).reshape(-1), np.asarray(corner_uv).reshape(-1)], 1)
        unique, inverse = np.unique(pairs, axis=0, return_inverse=True)
        uvs = np.asarray(uv, dtype=np.float64)[unique[:, 1]]
        uvs[:, 1] = 1.0 - uvs[:, 1]
        layout = (unique[:, 0].copy(), uvs.astype(np.float32), inverse.reshape(-1, 3))
    _UV_LAYOUTS[body] = layout
    return layout


def _material(name: str, colour) -> G.Material:
    return G.Material(name=name, pbrMetallicRoughness=G.PbrMetallicRoughness(
        baseColorFactor=[float(c) for c in colour], metallicFactor=0.0, roughnessFactor=0.8))


def _object_mesh(name: str, object_mesh):
    if object_mesh is not None:
        return object_mesh
    from service.objects import (
        get_object,  # the object library (lazy: optional at import time)
    )

    return get_object(name).mesh


def object_to_glb(name: str, mesh) -> bytes:
    """An object's mesh alone as a glb: one node ("object:<name>") and its mesh, in the object frame
    (origin at the base centre, +Y up, metres), material "object" OBJECT_COLOUR. mesh: a
    trimesh.Trimesh (a library object's, or an upload's full mesh)."""
    buf = _Buffer()
    v = np.asarray(mesh.vertices, dtype=np.float32)
    f = np.asarray(mesh.faces)
    attrs = {"POSITION": buf.add(v, target=_ARRAY_BUFFER, minmax=True),
             "NORMAL": buf.add(vertex_normals(v, f), target=_ARRAY_BUFFER)}
    idx = buf.add(f.astype(np.uint16 if len(v) < 65535 else np.uint32).reshape(-1), target=_ELEMENT_ARRAY_BUFFER)
    blob = bytes(buf.data) + b"\0" * (-len(buf.data) % 4)
    gltf = G.GLTF2(asset=G.Asset(version="2.0", generator=GENERATOR), scene=0,
                   scenes=[G.Scene(name=name, nodes=[0])], nodes=[G.Node(name=f"object:{name}", mesh=0)],
                   meshes=[G.Mesh(name=name, primitives=[G.Primitive(attributes=G.Attributes(**attrs), indices=idx,
                                                                     material=0)])],
                   materials=[_material("object", OBJECT_COLOUR)], accessors=buf.accessors, bufferViews=buf.views,
                   buffers=[G.Buffer(byteLength=len(blob))])
    gltf.set_binary_blob(blob)
    return b"".join(gltf.save_to_bytes())


def motion_to_gltf(
    motions: Sequence[Motion],
    body,
    rest,
    *,
    include_mesh: bool = True,
    object_mesh=None,
    binary: bool = True,
    fps: float | None = None,
    clip_names: Sequence[str] | None = None,
) -> bytes:
    """Motions (the samples of one request: one body shape, one object) -> glTF 2.0 bytes.

    body: the `BodyModel`; rest: `body.rest(shape)` for the samples' shape (batch of 1).
    include_mesh: the skinned body mesh (else the joint hierarchy only, no skin).
    object_mesh: a trimesh.Trimesh in the object frame (+Y up, origin at the base centre);
        None looks it up with `service.objects.get_object(motions[0].object_name).mesh`.
    binary: .glb bytes; else .gltf JSON (UTF-8) with the buffer embedded as a data URI.
    fps: output frame rate (None: the motions' own; otherwise each motion is resampled).
    clip_names: one animation name per sample (service/export/names.py clip_name); default
        "sample_i".
    """
    check_motions(motions, body.num_joints)
    if fps is not None:
        motions = [interpolate_motion(m, fps) for m in motions]
    names = {m.object_name for m in motions}
    if len(names) != 1:
        raise ValueError(f"all samples must handle one object; got {sorted(names)}")
    object_name = motions[0].object_name
    shape = rest.shape[0].detach().double().numpy()
    for m in motions:
        if np.asarray(m.shape).shape != shape.shape or not np.allclose(m.shape, shape, atol=1e-5):
            raise ValueError("all samples must have the body shape `rest` was built for")

    # A backend may export its own joint names (SMPL-X's: service/body/smplx_backend.py).
    joints = list(getattr(body, "export_joint_names", body.joint_names))
    nj = len(joints)
    if clip_names is None:
        clip_names = [f"sample_{i}" for i in range(len(motions))]
    if len(clip_names) != len(motions) or len(set(clip_names)) != len(clip_names):
        raise ValueError(f"need {len(motions)} distinct clip names; got {list(clip_names)}")
    bind_t, bind_q = bind_local(rest)
    buf = _Buffer()

    # ---- nodes: the joint hierarchy in the bind pose ----------------------------------------
    nodes = []
    for j, name in enumerate(joints):
        children = [c for c, p in enumerate(body.parents) if p == j]
        nodes.append(G.Node(name=name, children=children or None,
                            translation=[float(v) for v in bind_t[j]],
                            rotation=[float(v) for v in bind_q[j]]))
    roots = [j for j, p in enumerate(body.parents) if p < 0]
    scene_nodes = list(roots)
    # The prop bone (node nj): bind pose at the world origin, so its mesh stays in the object frame.
    prop = nj
    prop_rest_q, prop_rest_t = inverse_pose(bind_q[roots[0]], bind_t[roots[0]])
    nodes[roots[0]].children = (nodes[roots[0]].children or []) + [prop]
    nodes.append(G.Node(name=PROP_BONE, translation=[float(v) for v in prop_rest_t],
                        rotation=[float(v) for v in prop_rest_q]))
    materials = [_material("object", OBJECT_COLOUR)] + ([_material("body", BODY_COLOUR)] if include_mesh else [])
    meshes, skins = [], []

    # ---- the skinned body ------------------------------------------------------------------
    if include_mesh:
        verts = rest.vertices[0].detach().float().numpy().astype(np.float32)
        faces = np.asarray(body.faces)
        normals = vertex_normals(verts, faces)  # on the whole mesh: smooth across UV seams
        joint_sets, weight_sets = body_influences(body)
        layout = body_uv_layout(body)
        if layout is not None:  # split at the UV seams
            ids, uvs, faces = layout
            verts, normals = verts[ids], normals[ids]
            joint_sets, weight_sets = [js[ids] for js in joint_sets], [ws[ids] for ws in weight_sets]
        attrs = {
            "POSITION": buf.add(verts, target=_ARRAY_BUFFER, minmax=True),
            "NORMAL": buf.add(normals, target=_ARRAY_BUFFER),
        }
        if layout is not None:
            attrs["TEXCOORD_0"] = buf.add(uvs, target=_ARRAY_BUFFER)
        for s, (js, ws) in enumerate(zip(joint_sets, weight_sets)):
            attrs[f"JOINTS_{s}"] = buf.add(js, target=_ARRAY_BUFFER)
            attrs[f"WEIGHTS_{s}"] = buf.add(ws, target=_ARRAY_BUFFER)
        index_type = np.uint16 if len(verts) < 65535 else np.uint32
        indices = buf.add(faces.astype(index_type).reshape(-1), target=_ELEMENT_ARRAY_BUFFER)
        meshes.append(G.Mesh(name="body", primitives=[
            G.Primitive(attributes=G.Attributes(**attrs), indices=indices, material=1)]))
        nodes.append(G.Node(name="body", mesh=0, skin=0))
        scene_nodes.append(len(nodes) - 1)
    # The skin (body joints and the prop), also without the body mesh: the object is bound to it.
    poses = rest.bone_poses[0].detach().double().numpy()
    inv = np.zeros((nj + 1, 4, 4))
    rt = poses[:, :3, :3].transpose(0, 2, 1)
    inv[:nj, :3, :3] = rt
    inv[:nj, :3, 3] = -(rt @ poses[:, :3, 3:4])[..., 0]
    inv[:nj, 3, 3] = 1.0
    inv[prop] = np.eye(4)
    ibm = buf.add(inv.transpose(0, 2, 1).reshape(nj + 1, 16).astype(np.float32))  # column-major
    skins.append(G.Skin(name=ARMATURE, joints=list(range(nj + 1)), skeleton=roots[0], inverseBindMatrices=ibm))

    # ---- the object --------------------------------------------------------------------------
    omesh = _object_mesh(object_name, object_mesh)
    over = np.asarray(omesh.vertices, dtype=np.float32)
    oface = np.asarray(omesh.faces)
    joint_type = np.uint8 if nj + 1 <= 256 else np.uint16
    rigid_joints = np.zeros((len(over), 4), joint_type)
    rigid_joints[:, 0] = prop
    rigid_weights = np.zeros((len(over), 4), np.float32)
    rigid_weights[:, 0] = 1.0
    o_attrs = {"POSITION": buf.add(over, target=_ARRAY_BUFFER, minmax=True),
               "NORMAL": buf.add(vertex_normals(over, oface), target=_ARRAY_BUFFER),
               "JOINTS_0": buf.add(rigid_joints, target=_ARRAY_BUFFER),
               "WEIGHTS_0": buf.add(rigid_weights, target=_ARRAY_BUFFER)}
    o_index = buf.add(oface.astype(np.uint16 if len(over) < 65535 else np.uint32).reshape(-1),
                      target=_ELEMENT_ARRAY_BUFFER)
    meshes.append(G.Mesh(name=object_name, primitives=[
        G.Primitive(attributes=G.Attributes(**o_attrs), indices=o_index, material=0)]))
    nodes.append(G.Node(name=f"object_{safe_name(object_name)}", mesh=len(meshes) - 1, skin=0))
    scene_nodes.append(len(nodes) - 1)

    # ---- one animation per sample ----------------------------------------------------------
    animations = []
    times: dict[tuple[int, float], int] = {}  # one time accessor per distinct (frames, fps)
    for i, m in enumerate(motions):
        key = (m.num_frames, float(m.fps))
        if key not in times:
            times[key] = buf.add((np.arange(m.num_frames) / float(m.fps)).astype(np.float32), minmax=True)
        t_in = times[key]
        rot = node_local_rotations(m, bind_q).astype(np.float32)  # (F, J, 4)
        rot_out = buf.add_many([rot[:, j] for j in range(nj)])
        root_out = buf.add(np.asarray(m.root_translation, dtype=np.float32))
        # The object's pose in the root joint's frame (the root's world transform is its
        # node-local rotation and its translation), the prop bone's local transform.
        prop_q, prop_t = relative_pose(rot[:, roots[0]], m.root_translation, m.object_rotation,
                                       m.object_translation)
        obj_t = buf.add(prop_t.astype(np.float32))
        obj_r = buf.add(quat_continuity(prop_q).astype(np.float32))
        samplers, channels = [], []

        def channel(node: int, path: str, output: int) -> None:
            samplers.append(G.AnimationSampler(input=t_in, output=output, interpolation="LINEAR"))
            channels.append(G.AnimationChannel(sampler=len(samplers) - 1,
                                               target=G.AnimationChannelTarget(node=node, path=path)))

        for j in range(nj):
            channel(j, "rotation", rot_out[j])
        channel(roots[0], "translation", root_out)
        channel(prop, "translation", obj_t)
        channel(prop, "rotation", obj_r)
        animations.append(G.Animation(name=clip_names[i], samplers=samplers, channels=channels, extras={
            "fps": float(m.fps), "num_frames": m.num_frames,
            "holding": [HOLD_NAMES[int(h)] for h in np.asarray(m.holding)], "flags": list(m.flags)}))

    blob = bytes(buf.data) + b"\0" * (-len(buf.data) % 4)
    gltf = G.GLTF2(
        asset=G.Asset(version="2.0", generator=GENERATOR),
        scene=0,
        scenes=[G.Scene(name="motion", nodes=scene_nodes, extras={"convention": dict(CONVENTION)})],
        nodes=nodes, meshes=meshes, skins=skins, materials=materials, animations=animations,
        accessors=buf.accessors, bufferViews=buf.views,
        buffers=[G.Buffer(byteLength=len(blob))],
    )
    if binary:
        gltf.set_binary_blob(blob)
        return b"".join(gltf.save_to_bytes())
    gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
    return json.dumps(json.loads(gltf.to_json()), separators=(",", ":")).encode("utf-8")
