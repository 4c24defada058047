"""The object optimizer's energy, its hand kinematics, and the exact reference energies.

Energy per frame (Ghosh et al. 2023, sec. "Object Optimizer"), over the holding hand(s)' ~300
sparse vertices h_i and the object's vertices o_j (world), grasp-frame distances D0_ij:

    E_d = sum_i sum_j (|h_i - o_j| - D0_ij)^2                keep the grasp's inter-vertex distances
    E_c = sum_{(i,j): D0_ij < tau} |h_i - o_j|^2             keep the grasp's contact pairs closed
    E_r = |sin-angle(R_prev^T R)|^2 + |T - T_prev|^2 + sum_k theta_k^2   stay near the last frame
    E   = lambda_d E_d + lambda_c E_c + lambda_r E_r          (defaults 1, 0.005, 0.005)

(theta_k: the finger DoF moved since the last frame, radians; E_r's rotation term is the squared
sine of the angle, its Gauss-Newton residual.) Sums over the pairs, as the authors' residual vector
for `scipy.optimize.least_squares`: E_d's stiffness is then ~10^4 for the object's translation and
~10^2 for its rotation (per m, rad), so lambda_r = 0.005 keeps the object from drifting where E_d
is flat but makes it lag a rigidly moving hand by under 1e-4 of a frame's motion.

How it is made fast. In the object's frame (object vertices p_j) a hand vertex sits at
z_i = R^T (h_i - T); at the grasp it sat at y_i. E_d depends on z_i only, and to second order about y_i

    sum_j (|z_i - p_j| - |y_i - p_j|)^2 = (z_i - y_i)^T M_i (z_i - y_i) + O(|z_i - y_i|^3 / D),
    M_i = sum_j u_ij u_ij^T,  u_ij = (y_i - p_j) / |y_i - p_j|,

so the ~90,000 pair residuals collapse to one 3x3 metric per hand vertex, computed once per
grasp with a few matrix products (M_i = S0 y y^T - y S1^T - S1 y^T + S2 with S_k the 1/D^2
weighted moments of the object vertices). E_c is quadratic in z_i and collapses exactly to
n_i |z_i - c_i|^2 + const (c_i the mean of vertex i's contact partners). The solver then
runs Gauss-Newton on 3 x 300 residuals per hand instead of 90,000.
The exact pair energies below are for evaluation and the benchmark.

Hand kinematics (`HandRig`). The hand vertices depend on the fingers: forward kinematics for the
finger subtree only (from the hand joint's transform, the fingers' rest local transforms and
rotations) and skinning of the sparse vertices only, from their <= 4 influences, as a few batched
matrix products; `hand_frame_eval` gives the vertices as a linear function of the frame's forearm
and hand transforms plus their finger Jacobian, which the solver keeps between frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from service.body.model import BodyModel, RestBody
from service.body.model import rigid_inverse as _rigid_inverse
from service.body.skeleton import FINGER_JOINTS_L, FINGER_JOINTS_R, HAND_JOINT, SIDES

FINGER_NAMES_BY_SIDE = {"left": FINGER_JOINTS_L, "right": FINGER_JOINTS_R}
_SKEW = torch.zeros(3, 9, dtype=torch.float64)  # skew(v).flatten() = v @ _SKEW
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _SKEW[_j, 3 * _i + _k], _SKEW[_k, 3 * _i + _j] = 1.0, -1.0
_SKEW_CACHE: dict[torch.dtype, torch.Tensor] = {}


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) with skew(v) @ w = v x w (one matrix product)."""
    m = _SKEW_CACHE.get(v.dtype)
    if m is None:
        m = _SKEW_CACHE[v.dtype] = _SKEW.to(v.dtype)
    return (v @ m).unflatten(-1, (3, 3))


# ---------------------------------------------------------------------------------------------
# Hand kinematics restricted to the sparse hand vertices
# ---------------------------------------------------------------------------------------------


@dataclass
class HandRest:
    """Per-shape constants of both hands, (B, 2, ...), built by `HandRig.prepare`."""

    k_local: torch.Tensor  # (B, 2, 15, 4, 4) the fingers' rest local transforms L_k
    wv: torch.Tensor  # (B, 2, C, V, 4) w_ic [P_c^-1 v_i; 1] per influence c = [fixed..., fingers...]
    axes: torch.Tensor  # (B, 2, 15, A, 3) finger DoF axes, in each finger joint's own frame

    def take(self, rows: torch.Tensor) -> "HandRest":
        return HandRest(**{k: v[rows] for k, v in vars(self).items()})

    def expand(self, b: int) -> "HandRest":
        return HandRest(**{k: v.expand(b, *v.shape[1:]) for k, v in vars(self).items()})


@dataclass
class HandEval:
    """The hands at one finger pose: vertices and their first-order dependence on the finger DoF."""

    vertices: torch.Tensor  # (B, n, V, 3) world
    finger_world: torch.Tensor  # (B, n, 15, 4, 4)
    dh: torch.Tensor | None  # (B, n, 15A, V, 3) d h_i / d theta_ka (world)


class HandRig:
    """Both hands' finger subtrees and sparse vertices. Side 0 = left, 1 = right.

    Finger joints are in the `FINGER_JOINTS_L/R` order (thumb, index, middle, ring, pinky, each
    _01.._03), so level l of the chain is `[..., l::3, ...]` and `_01`'s parent is the hand joint.
    Skinning is written as a few batched matrix products over the ~17 influences (forearm, hand,
    fingers) of the sparse vertices, so that one evaluation is a handful of tensor operations.
    """

    def __init__(self, body: BodyModel, vertex_ids: dict[str, torch.Tensor], finger_dof: str = "hinge",
                 dtype: torch.dtype = torch.float64) -> None:
        if finger_dof not in ("hinge", "full"):
            raise ValueError(f"finger_dof must be 'hinge' or 'full', got {finger_dof!r}")
        self.body, self.dtype, self.finger_dof = body, dtype, finger_dof
        self.num_axes = 1 if finger_dof == "hinge" else 3
        names = body.joint_names
        try:
            self.finger_idx = torch.tensor([[names.index(n) for n in FINGER_NAMES_BY_SIDE[s]] for s in SIDES])
            self.hand_idx = [names.index(HAND_JOINT[s]) for s in SIDES]
        except ValueError as e:  # pragma: no cover - a rig without the game_engine hand names
            raise ValueError(f"the object optimizer needs the game_engine hand joints: {e}") from e
        for s in range(2):  # the chain layout the level-by-level FK relies on
            f = self.finger_idx[s].tolist()
            for i, j in enumerate(f):
                want = self.hand_idx[s] if i % 3 == 0 else f[i - 1]
                if body.parents[j] != want:
                    raise ValueError(f"finger joint {names[j]} is not a child of {names[want]}")
        self.vertex_ids = torch.stack([vertex_ids[s] for s in SIDES])  # (2, V)
        w = body.skin_weights[self.vertex_ids].to(dtype)  # (2, V, J)
        w = torch.where(w > 1e-6, w, torch.zeros_like(w))
        w = w / w.sum(-1, keepdim=True)
        # Fixed influences: every joint that is not a finger joint (forearm, hand), read from `world`.
        fixed = [sorted(set(torch.nonzero(w[s].sum(0) > 0)[:, 0].tolist()) - set(self.finger_idx[s].tolist())
                        | {self.hand_idx[s]}) for s in range(2)]
        nf = max(len(f) for f in fixed)
        fixed = [f + [self.hand_idx[s]] * (nf - len(f)) for s, f in enumerate(fixed)]  # pad (zero weight)
        self.fixed_idx = torch.tensor(fixed)  # (2, F)
        hand_slot = [fixed[s].index(self.hand_idx[s]) for s in range(2)]
        if hand_slot[0] != hand_slot[1]:  # pragma: no cover - asymmetric rig
            raise ValueError("the hand joint must sit in the same fixed slot on both sides")
        self.hand_slot, self.num_fixed = hand_slot[0], nf
        self.influence = torch.cat([self.fixed_idx, self.finger_idx], 1)  # (2, C)
        wd = torch.stack([w[s][:, self.influence[s]] for s in range(2)])  # (2, V, C)
        for s in range(2):  # padded duplicates of the hand joint carry no weight
            seen = set()
            for c, j in enumerate(self.influence[s].tolist()):
                if j in seen:
                    wd[s, :, c] = 0.0
                seen.add(j)
        self.weights = wd
        # s_ik = sum of vertex i's weights on finger joint k and its descendants (its finger, levels >= l)
        sub = torch.zeros(15, 15, dtype=dtype)
        for k in range(15):
            f, lvl = divmod(k, 3)
            sub[3 * f + lvl:3 * f + 3, k] = 1.0
        self.subtree_weight = (wd[:, :, nf:] @ sub).transpose(1, 2).contiguous()  # (2, 15, V)

    # ---- per shape ----------------------------------------------------------------------------
    def prepare(self, rest: RestBody) -> HandRest:
        dt = self.dtype
        poses = rest.bone_poses.to(dt)  # (B, J, 4, 4)
        inv = _rigid_inverse(poses)
        verts = rest.vertices.to(dt)[:, self.vertex_ids]  # (B, 2, V, 3)
        vh = torch.cat([verts, torch.ones_like(verts[..., :1])], -1)  # (B, 2, V, 4)
        inv_c = inv[:, self.influence]  # (B, 2, C, 4, 4)
        local_v = vh[:, :, None] @ inv_c.transpose(-1, -2)  # (B, 2, C, V, 4): P_c^-1 v_i
        wv = local_v * self.weights.transpose(1, 2)[None, ..., None]
        k_local = rest.local.to(dt)[:, self.finger_idx]  # (B, 2, 15, 4, 4)
        return HandRest(k_local=k_local, wv=wv.contiguous(), axes=self._axes(poses))

    def _axes(self, poses: torch.Tensor) -> torch.Tensor:
        """The DoF axes of each finger joint in its own frame: 'hinge' = the flexion axis (bone
        direction x palm normal, so a positive angle curls toward the palm); 'full' = x, y, z."""
        b = poses.shape[0]
        if self.finger_dof == "full":
            return torch.eye(3, dtype=self.dtype).expand(b, 2, 15, 3, 3).clone()
        from service.body.landmarks import hand_frame

        out = []
        for s, side in enumerate(SIDES):
            normal = hand_frame(poses, side)["normal"]  # (B, 3)
            idx = self.finger_idx[s]
            p = poses[:, idx, :3, 3].view(b, 5, 3, 3)  # (B, finger, level, 3)
            hand = poses[:, self.hand_idx[s], :3, 3][:, None, None]
            bone = torch.stack([p[:, :, 1] - p[:, :, 0], p[:, :, 2] - p[:, :, 1], p[:, :, 2] - p[:, :, 1]], 2)
            bone = torch.where(bone.norm(dim=-1, keepdim=True) > 1e-6, bone, p[:, :, :1] - hand)
            axis = torch.linalg.cross(bone, normal[:, None, None].expand_as(bone))
            axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            rot = poses[:, idx, :3, :3].view(b, 5, 3, 3, 3)
            local = (rot.transpose(-1, -2) @ axis[..., None])[..., 0]  # (B, 5, 3, 3)
            out.append(local.reshape(b, 15, 1, 3))
        return torch.stack(out, 1)

    # ---- per evaluation -----------------------------------------------------------------------
    def finger_world(self, k_local: torch.Tensor, hand_world: torch.Tensor, fingers: torch.Tensor) -> torch.Tensor:
        """k_local (B, n, 15, 4, 4), hand_world (B, n, 4, 4) (None: the hand frame), fingers
        (B, n, 15, 3, 3) or, homogeneous, (B, n, 15, 4, 4) -> (B, n, 15, 4, 4)."""
        if fingers.shape[-1] == 4:
            k = bmm(k_local, fingers)  # L_k [D_k | 0]
        else:
            k = k_local.clone()
            k[..., :3, :3] = k_local[..., :3, :3] @ fingers
        k = k.unflatten(2, (5, 3))  # (B, n, finger, level, 4, 4)
        w0 = k[:, :, :, 0] if hand_world is None else hand_world[:, :, None] @ k[:, :, :, 0]
        w1 = bmm(w0, k[:, :, :, 1])
        w2 = bmm(w1, k[:, :, :, 2])
        return torch.stack([w0, w1, w2], 3).flatten(2, 3)  # (B, n, 5, 3, 4, 4) -> (B, n, 15, 4, 4)

    def evaluate(self, hr: HandRest, fixed_world: torch.Tensor, fingers: torch.Tensor, sides: list[int],
                 jacobian: bool = True) -> HandEval:
        """fixed_world (B, n, F, 4, 4) the fixed influences' world transforms, fingers (B, n, 15, 3, 3)
        or (B, n, 15, 4, 4); sides: the hands, ascending (both, or one).
        dh: d h_i / d theta_ka = omega_ka x (sum_{c in sub(k)} w_ic W_c v_ic - s_ik p_k) for the
        perturbation D_k <- D_k exp(theta_ka [n_ka]), omega_ka = R_k n_ka its world axis, p_k the joint."""
        sel = slice(sides[0], sides[0] + 1) if len(sides) < 2 else slice(None)
        fw = self.finger_world(hr.k_local[:, sel], fixed_world[:, :, self.hand_slot], fingers)
        w_all = torch.cat([fixed_world, fw], 2)[..., :3, :]  # (B, n, C, 3, 4)
        g = hr.wv[:, sel] @ w_all.transpose(-1, -2)  # (B, n, C, V, 3): w_ic W_c v_ic
        h = g.sum(2)
        if not jacobian:
            return HandEval(h, fw, None)
        b, n = g.shape[:2]
        gf = g[:, :, self.num_fixed:].unflatten(2, (5, 3))  # (B, n, 5, 3, V, 3)
        m2 = gf[:, :, :, 2]
        m1 = gf[:, :, :, 1] + m2
        m0 = gf[:, :, :, 0] + m1
        m = torch.stack([m0, m1, m2], 3).flatten(2, 3)  # (B, n, 15, V, 3): subtree sums
        a = m - self.subtree_weight[sel][None, ..., None] * fw[:, :, :, None, :3, 3]
        omega = (fw[:, :, :, None, :3, :3] @ hr.axes[:, sel, :, :, :, None])[..., 0]  # (B, n, 15, A, 3)
        na = omega.shape[3]
        sk = skew(omega).flatten(2, 3)  # (B, n, 15A, 3, 3)
        if na > 1:
            a = a.repeat_interleave(na, dim=2)
        dh = a @ sk.transpose(-1, -2)  # (B, n, 15A, V, 3): omega x a
        return HandEval(h, fw, dh)


    def hand_frame_eval(self, hr: HandRest, fingers: torch.Tensor, sel) -> tuple[torch.Tensor, torch.Tensor]:
        """The hands' vertices as a linear function of the fixed joints' world transforms, and their
        finger Jacobian in the hand joint's frame, at fingers (B, n, 15, 4, 4) (hands `sel`).

        Returns qh (B, n, V, 4F) and dh (B, n, 15A, V, 3) with, for any frame,
            h = qh @ stack_c(W_c[:3, :]^T)   (the fixed joints' transforms, hand joint included)
            d h / d theta = dh @ R_hand^T."""
        fw = self.finger_world(hr.k_local[:, sel], None, fingers)  # finger transforms in the hand frame
        wv = hr.wv[:, sel]  # (B, n, C, V, 4)
        nf = self.num_fixed
        g = bmm(wv[:, :, nf:], fw.transpose(-1, -2))  # (B, n, 15, V, 4), homogeneous
        parts = [wv[:, :, c] for c in range(nf)]
        parts[self.hand_slot] = parts[self.hand_slot] + g.sum(2)
        qh = torch.stack(parts, 3).flatten(3)  # (B, n, V, 4F)
        gf = g[..., :3].unflatten(2, (5, 3))  # (B, n, 5, 3, V, 3)
        m2 = gf[:, :, :, 2]
        m1 = gf[:, :, :, 1] + m2
        m0 = gf[:, :, :, 0] + m1
        m = torch.stack([m0, m1, m2], 3).flatten(2, 3)  # (B, n, 15, V, 3): subtree sums
        a = m - self.subtree_weight[sel][None, ..., None] * fw[:, :, :, None, :3, 3]
        omega = bmm(hr.axes[:, sel], fw[..., :3, :3].mT)  # (B, n, 15, A, 3): the DoF's axes in the hand frame
        na = omega.shape[3]
        sk = skew(omega).flatten(2, 3)  # (B, n, 15A, 3, 3)
        if na > 1:
            a = a.repeat_interleave(na, dim=2)
        return qh, bmm(a, sk.transpose(-1, -2))

    @staticmethod
    def stack_fixed(fixed_world: torch.Tensor) -> torch.Tensor:
        """(B, n, F, 4, 4) -> (B, n, 4F, 3), the right factor of `hand_frame_eval`'s qh."""
        return fixed_world[..., :3, :].transpose(-1, -2).flatten(2, 3)


def bmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a (..., m, k) @ b (..., k, p) with equal leading dims, through torch.bmm (on a CPU,
    torch.matmul on operands of 3+ dimensions costs ~20 us more per call)."""
    lead = a.shape[:-2]
    out = torch.bmm(a.reshape(-1, *a.shape[-2:]), b.reshape(-1, *b.shape[-2:]))
    return out.view(*lead, *out.shape[-2:])


# ---------------------------------------------------------------------------------------------
# The grasp model: per-vertex metrics and targets, taken at the grasp (or at an offhand switch)
# ---------------------------------------------------------------------------------------------


@dataclass
class GraspModel:
    """Quadratic model of lambda_d E_d + lambda_c E_c for a set of hands, (B, n, V, ...)."""

    y: torch.Tensor  # (B, n, V, 3) grasp position of each hand vertex in the object frame
    metric_d: torch.Tensor  # (B, n, V, 3, 3) M_i (E_d's metric, unweighted)
    contact_n: torch.Tensor  # (B, n, V) number of contact partners of vertex i (D0 < tau)
    contact_c: torch.Tensor  # (B, n, V, 3) their mean position (object frame)
    contact_k: torch.Tensor  # (B, n) the constant of E_c: sum_i (sum_j |p_j|^2 - n_i |c_i|^2)
    whiten: torch.Tensor  # (B, n, V, 3, 3) W, W^T W = lambda_d M_i + lambda_c n_i I (upper Cholesky factor)
    # (B, n, 4, 7, 3, V): C_3 + sum_j z_j C_j = [W [z]_x | -W | W (z - m)]^T, m the vertex's optimum:
    # the object-pose rows of the (transposed) whitened Jacobian and the whitened residual, in three
    # products over the vertices (innermost, contiguous).
    whiten_obj: torch.Tensor
    min_distance: torch.Tensor  # (B, n) the closest hand-object vertex pair at the grasp (m)
    num_contacts: torch.Tensor  # (B, n) contact pairs at the grasp

    def take(self, rows) -> "GraspModel":
        return GraspModel(**{k: v[rows] for k, v in vars(self).items()})

    @staticmethod
    def zeros(b: int, n: int, v: int, dtype: torch.dtype) -> "GraspModel":
        z = lambda *s: torch.zeros(b, n, *s, dtype=dtype)  # noqa: E731
        return GraspModel(y=z(v, 3), metric_d=z(v, 3, 3), contact_n=z(v), contact_c=z(v, 3), contact_k=z(),
                          whiten=z(v, 3, 3), whiten_obj=z(4, 7, 3, v), min_distance=z(), num_contacts=z())


def _cst_map() -> torch.Tensor:
    """The constant linear map [vec(W), u] (12) -> the (4, 3, 7) object-column constants of
    `GraspModel.whiten_obj`: C_j = [W [e_j]_x | 0 | W e_j] (j < 3), C_3 = [0 | -W | -u]."""
    eye = torch.eye(3, dtype=torch.float64)
    out = torch.zeros(12, 4, 3, 7, dtype=torch.float64)
    for e in range(12):
        v = torch.zeros(12, dtype=torch.float64)
        v[e] = 1.0
        w, u = v[:9].view(3, 3), v[9:]
        for j in range(3):
            out[e, j, :, :3] = w @ skew(eye[j])
            out[e, j, :, 6] = w[:, j]
        out[e, 3, :, 3:6] = -w
        out[e, 3, :, 6] = -u
    return out.flatten(1)


_CST_MAP = _cst_map()  # (12, 4 * 3 * 7), columns (j, row, col)
_CST_MAP_T = _CST_MAP.view(12, 4, 3, 7).permute(1, 3, 2, 0).reshape(4 * 7 * 3, 12).contiguous()  # rows (j, col, row)


def object_moments(obj: torch.Tensor) -> dict:
    """The object's constants for `grasp_model` (float32): its vertices, their squared norms, and
    the right factors [1, p, p p^T] and [1, p, |p|^2] of the pair moments."""
    o32 = torch.as_tensor(obj).float()
    one = torch.ones(len(o32), 1)
    oo = (o32 * o32).sum(-1)
    pp = (o32[:, :, None] * o32[:, None, :]).reshape(-1, 9)
    return {"o_t": o32.T.contiguous(), "oo": oo, "w_factor": torch.cat([one, o32, pp], 1),
            "c_factor": torch.cat([one, o32, oo[:, None]], 1)}


def grasp_model(y: torch.Tensor, obj: torch.Tensor, *, tau: float, lambda_d: float, lambda_c: float,
                min_pair_distance: float = 1e-3, moments: dict | None = None) -> GraspModel:
    """y (B, n, V, 3) hand vertices in the object frame at the grasp; obj (Vo, 3) object vertices
    (or `moments`, `object_moments(obj)`, precomputed). The ~V x Vo pair work is a few matrix
    products (float32; the moments are then float64); the per-vertex 3 x 3 work is closed form."""
    dt = y.dtype
    om = moments if moments is not None else object_moments(obj)
    y32 = y.float()
    d2 = torch.addmm((y32 * y32).sum(-1).reshape(-1, 1) + om["oo"], y32.reshape(-1, 3), om["o_t"], alpha=-2.0)
    d2 = d2.clamp_min_(0.0).view(*y.shape[:-1], -1)  # (B, n, V, Vo) squared pair distances
    w = d2.clamp_min(min_pair_distance ** 2).reciprocal_()
    mask = torch.sign(tau * tau - d2).clamp_min_(0.0)  # 1 for the contact pairs (D0 < tau), else 0
    moments = torch.cat([w @ om["w_factor"], mask @ om["c_factor"]], -1).to(dt)
    num_contacts = moments[..., 13].sum(-1)
    s0, s1, s2 = moments[..., 0], moments[..., 1:4], moments[..., 4:13].unflatten(-1, (3, 3))
    n, sum_p, sum_p2 = moments[..., 13], moments[..., 14:17], moments[..., 17]
    ys1 = y[..., :, None] * s1[..., None, :]
    metric_d = s0[..., None, None] * (y[..., :, None] * y[..., None, :]) - ys1 - ys1.mT + s2  # symmetric
    c = sum_p / n.clamp_min(1.0)[..., None]
    k = (sum_p2 - n * (c * c).sum(-1)).sum(-1)
    metric = lambda_d * metric_d + (lambda_c * n + 1e-9 * s0.clamp_min(1.0))[..., None, None] * torch.eye(3, dtype=dt)
    rhs = lambda_d * (metric_d @ y[..., None]) + lambda_c * sum_p[..., None]
    chol = torch.linalg.cholesky_ex(metric)[0]  # M = L L^T; W = L^T; W m = L^-1 rhs
    u = torch.linalg.solve_triangular(chol, rhs, upper=False)
    whiten = chol.mT
    packed = torch.cat([whiten.flatten(-2), u[..., 0]], -1)  # (B, n, V, 12)
    cst = (_CST_MAP_T.to(dt) @ packed.mT).unflatten(-2, (4, 7, 3))  # (B, n, 4, 7, 3, V)
    return GraspModel(y=y, metric_d=metric_d, contact_n=n, contact_c=c, contact_k=k, whiten=whiten,
                      whiten_obj=cst, min_distance=d2.amin((-1, -2)).sqrt().to(dt), num_contacts=num_contacts)


# ---------------------------------------------------------------------------------------------
# Exact energies (evaluation, benchmark, tests): all pairs
# ---------------------------------------------------------------------------------------------


def pair_distances(hand: torch.Tensor, obj: torch.Tensor) -> torch.Tensor:
    """hand (..., V, 3), obj (..., Vo, 3) -> |h_i - o_j| (..., V, Vo)."""
    return torch.cdist(hand.double(), obj.double())


def distance_energy(hand: torch.Tensor, obj: torch.Tensor, d0: torch.Tensor) -> torch.Tensor:
    """Exact E_d = sum_ij (|h_i - o_j| - D0_ij)^2, (...)."""
    return ((pair_distances(hand, obj) - d0.double()) ** 2).sum((-1, -2))
