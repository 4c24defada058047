"""The offhand switch (`switch_hand`: hysteresis, the grasp re-taken on the receiving hand) and the
receiving hand's fingers opened out of the object.

At a switch (`switch_hand`, called by `ObjectOptimizer.step`) the receiving hand's grasp is taken
where the hand and the object are, and from then on the optimizer keeps those hand-object distances. The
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

from service.optimizer.energy import GraspModel, _rigid_inverse
from service.optimizer.state import HandLin, OptimizerState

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
        depth = sd[:, :, own == f].amin(-1)  # (B, C) the finger's deepest vertex (clamped at -2 tol)
        free = depth > -tol
        # the least opening that frees it; failing that, the candidate least deep (the first of
        # equals: the hand as it is), never the widest blindly (it can turn the finger further in)
        first = torch.where(free.any(1), free.float().argmax(1), depth.argmax(1))
        out[:, 3 * f:3 * f + 3, :3, :3] = cand[torch.arange(b), first][:, 3 * f:3 * f + 3]
    return out


def switch_hand(opt, state: OptimizerState, world: torch.Tensor, prob: torch.Tensor, flags: list[list[str]]) -> None:
    """Hysteresis on the contact probabilities; a due switch re-takes the grasp on the receiving
    hand from `world` (the previous frame's joints) at the object's current (previous-frame) pose."""
    p_ok = torch.isfinite(prob).all(1)
    if not bool(p_ok.all()):
        for i in torch.nonzero(~p_ok)[:, 0].tolist():
            flags[i].append("nan_input")
        prob = torch.nan_to_num(prob, nan=0.0)
    giver = state.holding
    single = giver.sum(1) == 1
    p_recv = torch.where(giver, 0.0, prob).sum(1)
    # The receiving hand's probability alone: the data hands over with both hands on the object for
    # two keyframes and the holder letting go after; waiting for the holder's probability to fall
    # too switched 3-4 keyframes late for a model that learned that overlap, the receiving hand gone.
    state.gave = state.gave & (prob > opt.switch_high)  # a hand that let go may take the object again
    recv_gave = torch.where(giver, False, state.gave).any(1)
    cond = single & p_ok & (p_recv > opt.switch_high) & ~recv_gave
    state.counter = torch.where(cond, state.counter + 1, torch.zeros_like(state.counter))
    due = state.counter >= opt.switch_frames
    if not bool(due.any()):
        return
    world = torch.as_tensor(world).to(opt.dtype)
    finite = torch.isfinite(world.flatten(1)).all(1)
    due = due & finite
    if not bool(due.any()):
        return
    for recv in (0, 1):
        rows = due & ~giver[:, recv]
        if not bool(rows.any()):
            continue
        idx = torch.nonzero(rows)[:, 0]
        sel = slice(recv, recv + 1)
        gm, qh, dh = opt._take_grasp(state.hand_rest.take(idx), world[idx], state.fingers[idx, sel],
                                      state.object_pose[idx], sel)
        near = gm.min_distance[:, 0] <= opt.far_distance
        for j, i in enumerate(idx.tolist()):
            if not bool(near[j]):
                flags[i].append("switch_deferred_far")
        if not bool(near.any()):
            continue
        take, rows_t = idx[near], torch.zeros_like(rows)
        rows_t[take] = True
        query = opt._mesh_query()
        if query is not None:  # its relaxed fingers opened out of the object first (handover.py)
            hr_t = state.hand_rest.take(take)
            opened = open_fingers(opt.rig, query, hr_t, world[take], state.fingers[take, recv],
                                  state.object_pose[take], recv)
            state.fingers[take, recv] = opened
            gm, qh, dh = opt._take_grasp(hr_t, world[take], opened[:, None], state.object_pose[take], sel)
            near = torch.ones(len(take), dtype=torch.bool)
        # the receiving hand's grasp, taken where the object is now
        grasp = GraspModel(**{f: v.clone() for f, v in vars(state.grasp).items()})
        for f, v in vars(gm).items():
            getattr(grasp, f)[take, recv] = v[near, 0]
        state.grasp = grasp
        hand_w = world[take, opt.rig.hand_idx[recv]]
        attach = _rigid_inverse(hand_w) @ state.object_pose[take]
        state.attach = state.attach.clone()
        state.attach[take, recv] = attach
        state.finger_offset = state.finger_offset.clone()
        state.finger_offset[take, recv] = 0.0
        lin = state.lin
        state.lin = lin = HandLin(**{f: v.clone() for f, v in vars(lin).items()})
        lin.qh[take, recv], lin.dh[take, recv], lin.theta[take, recv] = qh[near, 0], dh[near, 0], 0.0
        lin.x[take, recv] = attach[:, :3, :3]
        lin.jf[take, recv] = opt._whiten_fingers(dh[near], gm.whiten[near], attach[:, None, :3, :3])[:, 0]
        new_hold = torch.zeros_like(state.holding)
        new_hold[:, recv] = True
        state.gave = torch.where(rows_t[:, None], state.holding, state.gave)  # the holder just gave it
        state.holding = torch.where(rows_t[:, None], new_hold, state.holding)
        state.counter = torch.where(rows_t, torch.zeros_like(state.counter), state.counter)
        state.drift = [0.0, 0.0]
        state.version += 1
        for i in take.tolist():
            flags[i].append(f"switched_hand@{state.frame}")
        opt._grasp_flags(state, rows_t)
    state.refresh()
