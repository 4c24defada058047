"""Rotation conversions, all through `roma` (quaternions are [x, y, z, w], as in glTF).

6D rotations (Zhou et al.) are the first two columns of the rotation matrix, stored row-major:
rot6d = R[..., :, :2].reshape(..., 6).
"""

from __future__ import annotations

import roma
import torch


def rot6d_to_matrix(rot6d: torch.Tensor) -> torch.Tensor:  # (..., 6) -> (..., 3, 3)
    return roma.special_gramschmidt(rot6d.reshape(*rot6d.shape[:-1], 3, 2))


def matrix_to_rot6d(matrix: torch.Tensor) -> torch.Tensor:  # (..., 3, 3) -> (..., 6)
    return matrix[..., :, :2].reshape(*matrix.shape[:-2], 6)


def quat_to_matrix(quat_xyzw: torch.Tensor) -> torch.Tensor:  # (..., 4) -> (..., 3, 3)
    return roma.unitquat_to_rotmat(roma.quat_normalize(quat_xyzw))


def matrix_to_quat(matrix: torch.Tensor) -> torch.Tensor:  # (..., 3, 3) -> (..., 4) xyzw, w >= 0
    q = roma.rotmat_to_unitquat(matrix)
    return torch.where(q[..., 3:4] < 0, -q, q)


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:  # (..., 3) -> (..., 3, 3)
    return roma.rotvec_to_rotmat(rotvec)


def matrix_to_axis_angle(matrix: torch.Tensor) -> torch.Tensor:  # (..., 3, 3) -> (..., 3)
    return roma.rotmat_to_rotvec(matrix)


def identity_6d(*shape: int, dtype=torch.float32) -> torch.Tensor:  # (*shape, 6)
    return matrix_to_rot6d(torch.eye(3, dtype=dtype).expand(*shape, 3, 3))


def slerp_quat(q0: torch.Tensor, q1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Spherical interpolation along the shortest arc; q0, q1 (..., 4), t (...,) in [0, 1]."""
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin = torch.sin(theta)
    t = t[..., None]
    small = sin < 1e-6
    w0 = torch.where(small, 1 - t, torch.sin((1 - t) * theta) / torch.where(small, 1.0, sin))
    w1 = torch.where(small, t, torch.sin(t * theta) / torch.where(small, 1.0, sin))
    return roma.quat_normalize(w0 * q0 + w1 * q1)
