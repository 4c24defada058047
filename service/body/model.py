"""The body model every part of the project uses: rest body per shape, forward kinematics, skinning.

Backend-agnostic (Anny by default, SMPL-X when configured); all tensors in the public frame
(+Y up, facing +Z, metres), float32, differentiable in torch, batched over leading dims.

Pose convention: each joint's local rotation D_c is relative to its rest (bind) orientation, in
the joint's own frame; identity everywhere gives the rest pose (Anny: an A-pose). World transforms:
    W_root = [R_root D_root | root_translation]
    W_c    = W_parent @ L_c @ [D_c | 0],   L_c = P_parent^-1 P_c  (rest local transform)
and skinning uses T_c = W_c P_c^-1, P being the rest world transforms with the root at the origin.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from service.body.rotations import quat_to_matrix, rot6d_to_matrix

SINGLE_REST_CACHE = 64  # single-shape rest bodies kept whole (a server sees few shapes)


@dataclass
class RestBody:
    """One batch of body shapes at rest, root at the origin (feet on the floor at y = 0)."""

    shape: torch.Tensor  # (B, S)
    bone_poses: torch.Tensor  # (B, J, 4, 4) rest world transforms P
    local: torch.Tensor  # (B, J, 4, 4) rest transform of each joint in its parent, L = P_p^-1 P
    vertices: torch.Tensor  # (B, V, 3) rest vertices


def _rest_local(poses: torch.Tensor, parents: tuple[int, ...]) -> torch.Tensor:
    parent_idx = torch.tensor([max(p, 0) for p in parents])
    parent = poses[:, parent_idx]
    local = rigid_inverse(parent) @ poses
    local[:, 0] = poses[:, 0]
    return local


def rigid_inverse(t: torch.Tensor) -> torch.Tensor:  # (..., 4, 4)
    r = t[..., :3, :3].transpose(-1, -2)
    out = torch.zeros_like(t)
    out[..., :3, :3] = r
    out[..., :3, 3] = -(r @ t[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def kinematic_levels(parents: tuple[int, ...]) -> list[list[int]]:
    """Joints grouped by depth: each level's parents all lie in earlier levels."""
    depth = [0] * len(parents)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    return [[j for j in range(len(parents)) if depth[j] == d] for d in range(max(depth) + 1)]


class BodyModel:
    """A rigged, skinned body. Construct through `service.body.load_body_model()`."""

    def __init__(
        self,
        *,
        name: str,
        rig: str,
        joint_names: tuple[str, ...],
        parents: tuple[int, ...],
        faces: np.ndarray,  # (F, 3) int
        skin_weights: torch.Tensor,  # (V, J) dense linear-blend weights, rows sum to 1
        rest_fn: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
        shape_params: dict[str, list[float]],
    ) -> None:
        self.name, self.rig = name, rig
        self.joint_names, self.parents = tuple(joint_names), tuple(parents)
        self.faces = faces
        self.skin_weights = skin_weights.float()
        self._rest_fn = rest_fn  # (B, S) shape -> (B, J, 4, 4) rest poses, (B, V, 3) rest vertices
        self.shape_params = shape_params
        self.levels = kinematic_levels(self.parents)
        self._parent_idx = [torch.tensor([self.parents[j] for j in lvl]) for lvl in self.levels[1:]]
        self._level_idx = [torch.tensor(lvl) for lvl in self.levels[1:]]
        # Joints are computed level by level and concatenated in this order.
        order = [j for lvl in self.levels for j in lvl]
        self._inverse_order = torch.argsort(torch.tensor(order))
        self._parent_pos = [self._inverse_order[p] for p in self._parent_idx]
        self._single_rests: OrderedDict[tuple[float, ...], RestBody] = OrderedDict()
        self._rest_lock = threading.Lock()

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_vertices(self) -> int:
        return self.skin_weights.shape[0]

    def joint(self, name: str) -> int:
        return self.joint_names.index(name)

    # ---- rest body -------------------------------------------------------------------------
    def rest(self, shape: torch.Tensor) -> RestBody:
        """shape (S,) or (B, S) -> the rest body (cached per distinct shape, no grad). A single
        shape's whole RestBody is kept too (by its exact values; callers treat it as read-only):
        assembling one costs ~0.3 ms, a fifth of a stream's first frame."""
        shape = shape.reshape(-1, shape.shape[-1]).float()
        if shape.shape[0] == 1:
            key = tuple(shape[0].tolist())
            with self._rest_lock:
                hit = self._single_rests.get(key)
                if hit is not None:
                    self._single_rests.move_to_end(key)
                    return hit
        parts = [self._rest_one(tuple(round(float(v), 6) for v in s)) for s in shape]
        poses = torch.stack([p for p, _ in parts])
        verts = torch.stack([v for _, v in parts])
        local = _rest_local(poses, self.parents)
        rest = RestBody(shape=shape, bone_poses=poses, local=local, vertices=verts)
        if shape.shape[0] == 1:
            with self._rest_lock:
                self._single_rests[key] = rest
                while len(self._single_rests) > SINGLE_REST_CACHE:
                    self._single_rests.popitem(last=False)
        return rest

    @lru_cache(maxsize=64)
    def _rest_one(self, shape: tuple[float, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            poses, verts = self._rest_fn(torch.tensor([shape], dtype=torch.float64))
        return poses[0].float(), verts[0].float()

    # ---- kinematics ------------------------------------------------------------------------
    def forward_kinematics(
        self, rest: RestBody, rotations: torch.Tensor, root_translation: torch.Tensor
    ) -> torch.Tensor:
        """Local rotations -> world joint transforms.

        rest: B shapes (or 1, broadcast); rotations (B, ..., J, 3, 3) matrices, or (..., J, 6) 6D,
        or (..., J, 4) quaternions xyzw; root_translation (B, ..., 3) the Root joint's world
        position. Returns (B, ..., J, 4, 4).
        """
        rot = as_matrix(rotations)
        lead = rot.shape[:-3]
        local = rest.local  # (B, J, 4, 4)
        local = local.reshape(local.shape[:1] + (1,) * (len(lead) - 1) + local.shape[1:])
        # K_c = L_c @ [D_c | 0]: rotation L_R D, translation L_t
        k_rot = local[..., :3, :3] @ rot
        k_t = local[..., :3, 3].expand(*lead, -1, -1) if len(lead) else local[..., :3, 3]
        rot_so_far = k_rot[..., :1, :, :]  # the root: [R_root D_root | root_translation]
        t_so_far = root_translation[..., None, :].to(rot).expand(*rot_so_far.shape[:-2], 3)
        for lvl_idx, par_pos in zip(self._level_idx, self._parent_pos):
            p_rot, p_t = rot_so_far[..., par_pos, :, :], t_so_far[..., par_pos, :]
            c_rot = p_rot @ k_rot[..., lvl_idx, :, :]
            c_t = (p_rot @ k_t[..., lvl_idx, :, None])[..., 0] + p_t
            rot_so_far = torch.cat([rot_so_far, c_rot], -3)
            t_so_far = torch.cat([t_so_far, c_t], -2)
        rot_w = rot_so_far[..., self._inverse_order, :, :]
        t_w = t_so_far[..., self._inverse_order, :]
        top = torch.cat([rot_w, t_w[..., None]], -1)
        bottom = torch.zeros(*top.shape[:-2], 1, 4, dtype=top.dtype)
        bottom[..., 0, 3] = 1.0
        return torch.cat([top, bottom], -2)

    def chain_closure(self, joints) -> list[int]:
        """The joints and all their ancestors, parents first."""
        out: set[int] = set()
        for j in joints:
            while j >= 0 and j not in out:
                out.add(j)
                j = self.parents[j]
        return sorted(out)

    def forward_kinematics_chain(self, rest: RestBody, rotations: np.ndarray, root_translation: np.ndarray,
                                 chain: list[int]) -> np.ndarray:
        """World transforms of a few joints for a small batch, in numpy: the per-frame path of the
        runtime, which needs only the arms (on tiny arrays numpy's per-call cost is a fraction of
        torch's). rest: one shape; rotations (B, J, 3, 3) local; root_translation (B, 3); chain:
        from `chain_closure` (parents first). Returns (B, J, 4, 4) float32: the chain's joints as
        `forward_kinematics` gives them, every other joint the identity."""
        local = rest.local[0].numpy()  # (J, 4, 4)
        b = rotations.shape[0]
        out = np.broadcast_to(np.eye(4, dtype=np.float32), (b, self.num_joints, 4, 4)).copy()
        root, levels, joints = self._chain_levels(tuple(chain))
        # K_c = L_c @ [D_c | 0] for the whole chain at once, then one product per depth.
        k = np.zeros((b, len(joints), 4, 4), np.float32)
        k[..., :3, :3] = rotations[:, joints]
        k[..., 3, 3] = 1.0
        k = local[joints] @ k  # (B, C, 4, 4)
        out[:, joints] = k
        out[:, root, :3, 3] = root_translation
        for lvl, par, pos in levels:  # one product per depth, not per joint
            out[:, lvl] = out[:, par] @ k[:, pos]
        return out

    @lru_cache(maxsize=32)
    def _chain_levels(self, chain: tuple[int, ...]) -> tuple[int, list[tuple[np.ndarray, ...]], np.ndarray]:
        """A chain (parents first, one root) -> its root, per depth below it (joints, their parents,
        their positions in the sorted chain), and the sorted chain."""
        depth = {}
        for j in chain:
            p = self.parents[j]
            depth[j] = 0 if p < 0 else depth[p] + 1
        (root,) = [j for j in chain if depth[j] == 0]
        levels = []
        for d in range(1, max(depth.values()) + 1):
            lvl = np.array([j for j in chain if depth[j] == d])
            levels.append((lvl, np.array([self.parents[j] for j in lvl])))
        joints = np.array(sorted(chain))
        return root, [(lvl, par, joints.searchsorted(lvl)) for lvl, par in levels], joints

    def skinning_transforms(self, rest: RestBody, world: torch.Tensor) -> torch.Tensor:
        """T_c = W_c P_c^-1: (B, ..., J, 4, 4)."""
        inv = rigid_inverse(rest.bone_poses)
        inv = inv.reshape(inv.shape[:1] + (1,) * (world.dim() - 4) + inv.shape[1:])
        return world @ inv

    def skin(
        self, rest: RestBody, world: torch.Tensor, vertex_ids: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Linear blend skinning: world (B, ..., J, 4, 4) -> vertices (B, ..., V', 3)."""
        t = self.skinning_transforms(rest, world)[..., :3, :]  # (B, ..., J, 3, 4)
        w = self.skin_weights if vertex_ids is None else self.skin_weights[vertex_ids]
        v = rest.vertices if vertex_ids is None else rest.vertices[:, vertex_ids]
        v = v.reshape(v.shape[:1] + (1,) * (world.dim() - 4) + v.shape[1:])
        # One GEMM per batch element: (V', J) @ (J, 12) blended transforms.
        blend = (w @ t.reshape(*t.shape[:-3], t.shape[-3], 12)).reshape(*t.shape[:-3], w.shape[0], 3, 4)
        return (blend[..., :3] @ v[..., None])[..., 0] + blend[..., 3]

    def joint_positions(self, world: torch.Tensor) -> torch.Tensor:  # (..., J, 3)
        return world[..., :3, 3]


def as_matrix(rotations: torch.Tensor) -> torch.Tensor:
    """Rotation matrices from (..., 3, 3), 6D (..., 6) or quaternion xyzw (..., 4) input."""
    if rotations.shape[-2:] == (3, 3):
        return rotations.float()
    if rotations.shape[-1] == 6:
        return rot6d_to_matrix(rotations.float())
    if rotations.shape[-1] == 4:
        return quat_to_matrix(rotations.float())
    raise ValueError(f"rotations must end in (3, 3), 6 or 4; got {tuple(rotations.shape)}")
