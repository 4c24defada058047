"""The per-frame Gauss-Newton solve of the object optimizer (steps 1 and 2 of solver.py's module
docstring): the closed-form start, the refinement, the finger bounds and the state update in place.
Module-level functions of an `ObjectOptimizer` (`opt`), which calls them from `step`."""

from __future__ import annotations

import math

import torch

from service.optimizer.energy import GraspModel, _rigid_inverse
from service.optimizer.energy import bmm as _bmm
from service.optimizer.lie import _VEE, _compose, _nearest_rotation, rodrigues4, rodrigues_step
from service.optimizer.state import OptimizerState, _Work


def solve_frame(opt, state: OptimizerState, wk: _Work, g: torch.Tensor, hold: torch.Tensor):
    """One frame for the samples holding with `wk`'s hands. Returns iterations, the lazy
    energies, and None, or (rows with non-finite input, rows whose solve failed); in the first
    case nothing was written to the state."""
    dt, w, c = opt.dtype, opt.weights, opt._c
    b, n, sel = g.shape[0], wk.n, wk.sel
    lin, gm = state.lin, state.grasp
    # (multi-axis slicing x[:, a:b] costs ~3x narrow/select/x[..., a:b] in torch's indexing: avoided here)
    wstack, hand_w = g.split(wk.splits, 1)
    wstack = wstack.view(b, n, -1, 4)  # (B, n, 4F, 4): the fixed joints' W^T, stacked
    hand_w = hand_w.view(b, n, 4, 4)
    pose_prev = state.object_pose
    # 1. closed-form start: rigid attachment to the holding hand(s) as at the end of the last frame
    # (torch.matmul on 3+-D operands costs ~20 us more than torch.bmm on a CPU: bmm in the hot path)
    if n == 1:
        pose0 = torch.bmm(hand_w.view(b, 4, 4), wk.attach.reshape(b, 4, 4))
    else:
        cand = _bmm(hand_w, wk.attach)  # (B, n, 4, 4)
        if wk.mask is None:  # both hands hold: the mean of the two attachments
            m = cand.mean(1)
        else:  # the holding hand's, or the mean
            wts = hold[:, sel].to(dt)
            m = (wts[..., None, None] * cand).sum(1) / wts.sum(1).clamp_min(1.0)[:, None, None]
        r_m = m[..., :3, :3]
        for _ in range(3):  # Newton-Schulz: the nearest rotation to a mean of two close rotations
            r_m = 0.5 * r_m @ (3.0 * opt._c["eye3"] - r_m.mT @ r_m)
        pose0 = _compose(r_m, m[..., :3, 3])
    if wk.mask is not None:
        pose0 = torch.where(hold[:, sel].any(1)[:, None, None], pose0, pose_prev)
    # the linearised hands and the finger Jacobian stay fresh (see the module docstring)
    x_now = None
    if n == 2 or wk.mask is not None:
        x_now = hand_w[..., :3, :3].mT @ pose0[..., :3, :3].unsqueeze(1)
        orth = (pose0[..., :3, :3].mT @ pose0[..., :3, :3] - opt._c["eye3"]).abs().amax()
        dr = torch.stack([(wk.offset - wk.theta_lin).abs().amax(), (x_now - wk.x_lin).abs().amax(), orth])
        dr = torch.nan_to_num(dr, nan=0.0).tolist()
        state.drift = dr[:2]
        if dr[2] > 1e-9 and n == 2:  # the hands disagree a lot: project exactly
            pose0 = _compose(_nearest_rotation(m[..., :3, :3]), m[..., :3, 3])
            if wk.mask is not None:
                pose0 = torch.where(hold[:, sel].any(1)[:, None, None], pose0, pose_prev)
            x_now = hand_w[..., :3, :3].mT @ pose0[..., :3, :3].unsqueeze(1)
    if state.drift[0] > opt.relinearise_angle or state.drift[1] > opt.rejacobian_angle:
        if x_now is None:
            x_now = wk.attach[..., :3, :3]
        opt._refresh_lin(state, wk, x_now, relinearise=state.drift[0] > opt.relinearise_angle)
    # 2. Gauss-Newton; z: the hand vertices in the object's frame (homogeneous), g_obj: E_r's
    # gradient (object frame), from inv(pose) @ pose_prev = [R^T R_prev | -R^T (T - T_prev)]
    nv, k = wk.qh.shape[-1], wk.dh_flat.shape[2]
    z, g_obj = to_object_frame(opt, pose0, wstack, wk, pose_prev, b, n, nv)
    z_first = z
    c0, c1, c2, c3 = wk.c
    nk, big, lam_r = n * k, 6 + n * k, w.lambda_r
    theta, step_acc, iterations, turned, mx = None, None, 0, 0.0, [0.0]
    for it in range(opt.iterations):
        iterations += 1
        z0, z1, z2 = z.unbind(1)  # R^T (h - T), (B, 1, n, 1, V) each
        torch.addcmul(c3, c0, z0, out=wk.jac_obj).addcmul_(c1, z1).addcmul_(c2, z2)  # [W[z]x | -W | W(z - m)]
        jac = wk.jac.view(b, nk + 7, -1)
        hf = torch.bmm(jac, jac.mT)  # the joint system [J^T J | J^T r; r^T J | r^T r]
        wk.gr_obj.copy_(g_obj)  # E_r's gradient: [fingers moved this frame | object since last frame]
        if theta is not None:
            wk.gr_fingers.copy_(theta.view(b, nk))
            wk.gr_dirty = True
        elif wk.gr_dirty:
            wk.gr_fingers.zero_()
            wk.gr_dirty = False
        grad = torch.add(hf[..., :big, big], wk.gr, alpha=lam_r)
        chol = torch.linalg.cholesky_ex(hf[..., :big, :big] + wk.lam_eye)[0]
        delta = torch.linalg.solve_triangular(  # [fingers | omega | v] = -H^-1 grad, H = L L^T
            chol.mT, torch.linalg.solve_triangular(chol, grad.unsqueeze(-1), upper=False), upper=True).squeeze(-1).neg_()
        if it == 0:
            e_pred = hf[..., big, big] + (grad * delta).sum(1)  # the Gauss-Newton model after the step
            mx = torch.cat([delta.abs().amax(0), e_pred]).tolist()  # one synchronisation
            e_list = mx[-b:]
        else:
            mx = delta.abs().amax(0).tolist()
        d_th = delta[..., :nk].view(b, n, k)
        theta = d_th if theta is None else theta + d_th
        rot_step = max(mx[nk:nk + 3])
        turned += rot_step
        if it + 1 == opt.iterations or rot_step < opt.tolerance or not math.isfinite(sum(mx)):
            break
        # the rotation is the one nonlinearity left (translation and fingers enter linearly)
        inc = rodrigues4(delta[..., nk:nk + 3], c)
        inc[:, :3, 3] = delta[..., nk + 3:]
        step_acc = inc if step_acc is None else step_acc @ inc
        pose_it = pose0 @ step_acc
        off = hand_w[..., :3, :3] @ (theta.unsqueeze(2) @ wk.dh_flat).view(b, n, 3, nv)  # fingers, world
        z, g_obj = to_object_frame(opt, pose_it, wstack, wk, pose_prev, b, n, nv, off)
    if not math.isfinite(sum(mx)):
        bad_in = (~torch.isfinite(g).all(1)).nonzero()[:, 0].tolist()
        if bad_in:
            return iterations, None, (bad_in, [])
    # 3. finger bounds; the last object increment and the fingers, in one exponential
    clamped = False
    bound = opt.max_finger_step
    if bound is not None and (iterations > 1 or max(mx[:nk], default=0.0) > bound):
        theta, clamped = theta.clamp(-bound, bound), True
    bound = opt.max_finger_offset
    if bound is not None and state.offset_max + (opt.max_finger_step or math.inf) > bound:
        theta, clamped = (wk.offset + theta).clamp(-bound, bound) - wk.offset, True
    if theta is not d_th or clamped:  # the finger part of the step changed: rebuild it
        delta = torch.cat([theta.flatten(1), delta[..., nk:]], 1)
    rots = rodrigues_step(delta, wk)  # (B, 1 + 15n, 4, 4): [object increment, finger joints]
    inc = rots.select(1, 0)
    step_acc = inc if step_acc is None else torch.bmm(step_acc, inc)
    d = torch.bmm(wk.fingers.reshape(-1, 4, 4), rots.narrow(1, 1, 15 * n).reshape(-1, 4, 4)).view(b, n, 15, 4, 4)
    pose = torch.bmm(pose0, step_acc)
    if n == 1:
        attach = torch.bmm(wk.attach.reshape(b, 4, 4), step_acc).view(b, 1, 4, 4)
    else:
        attach = _rigid_inverse(hand_w) @ pose.unsqueeze(1)
    fallback = []
    if not math.isfinite(sum(mx)):  # a failed solve: the closed-form start
        bad = ~torch.isfinite(torch.cat([step_acc.flatten(1), theta.flatten(1)], 1)).all(1)
        fallback = torch.nonzero(bad)[:, 0].tolist()
        pose = torch.where(bad[:, None, None], pose0, pose)
        d = torch.where(bad[:, None, None, None, None], wk.fingers, d)
        theta = torch.where(bad[:, None, None], 0.0, theta)
        attach = torch.where(bad[:, None, None, None], _rigid_inverse(hand_w) @ pose0[:, None], attach)
        e_list = [0.0 if x else e for x, e in zip(bad.tolist(), torch.nan_to_num(e_pred).tolist())]
    if wk.mask is not None:
        h_sel = hold[:, sel]
        pose = torch.where(h_sel.any(1)[:, None, None], pose, pose_prev)
        d = torch.where(h_sel[..., None, None, None], d, wk.fingers)
        attach = torch.where(h_sel[..., None, None], attach, wk.attach)
        theta = theta * h_sel[..., None]
    if n == 2:  # a two-handed hold keeps the grasp's attachments (see `_two_hand_start`)
        both = None if wk.mask is None else hold[:, sel].all(1)
        attach = wk.attach if both is None else torch.where(both[:, None, None, None], wk.attach, attach)
    # the state, in place (the previous frame's results are copies)
    state.object_pose = pose
    wk.fingers.copy_(d)
    wk.attach.copy_(attach)
    wk.offset.add_(theta)
    wk.qh_hand.add_(torch.bmm(theta.reshape(b * n, 1, k), wk.dh_flat.reshape(b * n, k, -1)).view(b, n, 3, nv))
    # bounds on how far the linearisation has drifted (the single-hand path reads them instead of
    # measuring; two hands measure every frame), and on the finger offsets (python floats)
    step = opt.max_finger_step or math.inf
    if n == 1 and wk.mask is None:
        dd = state.dof_drift
        if len(dd) != nk:
            dd = state.dof_drift = [0.0] * nk
        moved = 0.0
        for i in range(nk):
            dd[i] += min(step, mx[i] * iterations)
            moved = max(moved, dd[i])
        state.drift = [moved, state.drift[1] + turned]
    state.offset_max += min(step, max(mx[:nk], default=0.0) * iterations)
    # grasp strain, from the Gauss-Newton model's energy (no extra evaluation)
    counts = [n] * b if wk.mask is None else hold[:, sel].sum(1).tolist()
    limit = w.lambda_d * opt.strain_rms ** 2 * nv * opt.object_vertices.shape[0]
    state.strained = [i for i, (e, cnt) in enumerate(zip(e_list, counts)) if cnt and e > limit * cnt]
    mask, dh_flat = wk.mask, wk.dh_flat

    def energies():  # the hands at the new fingers, in the new object frame, from the first z
        x = hand_w[..., :3, :3].mT @ pose0[:, None, :3, :3]  # the object's rotation in the hand frame
        off = x.mT @ (theta.unsqueeze(2) @ dh_flat).view(b, n, 3, -1)
        z0 = z_first[:, :, 0, :, 0].transpose(1, 2)  # (B, n, 3, V)
        zz = step_acc[:, None, :3, :3].mT @ (z0 + off - step_acc[:, None, :3, 3:4])
        zz = zz.mT  # (B, n, V, 3)
        return frame_energies(opt, gm, sel, zz, pose, pose_prev[:, :3, :3], pose_prev[:, :3, 3], theta, mask)

    return iterations, energies, (None if not fallback else ([], fallback))

def to_object_frame(opt, pose, wstack, wk, pose_prev, b, n, nv, off=None):
    """The hand vertices in the object's frame, z = R^T (h - T) (B, 3, 1, n, 1, V), with h from the
    frame's joints (plus `off`, (B, n, 3, V) world, if given), and E_r's gradient in the object
    frame (B, 6) = [vee(R_prev^T R), R^T (T - T_prev)], without a 4 x 4 inverse."""
    rt = pose[..., :3, :3].mT
    u = torch.bmm(rt, pose[..., :3, 3:]).neg_()  # -R^T T
    w = wstack.mT  # (B, n, 4, 4F): rows of [W_c[:3, :] ...] and the homogeneous row
    if n == 1 and off is None:
        w = w.reshape(b, 4, -1)
        m3 = torch.baddbmm(torch.bmm(u, w[:, 3:]), rt, w[:, :3])  # the top of inv(pose) @ W^T
        z = torch.bmm(m3, wk.qh.reshape(b, -1, nv)).view(b, 3, 1, 1, 1, nv)
    else:
        h = _bmm(w[..., :3, :].contiguous(), wk.qh)  # world, (B, n, 3, V)
        if off is not None:
            h = h + off
        z = (rt.unsqueeze(1) @ h + u.unsqueeze(1)).transpose(1, 2).reshape(b, 3, 1, n, 1, nv)
    a = torch.bmm(rt, pose_prev[..., :3, :])  # [R^T R_prev | R^T T_prev]
    a[..., 3:].add_(u)  # ... + [0 | -R^T T]
    return z, a.view(b, 12) @ opt._c["er3"]

def frame_energies(opt, gm: GraspModel, sel, zz, pose, r_prev, t_prev, theta, mask):
    """zz (B, n, V, 3): the hand vertices in the object's frame."""
    w = opt.weights
    rr, tt = pose[:, :3, :3], pose[:, :3, 3]
    e_d, e_c = _grasp_energies(gm, sel, zz, mask)
    rot = (r_prev.mT @ rr).flatten(1) @ _VEE.to(rr)
    e_r = (rot * rot).sum(-1) + ((tt - t_prev) ** 2).sum(-1) + (theta ** 2).flatten(1).sum(1)
    return {"E_d": e_d, "E_c": e_c, "E_r": e_r, "E": w.lambda_d * e_d + w.lambda_c * e_c + w.lambda_r * e_r}


def _grasp_energies(gm: GraspModel, sel, z: torch.Tensor, wts: torch.Tensor | None):
    """E_d (second-order model) and E_c (exact) summed over the holding hands, z (B, n, V, 3)."""
    dz = z - gm.y[:, sel]
    e_d = ((gm.metric_d[:, sel] * dz[..., None, :]).sum(-1) * dz).sum((-1, -2))  # (B, n)
    dc = z - gm.contact_c[:, sel]
    e_c = (gm.contact_n[:, sel] * (dc * dc).sum(-1)).sum(-1) + gm.contact_k[:, sel]
    if wts is not None:
        e_d, e_c = e_d * wts, e_c * wts
    return e_d.sum(1), e_c.sum(1)

