"""The Mixamo skeleton: Anny's own `mixamo` rig of the same body (PyPI `anny`, rig.mixamo.json: the
52 deforming bones of Mixamo's skeleton, `mixamorig:*` names, Mixamo's hierarchy, its own skin
weights), and the motion mapped onto it from the game_engine rig the networks use.

Mapping (docs/ARCHITECTURE.md, "Coordinate frames and rotations"): both rigs skin one mesh, so a
motion is carried over by world joint orientations and positions. With W the world joint
transforms, P the rest ones and T = W P^-1 the skinning transforms (service/body/model.py), each
Mixamo bone b takes the rotation from rest of its game_engine counterpart s = MIXAMO_SOURCE[b],
    R(W_b) = G_s R(P_b),   G_s = R(T_s),
then turns (the smallest extra rotation for one child, the best fit for several) so that its
children land where the game_engine skin puts their rest positions, T_s(c) t(P_c); the Hips (the Mixamo root) is placed at
T_pelvis t(P_hips). The positions follow from the Mixamo rest offsets (rotations only below the
Hips, as Mixamo clips are), so the skinned surfaces agree to a few millimetres
(tests/test_mixamo.py measures it). The game_engine Root (a floor bone Mixamo does not have)
is dropped; the held object keeps its world pose (the prop bone is added by the exporters).

Mixamo's rest pose is a T-pose; this rig's rest is Anny's A-pose (the mesh's own), so engines
that retarget by humanoid mapping (Unity Humanoid, Unreal IK Retargeter) map it as usual, and a
Mixamo character played with these curves directly takes the same A-pose offsets.

The rig's cache is built on first use in the Anny cache directory (a few minutes once, ~50 MB).
"""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import roma
import torch

from service.body.model import BodyModel, rigid_inverse

RIG = "mixamo"
PREFIX = "mixamorig:"
_SIDES = (("Left", "l"), ("Right", "r"))
_FINGERS = (("Thumb", "thumb"), ("Index", "index"), ("Middle", "middle"), ("Ring", "ring"), ("Pinky", "pinky"))

# Mixamo bone -> the game_engine joint (service/body/skeleton.py) it takes its rotation from.
MIXAMO_SOURCE: dict[str, str] = {
    f"{PREFIX}Hips": "pelvis", f"{PREFIX}Spine": "spine_01", f"{PREFIX}Spine1": "spine_02",
    f"{PREFIX}Spine2": "spine_03", f"{PREFIX}Neck": "neck_01", f"{PREFIX}Head": "head",
    **{f"{PREFIX}{side}{mx}": f"{ge}_{s}" for side, s in _SIDES for mx, ge in (
        ("Shoulder", "clavicle"), ("Arm", "upperarm"), ("ForeArm", "lowerarm"), ("Hand", "hand"),
        ("UpLeg", "thigh"), ("Leg", "calf"), ("Foot", "foot"), ("ToeBase", "ball"))},
    **{f"{PREFIX}{side}Hand{mx}{i}": f"{ge}_{i:02d}_{s}" for side, s in _SIDES for mx, ge in _FINGERS
       for i in (1, 2, 3)},
}

_bodies: dict[tuple[str, int], BodyModel] = {}
_lock = threading.Lock()


def mixamo_body(source: BodyModel, cache_dir: Path | None = None) -> BodyModel:
    """Anny's Mixamo rig as a BodyModel in the same world as `source` (the game_engine body):
    the same rest mesh, so the rest bodies coincide (Anny re-roots each rig at its first bone;
    this shifts the Mixamo one back by the mesh's offset). Loaded once per process."""
    key = (str(cache_dir), id(source))
    with _lock:
        if key not in _bodies:
            _bodies[key] = _load(source, cache_dir)
        return _bodies[key]


def _load(source: BodyModel, cache_dir: Path | None) -> BodyModel:
    from service.body.anny_backend import load_anny_body

    if cache_dir is None:
        from service.config import get_settings

        cache_dir = get_settings().anny_cache_dir
    raw = load_anny_body(Path(cache_dir), progress=False, rig=RIG)
    missing = set(MIXAMO_SOURCE) ^ set(raw.joint_names)
    if missing or set(MIXAMO_SOURCE.values()) - set(source.joint_names):
        raise RuntimeError(f"anny's mixamo rig does not match service/body/mixamo.py: {sorted(missing)}")

    def rest_fn(shape: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        poses, verts = raw._rest_fn(shape)
        ref = source.rest(shape).vertices.to(verts)  # the same mesh at the same shape
        shift = (ref - verts).mean(1)  # (B, 3): one translation (Anny re-rooted at a different bone)
        poses = poses.clone()
        poses[..., :3, 3] += shift[:, None]
        return poses, verts + shift[:, None]

    body = BodyModel(name=raw.name, rig=RIG, joint_names=raw.joint_names, parents=raw.parents, faces=raw.faces,
                     skin_weights=raw.skin_weights, rest_fn=rest_fn, shape_params=raw.shape_params)
    body.backend_module = raw.backend_module  # the mesh's UVs (service/export/gltf.py body_uv_layout)
    return body


def _children(target: BodyModel) -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for c, p in enumerate(target.parents):
        if p >= 0:
            out.setdefault(p, []).append(c)
    return out


def _swing(v: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """The smallest rotations (..., 3, 3) turning directions v onto d (..., 3)."""
    v = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    axis = torch.cross(v, d, dim=-1)
    angle = torch.atan2(axis.norm(dim=-1, keepdim=True), (v * d).sum(-1, keepdim=True))
    return roma.rotvec_to_rotmat(axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12) * angle)


def retarget(motion, source: BodyModel, source_rest, target: BodyModel, target_rest):
    """One game_engine Motion -> the same motion on the Mixamo rig (rotations relative to the
    Mixamo rest, root_translation = the Hips' world position); the object's pose unchanged.

    Each Mixamo bone takes its counterpart's rotation from rest (the twist), then turns so that
    its children land where the game_engine skin puts their rest positions (T_s applied to
    them): the smallest turn for one child, the best fit (Kabsch) for several. The two rigs
    pivot at slightly different points (the Mixamo Spine2 sits 11 cm above spine_03, the
    shoulders 4 cm apart); without the turn those offsets add up to centimetres at the hands."""
    with torch.no_grad():
        world = source.forward_kinematics(source_rest, torch.as_tensor(np.asarray(motion.rotations))[None],
                                          torch.as_tensor(np.asarray(motion.root_translation))[None])[0]
    skin = world.double() @ rigid_inverse(source_rest.bone_poses[0].double())  # (F, Js, 4, 4) T_s = W_s P_s^-1
    src = torch.tensor([source.joint(MIXAMO_SOURCE[n]) for n in target.joint_names])
    p_t = target_rest.bone_poses[0].double()  # (Jt, 4, 4) Mixamo rest
    local = target_rest.local[0].double()  # (Jt, 4, 4)
    t_skin = skin[:, src]  # (F, Jt, 4, 4)
    g = t_skin[..., :3, :3]  # rotation from rest per Mixamo bone
    desired = (t_skin @ p_t[:, :, 3:4])[..., :3, 0]  # (F, Jt, 3) where the source skin has each joint
    children = _children(target)
    parents = target.parents
    w_rot: list[torch.Tensor | None] = [None] * len(parents)
    w_pos: list[torch.Tensor | None] = [None] * len(parents)
    for b in (j for level in target.levels for j in level):
        p = parents[b]
        pos = desired[:, b] if p < 0 else w_pos[p] + (w_rot[p] @ local[b, :3, 3:4])[..., 0]
        rot = g[:, b] @ p_t[b, :3, :3]
        kids = children.get(b, [])
        if kids:  # where the children would go with the twist alone, and where they should go
            arms = (g[:, b, None] @ (p_t[kids, :3, 3] - p_t[b, :3, 3])[None, :, :, None])[..., 0]  # (F, K, 3)
            want = desired[:, kids] - pos[:, None]
            fix = _swing(arms[:, 0], want[:, 0]) if len(kids) == 1 else roma.rigid_vectors_registration(arms, want)
            rot = fix @ rot
        w_rot[b], w_pos[b] = rot, pos
    w = torch.stack(w_rot, 1)  # (F, Jt, 3, 3)
    # Local rotations from rest: D_c = R(L_c)^T R(W_parent)^T R(W_c) (service/body/model.py).
    par = torch.stack([w[:, p] if p >= 0 else torch.eye(3, dtype=w.dtype).expand_as(w[:, 0]) for p in parents], 1)
    d = local[:, :3, :3].transpose(-1, -2) @ par.transpose(-1, -2) @ w
    q = roma.rotmat_to_unitquat(d).float().numpy()
    root = parents.index(-1)
    return replace(motion, rotations=q, root_translation=w_pos[root].float().numpy())


def to_mixamo(motions, body: BodyModel, rest, *, cache_dir: Path | None = None):
    """The samples of one request on the Mixamo rig: (motions, Mixamo body, its rest body)."""
    target = mixamo_body(body, cache_dir)
    target_rest = target.rest(rest.shape[0])
    return [retarget(m, body, rest, target, target_rest) for m in motions], target, target_rest
