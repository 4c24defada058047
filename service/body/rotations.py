"""Rotation conversions, all through `roma` (quaternions are [x, y, z, w], as in glTF).

6D rotations (Zhou et al.) are the first two columns of the rotation matrix, stored row-major:
rot6d = R[..., :, :2].reshape(..., 6).
The `_np` functions at the end are the same conversions on numpy arrays (the runtime's fast path).
"""

from __future__ import annotations

import numpy as np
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
    """Spherical interpolation along the shortest arc; q0, q1 (..., 4), t (...,) in [0, 1], one t per
    pair (roma.unitquat_slerp takes one set of steps for the whole batch): q0 * exp(t log(q0^-1 q1))."""
    q1 = torch.where((q0 * q1).sum(-1, keepdim=True) < 0, -q1, q1)
    rel = roma.unitquat_to_rotvec(roma.quat_product(roma.quat_conjugation(q0), q1))
    return roma.quat_normalize(roma.quat_product(q0, roma.rotvec_to_unitquat(t[..., None] * rel)))


# ---- numpy fast path -------------------------------------------------------------------------------
# The runtime's per-frame loop and the resampler work on numpy arrays; a round trip through torch for
# each small array costs more than the arithmetic (service/runtime/). Same conventions as above.


def rot6d_to_matrix_np(x: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 3, 3) float32, Gram-Schmidt on the two columns (as rot6d_to_matrix)."""
    m = x.reshape(*x.shape[:-1], 3, 2).astype(np.float64)
    a = m[..., 0] / np.maximum(np.linalg.norm(m[..., 0], axis=-1, keepdims=True), 1e-12)
    b = m[..., 1] - (a * m[..., 1]).sum(-1, keepdims=True) * a
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    c = a[..., [1, 2, 0]] * b[..., [2, 0, 1]] - a[..., [2, 0, 1]] * b[..., [1, 2, 0]]  # a x b (np.cross is slow)
    return np.stack([a, b, c], -1).astype(np.float32)


def matrix_to_rot6d_np(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 6) float32, contiguous."""
    return np.ascontiguousarray(r[..., :, :2].reshape(*r.shape[:-2], 6), dtype=np.float32)


def matrix_to_quat_np(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) float32 unit quaternions [x, y, z, w], w >= 0."""
    r = np.asarray(r, dtype=np.float64)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    # Shepperd's method: the largest of the four squared components picks the branch.
    sq = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], -1)
    k = np.argmax(sq, -1)
    s = np.sqrt(np.maximum(np.take_along_axis(sq, k[..., None], -1)[..., 0], 1e-12)) * 2  # 4 |q_k|
    x = np.stack([0.25 * s, (r[..., 0, 1] + r[..., 1, 0]) / s, (r[..., 0, 2] + r[..., 2, 0]) / s,
                  (r[..., 2, 1] - r[..., 1, 2]) / s], -1)
    y = np.stack([(r[..., 0, 1] + r[..., 1, 0]) / s, 0.25 * s, (r[..., 1, 2] + r[..., 2, 1]) / s,
                  (r[..., 0, 2] - r[..., 2, 0]) / s], -1)
    z = np.stack([(r[..., 0, 2] + r[..., 2, 0]) / s, (r[..., 1, 2] + r[..., 2, 1]) / s, 0.25 * s,
                  (r[..., 1, 0] - r[..., 0, 1]) / s], -1)
    w = np.stack([(r[..., 2, 1] - r[..., 1, 2]) / s, (r[..., 0, 2] - r[..., 2, 0]) / s,
                  (r[..., 1, 0] - r[..., 0, 1]) / s, 0.25 * s], -1)
    q = np.choose(k[..., None], [x, y, z, w])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q).astype(np.float32)


def slerp_np(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shortest-arc spherical interpolation of unit quaternions [x, y, z, w]: q0, q1 (..., 4),
    t (...,) in [0, 1] -> (..., 4) float64, unit length. The served motions' interpolation
    (service/runtime/interpolate.py, stream.py, chain.py). It agrees with slerp_quat to ~1e-7 but
    not bit for bit (about half the float32 results differ in the last bit), so it stays: the
    served bytes are this arithmetic's."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)
