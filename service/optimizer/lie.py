"""Small rotation and rigid-transform helpers of the object optimizer (SO(3) / SE(3), homogeneous
4 x 4), written for few tensor operations per frame (see solver.py, "Speed")."""

from __future__ import annotations

import math

import torch


def _constants(dtype: torch.dtype) -> dict:
    """Small constant tensors of the solver, in its dtype."""
    skew4 = torch.zeros(3, 16, dtype=torch.float64)  # phi @ skew4 = the 4 x 4 [[phi]_x, 0; 0, 0], flattened
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        skew4[j, 4 * i + k], skew4[k, 4 * i + j] = 1.0, -1.0
    er = torch.zeros(16, 6, dtype=torch.float64)  # flat(inv(P) @ P_prev) @ er = [vee(R_prev^T R), R^T (T - T_prev)]
    for r, col, k, sgn in ((2, 1, 0, -0.5), (1, 2, 0, 0.5), (0, 2, 1, -0.5), (2, 0, 1, 0.5), (1, 0, 2, -0.5), (0, 1, 2, 0.5)):
        er[4 * r + col, k] = sgn
    for i in range(3):
        er[4 * i + 3, 3 + i] = -1.0
    er3 = er.view(4, 4, 6)[:3].reshape(12, 6)  # the same on the top 3 x 4 block
    return {"skew4": skew4.to(dtype), "eye4": torch.eye(4, dtype=dtype), "eye3": torch.eye(3, dtype=dtype), "er": er.to(dtype), "er3": er3.to(dtype),
            "one": torch.ones(1, 1, 1, 1, dtype=dtype)}


def rodrigues4(phi: torch.Tensor, c: dict) -> torch.Tensor:
    """Rotation vectors (..., 3) -> homogeneous rotations (..., 4, 4), in few tensor operations:
    R = I + sinc(t) K + (1/2) sinc(t/2)^2 K^2, K = [phi]_x, t = |phi| (stable at t = 0)."""
    t = torch.linalg.vector_norm(phi, dim=-1, keepdim=True).unsqueeze(-1).mul_(1.0 / math.pi)
    kx = (phi @ c["skew4"]).unflatten(-1, (4, 4))
    half = torch.sinc(t * 0.5).square_().mul_(0.5)
    return torch.addcmul(c["eye4"], torch.sinc(t), kx).addcmul_(half, kx @ kx)


def rodrigues_step(delta: torch.Tensor, wk) -> torch.Tensor:
    """The frame's step [fingers nK | omega | v] (B, nK + 6) -> the object's increment and the
    finger joints' rotations, homogeneous (B, 1 + 15n, 4, 4), by `rodrigues4`'s formula."""
    b = delta.shape[0]
    d = delta.unsqueeze(1)
    t = torch.linalg.vector_norm(torch.bmm(d, wk.ax).view(b, -1, 3), dim=-1).view(b, -1, 1, 1, 1)  # |phi| / pi
    a, h = torch.sinc(t * _HALF.to(t)).unbind(2)  # sinc(|phi|), sinc(|phi| / 2): (B, M, 1, 1) each
    kx = torch.bmm(d, wk.axs).view(-1, 4, 4)
    r = torch.addcmul(torch.baddbmm(wk.eye, d, wk.base).view(b, -1, 4, 4), a, kx.view(b, -1, 4, 4))
    return r.addcmul_(h * h, torch.bmm(kx, kx).view(b, -1, 4, 4), value=0.5)


_HALF = torch.tensor([[[1.0]], [[0.5]]], dtype=torch.float64)  # (2, 1, 1)


def _homogeneous(r: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 4, 4) [r | 0]."""
    out = _CORNER.to(r).expand(*r.shape[:-2], 4, 4).clone()
    out[..., :3, :3] = r
    return out


_VEE = torch.zeros(9, 3, dtype=torch.float64)  # A.flatten() @ _VEE = vee((A - A^T) / 2)
for _r, _c, _k, _sgn in ((2, 1, 0, 0.5), (1, 2, 0, -0.5), (0, 2, 1, 0.5), (2, 0, 1, -0.5), (1, 0, 2, 0.5), (0, 1, 2, -0.5)):
    _VEE[3 * _r + _c, _k] = _sgn
_CORNER = torch.zeros(4, 4, dtype=torch.float64)
_CORNER[3, 3] = 1.0
_BOTTOM = torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)


def _compose(r: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    return torch.cat([torch.cat([r, t[..., None]], -1), _BOTTOM.to(r).expand(*r.shape[:-2], 1, 4)], -2)


def _nearest_rotation(m: torch.Tensor) -> torch.Tensor:
    """The rotation nearest to m (..., 3, 3) (chordal L2 mean when m is a sum of rotations)."""
    u, _, vh = torch.linalg.svd(m)
    d = torch.ones_like(m[..., 0])
    d[..., 2] = torch.linalg.det(u @ vh)
    return (u * d[..., None, :]) @ vh


def _both_sides(v: torch.Tensor, side: int | None) -> torch.Tensor:
    """(B, 1, ...) of one hand -> (B, 2, ...) with zeros for the other; both hands given: as is."""
    if side is None:
        return v
    z = torch.zeros_like(v)
    return torch.cat([v, z] if side == 0 else [z, v], 1)


def _as_rotation(r: torch.Tensor) -> torch.Tensor | None:
    """None when r (..., 3, 3) are rotation matrices, else r projected onto SO(3) (a degenerate or
    non-finite one becomes the identity)."""
    err = (r.mT @ r - torch.eye(3, dtype=r.dtype)).abs().amax((-1, -2))
    det = torch.linalg.det(r)
    ok = (err < 1e-4) & (det > 0)
    if bool(ok.all()):
        return None
    r = torch.nan_to_num(r)
    good = torch.isfinite(det) & (det.abs() > 1e-6)
    r = torch.where(good[..., None, None], r, torch.eye(3, dtype=r.dtype))
    return torch.where(ok[..., None, None], r, _nearest_rotation(r))

