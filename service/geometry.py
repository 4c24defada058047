"""Point-to-mesh queries in torch, exact and differentiable, for meshes of a few hundred faces.

Used by the grasp initialiser (close fingers onto a surface), the object optimizer and the
quality measures (contact distance, penetration depth). Brute force over all faces: for ~300
query points and ~600 faces that is ~0.2 M point-triangle pairs, a millisecond or two on a CPU.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def closest_points_on_triangles(p: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """p (..., N, 3), tri (F, 3, 3) -> closest points (..., N, F, 3) (Ericson, RTCD 5.1.5)."""
    return _closest_pairwise(p[..., :, None, :], tri[:, 0], tri[:, 1], tri[:, 2])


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


class MeshQuery:
    """Exact signed distance to one closed mesh for many points, much faster than brute force.

    A KD-tree over face centroids (of the mesh with long triangles split) gives an upper bound
    (the distance to the nearest centroid's face); only faces whose centroid lies within that
    bound plus the largest face radius can be closer, and those are tested exactly.
    The sign comes from the face normal where the closest point lies inside a face (exact there),
    else from the winding number over the mesh as given: at an edge or a vertex the nearby faces'
    normals can point either way. A point proven farther than `max_distance` takes the side of its
    nearest node of a 4 mm lattice (computed once per node). Not differentiable; used for grasp closing
    and the checks. `signed_distance` is the reference it is tested against.
    """

    def __init__(self, verts: torch.Tensor, faces: torch.Tensor, k: int = 24, max_edge: float = 0.006,
                 node_step: float = 0.004) -> None:
        import trimesh.remesh
        from scipy.spatial import cKDTree

        # Split long triangles (midpoint subdivision keeps the surface exactly) so that the
        # centroid bound is tight.
        self.coarse_tri = verts.float()[faces]  # (F0, 3, 3) the mesh as given, for winding numbers
        self._winding = _WindingTerms(self.coarse_tri)
        self.box = torch.stack([verts.float().min(0).values, verts.float().max(0).values])  # (2, 3)
        # A lattice over the box whose nodes' inside/outside is filled in as queries reach them
        # (-1: not yet known), for the sign of points far from the surface.
        self.node_step = node_step
        self.node_reach = node_step * math.sqrt(3) / 2 + 1e-4  # farthest a point is from its nearest node
        self._nodes = ((self.box[1] - self.box[0]) / node_step).ceil().long() + 1  # (3,) nodes per axis
        self._node_side = torch.full((int(self._nodes.prod()),), -1, dtype=torch.int8)
        v, f = trimesh.remesh.subdivide_to_size(verts.double().numpy(), faces.numpy(), max_edge=max_edge)
        self.verts, self.faces = torch.as_tensor(v).float(), torch.as_tensor(f).long()
        self.tri = self.verts[self.faces]  # (F, 3, 3)
        n = torch.linalg.cross(self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0])
        self.normals = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        centroids = self.tri.mean(1)
        self.max_radius = float((self.tri - centroids[:, None]).norm(dim=-1).max())
        self.k = min(k, len(self.faces))
        self.tree = cKDTree(centroids.numpy())

    @torch.no_grad()
    def signed_distance(self, p: torch.Tensor, max_distance: float | None = None) -> torch.Tensor:
        """p (..., 3) -> (...,), negative inside. With `max_distance`, points proven farther than
        that from the surface stop early: their magnitude is only guaranteed beyond max_distance
        (the sign is always exact)."""
        shape = p.shape[:-1]
        q = p.reshape(-1, 3).float()
        # An upper bound from the face of the nearest centroid, then every face that could beat it.
        # With max_distance the nearest-centroid search is bounded: a point with no centroid within
        # max_distance + 2 r is at least max_distance + r from every face.
        bound = np.inf if max_distance is None else max_distance + 2 * self.max_radius
        _, nearest = self.tree.query(q.numpy(), k=1, distance_upper_bound=bound)
        found_np = nearest < self.tree.n
        found = torch.from_numpy(found_np)
        nearest = torch.from_numpy(np.where(found_np, nearest, 0)).long()
        dist = torch.empty(len(q))
        face = torch.zeros(len(q), dtype=torch.long)
        closest = q.clone()
        far = ~found
        if max_distance is not None:
            centroid_d = (self.tri[nearest].mean(1) - q).norm(dim=-1)
            far = far | (centroid_d - self.max_radius > max_distance)
            dist[far] = torch.where(found, centroid_d - self.max_radius,
                                    torch.tensor(max_distance + self.max_radius))[far]
        todo = torch.nonzero(~far)[:, 0]
        if len(todo):
            dist[todo], face[todo], closest[todo] = self._distance(q[todo], nearest[todo, None])
            balls = self.tree.query_ball_point(q[todo].numpy(), (dist[todo] + self.max_radius).numpy() + 1e-9)
            sizes = np.fromiter(map(len, balls), dtype=np.int64, count=len(balls))
            flat = np.concatenate(balls).astype(np.int64)
            starts = np.cumsum(sizes) - sizes
            for group in torch.split(torch.argsort(torch.from_numpy(sizes)), 256):
                g = group.numpy()
                k = int(sizes[g].max())
                # Each row its candidates, padded with a repeat of its last (does not change the minimum).
                cols = np.minimum(np.arange(k)[None], sizes[g, None] - 1)
                idx = torch.from_numpy(flat[starts[g, None] + cols])
                rows = todo[group]
                dist[rows], face[rows], closest[rows] = self._distance(q[rows], idx)
        # Inside a face the normal decides; at edges, vertices and for far points the winding number.
        by_normal = ~far & (dist > 1e-7) & _in_face_interior(closest, self.tri[face])
        inside = ((q - closest) * self.normals[face]).sum(-1) < 0
        outside_box = ((q < self.box[0]) | (q > self.box[1])).any(-1)
        inside[outside_box] = False
        need = ~by_normal & ~outside_box
        if max_distance is not None and max_distance > self.node_reach:
            # A far point is more than max_distance from the surface, its nearest lattice node less
            # than node_reach from it: both lie on the same side (the segment between them stays
            # clear of the surface), and the node's side is computed once per object.
            grid = torch.nonzero(need & far)[:, 0]
            if len(grid):
                inside[grid] = self._node_inside(q[grid])
                need[grid] = False
        rest = torch.nonzero(need)[:, 0]
        if len(rest):
            inside[rest] = torch.cat([self._winding(c) > 0.5 for c in q[rest].split(1024)])
        return torch.where(inside, -dist, dist).reshape(shape)

    def _node_inside(self, q: torch.Tensor) -> torch.Tensor:
        """Whether the lattice node nearest to each point (N, 3) of the box is inside the mesh."""
        dims = tuple(self._nodes.tolist())
        ijk = ((q - self.box[0]) / self.node_step).round().long()
        ijk = torch.minimum(ijk.clamp_min(0), self._nodes - 1)
        flat = torch.from_numpy(np.ravel_multi_index(tuple(ijk.T.numpy()), dims))
        todo = torch.unique(flat[self._node_side[flat] < 0])
        if len(todo):
            ijk_new = torch.from_numpy(np.stack(np.unravel_index(todo.numpy(), dims), 1))
            nodes = self.box[0] + self.node_step * ijk_new.float()
            self._node_side[todo] = torch.cat([self._winding(c) > 0.5 for c in nodes.split(1024)]).to(torch.int8)
        return self._node_side[flat] > 0

    def _distance(self, q: torch.Tensor, idx: torch.Tensor, chunk: int = 256):
        """Over each point's candidate faces idx (N, K): distance (N,), face (N,) and closest
        point (N, 3) of the nearest."""
        dists, faces, points = [], [], []
        for s in range(0, len(q), chunk):
            x, ids = q[s:s + chunk], idx[s:s + chunk]
            tri = self.tri[ids]  # (n, K, 3, 3)
            n, k = ids.shape
            closest = _closest_pairwise(x[:, None].expand(n, k, 3).reshape(-1, 3),
                                        *tri.reshape(-1, 3, 3).unbind(1)).reshape(n, k, 3)
            d, best = (closest - x[:, None]).norm(dim=-1).min(-1)
            rows = torch.arange(n)
            dists.append(d), faces.append(ids[rows, best]), points.append(closest[rows, best])
        return torch.cat(dists), torch.cat(faces), torch.cat(points)


class _WindingTerms:
    """`winding_number` for many points against one mesh, in float64, from per-face constants:
    with a = v0 - p, b = v1 - p, c = v2 - p, every term of the solid-angle formula is a constant
    of the face plus a dot product with p, so a batch of points costs a few (N, 3) @ (3, F)
    products instead of (N, F, 3) temporaries."""

    def __init__(self, tri: torch.Tensor) -> None:
        v = tri.double()  # (F, 3, 3)
        v0, v1, v2 = v.unbind(1)
        self.verts = torch.cat([v0, v1, v2]).T.contiguous()  # (3, 3F)
        self.sq = (v * v).sum(-1).T.contiguous()  # (3, F): |v0|^2, |v1|^2, |v2|^2
        self.dots = torch.stack([(v0 * v1).sum(-1), (v1 * v2).sum(-1), (v2 * v0).sum(-1)])  # (3, F)
        self.normal = torch.linalg.cross(v1 - v0, v2 - v0).T.contiguous()  # (3, F)
        self.volume = (v0 * torch.linalg.cross(v1, v2)).sum(-1)  # (F,) det[v0 v1 v2]

    def __call__(self, p: torch.Tensor) -> torch.Tensor:  # (N, 3) -> (N,)
        p = p.double()
        pp = (p * p).sum(-1, keepdim=True)  # (N, 1)
        pa, pb, pc = (p @ self.verts).chunk(3, 1)  # (N, F) each: p . v0, p . v1, p . v2
        la = (self.sq[0] - 2 * pa + pp).clamp_min(0).sqrt()
        lb = (self.sq[1] - 2 * pb + pp).clamp_min(0).sqrt()
        lc = (self.sq[2] - 2 * pc + pp).clamp_min(0).sqrt()
        ab = self.dots[0] - pa - pb + pp
        bc = self.dots[1] - pb - pc + pp
        ca = self.dots[2] - pc - pa + pp
        det = self.volume - p @ self.normal  # a . (b x c), affine in p
        den = la * lb * lc + ab * lc + bc * la + ca * lb
        return (torch.atan2(det, den).sum(-1) / (2 * math.pi)).float()


def _in_face_interior(p: torch.Tensor, tri: torch.Tensor, eps: float = 1e-4) -> torch.Tensor:
    """Whether points p (N, 3) on triangles tri (N, 3, 3) lie strictly inside them (barycentric)."""
    v0, v1, v2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], p - tri[:, 0]
    d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
    d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
    den = (d00 * d11 - d01 * d01).clamp_min(1e-20)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return torch.minimum(torch.minimum(v, w), 1 - v - w) > eps


def _closest_pairwise(p, a, b, c):
    """Closest points of p on triangles (a, b, c); all (..., 3) and broadcast together."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    eps = 1e-12
    denom = (va + vb + vc).clamp_min(eps)
    out = a + ab * (vb / denom)[..., None] + ac * (vc / denom)[..., None]
    t_bc = ((d4 - d3) / ((d4 - d3) + (d5 - d6)).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0))[..., None], b + (c - b) * t_bc[..., None], out)
    t_ac = (d2 / (d2 - d6).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + ac * t_ac[..., None], out)
    t_ab = (d1 / (d1 - d3).clamp_min(eps)).clamp(0, 1)
    out = torch.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + ab * t_ab[..., None], out)
    out = torch.where(((d6 >= 0) & (d5 <= d6))[..., None], c, out)
    out = torch.where(((d3 >= 0) & (d4 <= d3))[..., None], b, out)
    out = torch.where(((d1 <= 0) & (d2 <= 0))[..., None], a, out)
    return out
