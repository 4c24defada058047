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
OPEN_ANGLES = torch.linspace(0.0, 0.9, 10)
THUMB_ANGLES = torch.tensor([0.0] + [s * a for a in torch.linspace(0.1, 0.9, 9).tolist() for s in (1.0, -1.0)])


def finger_of_vertex(rig, side: int) -> torch.Tensor:
    """(V,) the finger (0..4) whose joints carry most of each sparse hand vertex's skin weight, or -1
    for a vertex the palm (or forearm) carries."""
    dom = rig.weights[side].argmax(-1)
    return torch.where(dom >= rig.num_fixed, (dom - rig.num_fixed) // 3, torch.full_like(dom, -1))


def open_fingers(rig, query, hr, world: torch.Tensor, fingers: torch.Tensor, pose: torch.Tensor, side: int,
                 tol: float = 1e-3) -> torch.Tensor:
    """hr: the rows' HandRest (B, 2, ...) ('hinge' axes); world (B, J, 4, 4); fingers (B, 15, 4, 4) the
    receiving hand's local finger rotations, homogeneous; pose (B, 4, 4) the object. Returns the
    fingers (B, 15, 4, 4), each finger opened just enough to leave the object."""
    b, dt = world.shape[0], fingers.dtype
    angles = torch.zeros(len(THUMB_ANGLES), 15, dtype=dt)  # (C, 15): candidate c's angle of each joint
    angles[:, :3] = THUMB_ANGLES.to(dt)[:, None]
    angles[:len(OPEN_ANGLES), 3:] = OPEN_ANGLES.to(dt)[:, None]
    angles[len(OPEN_ANGLES):, 3:] = OPEN_ANGLES[-1].item()
    c = len(angles)
    axes = hr.axes[:, side, :, 0]  # (B, 15, 3): the flexion axis of each joint, in its own frame
    rots = roma.rotvec_to_rotmat(-axes[:, None] * angles[None, :, :, None])  # (B, C, 15, 3, 3)
    cand = fingers[:, None, :, :3, :3] @ rots  # (B, C, 15, 3, 3)
    rows = torch.arange(b).repeat_interleave(c)
    fixed = world[rows][:, None, rig.fixed_idx[side]].to(dt)  # (B C, 1, F, 4, 4)
    hr_c = type(hr)(**{k: v[rows] for k, v in vars(hr).items()})
    v = rig.evaluate(hr_c, fixed, cand.reshape(b * c, 1, 15, 3, 3), [side], jacobian=False).vertices[:, 0]
    p = pose[rows].to(dt)
    local = (v - p[:, None, :3, 3]) @ p[:, :3, :3]  # (B C, V, 3), object frame
    sd = query.signed_distance(local.float(), max_distance=0.01).view(b, c, -1)
    owner = finger_of_vertex(rig, side)
    out = fingers.clone()
    for f in range(5):
        mine = owner == f
        if not bool(mine.any()):
            continue
        low = sd[:, :, mine].amin(-1)  # (B, C) the finger's deepest vertex per candidate
        free = low > -tol
        first = torch.where(free.any(1), free.float().argmax(1), low.argmax(1))  # the least opening that frees it
        pick = cand[torch.arange(b), first][:, 3 * f:3 * f + 3]  # (B, 3, 3, 3)
        out[:, 3 * f:3 * f + 3, :3, :3] = pick
    return out
