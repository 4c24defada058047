"""The receiving hand of an offhand switch: its fingers opened out of the object.

At a switch the receiving hand's grasp is taken where the hand and the object are (solver.py,
`ObjectOptimizer._offhand`), and from then on the optimizer keeps those hand-object distances. The
receiving hand arrives with the free hand's relaxed fingers, and on a large object (a big cylinder,
the teapot) they lie inside it: that penetration was then kept for the rest of the motion (up to
34 mm). So before the grasp is taken, each finger of the receiving hand is opened about its flexion
axes, by the least of a few candidate angles (all three joints alike) that brings every one of its
vertices out of the object (within `tol`); the thumb is tried both ways. Exact signed distances (`service.geometry.MeshQuery`), once
per switch, all candidates in one query.
"""

from __future__ import annotations

import roma
import torch

# Radians per finger joint, tried in order: the fingers extend; the thumb, whose flexion axis runs
# across the palm, may have to turn either way to leave an object lying against it.
OPEN_ANGLES = torch.tensor([0.0, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9])
THUMB_ANGLES = torch.tensor([0.0] + [s * a for a in OPEN_ANGLES[1:].tolist() for s in (1.0, -1.0)])


def finger_of_vertex(rig, side: int) -> torch.Tensor:
    """(V,) the finger (0..4) whose joints carry most of each sparse hand vertex's skin weight, or -1
    for a vertex the palm (or forearm) carries."""
    dom = rig.weights[side].argmax(-1)
    return torch.where(dom >= rig.num_fixed, (dom - rig.num_fixed) // 3, torch.full_like(dom, -1))


def _object_frame(rig, hr, world, fingers33, pose, side: int, rows: torch.Tensor) -> torch.Tensor:
    """The receiving hand's sparse vertices (N, V, 3) in the object's frame, for candidate finger
    rotations fingers33 (N, 15, 3, 3) of the samples `rows` (N,)."""
    dt = fingers33.dtype
    fixed = world[rows][:, None, rig.fixed_idx[side]].to(dt)  # (N, 1, F, 4, 4)
    hr_n = type(hr)(**{k: v[rows] for k, v in vars(hr).items()})
    v = rig.evaluate(hr_n, fixed, fingers33[:, None], [side], jacobian=False).vertices[:, 0]
    p = pose[rows].to(dt)
    return (v - p[:, None, :3, 3]) @ p[:, :3, :3]


def open_fingers(rig, query, hr, world: torch.Tensor, fingers: torch.Tensor, pose: torch.Tensor, side: int,
                 tol: float = 1e-3) -> torch.Tensor:
    """hr: the rows' HandRest (B, 2, ...) ('hinge' axes); world (B, J, 4, 4); fingers (B, 15, 4, 4) the
    receiving hand's local finger rotations, homogeneous; pose (B, 4, 4) the object. Returns the
    fingers (B, 15, 4, 4), each finger opened just enough to leave the object. Only the fingers
    found inside it are searched (usually none: then one query of the hand as it is)."""
    b, dt = world.shape[0], fingers.dtype
    owner = finger_of_vertex(rig, side)  # (V,)
    now = _object_frame(rig, hr, world, fingers[..., :3, :3], pose, side, torch.arange(b))
    sd0 = query.signed_distance(now[:, owner >= 0].float(), max_distance=2 * tol)  # (B, V_fingers)
    own = owner[owner >= 0]
    stuck = [f for f in range(5) if bool((sd0[:, own == f] <= -tol).any())]
    if not stuck:
        return fingers
    if 0 in stuck:  # the thumb: both ways (the other fingers' extension stays at its last)
        angles = torch.zeros(len(THUMB_ANGLES), 15, dtype=dt)
        angles[:, :3] = THUMB_ANGLES.to(dt)[:, None]
        angles[:, 3:] = torch.cat([OPEN_ANGLES, OPEN_ANGLES[-1].expand(len(THUMB_ANGLES) - len(OPEN_ANGLES))]).to(dt)[:, None]
    else:
        angles = OPEN_ANGLES.to(dt)[:, None].expand(-1, 15)
    c = len(angles)  # (C, 15): candidate c's angle of each joint; candidate 0 is the hand as it is
    axes = hr.axes[:, side, :, 0]  # (B, 15, 3): the flexion axis of each joint, in its own frame
    rots = roma.rotvec_to_rotmat(-axes[:, None] * angles[None, :, :, None])  # (B, C, 15, 3, 3)
    cand = fingers[:, None, :, :3, :3] @ rots  # (B, C, 15, 3, 3)
    keep = torch.isin(owner, torch.tensor(stuck))  # only the stuck fingers' vertices are queried
    local = _object_frame(rig, hr, world, cand.reshape(b * c, 15, 3, 3), pose, side,
                          torch.arange(b).repeat_interleave(c))[:, keep]
    sd = query.signed_distance(local.float(), max_distance=2 * tol).view(b, c, -1)  # only the sign near -tol matters
    own = owner[keep]
    out = fingers.clone()
    for f in stuck:
        free = sd[:, :, own == f].amin(-1) > -tol  # (B, C)
        first = torch.where(free.any(1), free.float().argmax(1), c - 1)  # the least opening that frees it, or the most
        out[:, 3 * f:3 * f + 3, :3, :3] = cand[torch.arange(b), first][:, 3 * f:3 * f + 3]
    return out
