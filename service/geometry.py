"""Point-to-mesh queries in torch, exact and differentiable, for meshes of a few hundred faces.

Used by the grasp initialiser (close fingers onto a surface), the object optimizer and the
quality measures (contact distance, penetration depth). Brute force over all faces: for ~300
query points and ~600 faces that is ~0.2 M point-triangle pairs, a millisecond or two on a CPU.
"""

from __future__ import annotations

import math

import torch


def closest_points_on_triangles(p: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """p (..., N, 3), tri (F, 3, 3) -> closest points (..., N, F, 3) (Ericson, RTCD 5.1.5)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]  # (F, 3)
    p = p[..., :, None, :]  # (..., N, 1, 3)
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    eps = 1e-12
    # Interior by default, then overwrite by the Voronoi region the point falls in.
    denom = (va + vb + vc).clamp_min(eps)
    v, w = vb / denom, vc / denom
    out = a + ab * v[..., None] + ac * w[..., None]
    t_bc = ((d4 - d3) / ((d4 - d3) + (d5 - d6)).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0))[..., None], b + (c - b) * t_bc[..., None], out)
    t_ac = (d2 / (d2 - d6).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + ac * t_ac[..., None], out)
    t_ab = (d1 / (d1 - d3).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + ab * t_ab[..., None], out)
    out = torch.where(((d6 >= 0) & (d5 <= d6))[..., None], c.expand_as(out), out)
    out = torch.where(((d3 >= 0) & (d4 <= d3))[..., None], b.expand_as(out), out)
    out = torch.where(((d1 <= 0) & (d2 <= 0))[..., None], a.expand_as(out), out)
    return out


def winding_number(p: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """Generalised winding number (Jacobson et al. 2013): ~1 inside a closed mesh, ~0 outside.
    p (..., N, 3), tri (F, 3, 3) -> (..., N)."""
    a = tri[:, 0] - p[..., :, None, :]
    b = tri[:, 1] - p[..., :, None, :]
    c = tri[:, 2] - p[..., :, None, :]
    la, lb, lc = a.norm(dim=-1), b.norm(dim=-1), c.norm(dim=-1)
    det = (a * torch.linalg.cross(b, c)).sum(-1)
    den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
    return torch.atan2(det, den).sum(-1) / (2 * math.pi)


def signed_distance(p: torch.Tensor, verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Signed distance of points to a closed mesh, negative inside. p (..., N, 3) -> (..., N)."""
    tri = verts[faces]  # (F, 3, 3)
    closest = closest_points_on_triangles(p, tri)
    dist = (closest - p[..., :, None, :]).norm(dim=-1).min(-1).values
    with torch.no_grad():
        inside = winding_number(p, tri) > 0.5
    return torch.where(inside, -dist, dist)


def closest_point(p: torch.Tensor, verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """The closest surface point of the mesh to each point: (..., N, 3)."""
    closest = closest_points_on_triangles(p, verts[faces])
    idx = (closest - p[..., :, None, :]).norm(dim=-1).argmin(-1)
    return torch.gather(closest, -2, idx[..., None, None].expand(*idx.shape, 1, 3))[..., 0, :]
