"""The object optimizer: per generated frame, the object's 6-DoF pose and the holding hands' fingers.

Per frame and sample (batched over B):
1. Closed-form start: the object rigidly attached to each holding hand's frame as it was at the
   end of the previous frame (at the grasp on the first step). With the fingers unchanged and a
   rigid hand this is the exact minimiser of E_d. Two hands: the chordal mean of the two
   attachments (rotation projected onto SO(3)) and the mean translation.
2. Refinement by Gauss-Newton on the energy of `energy.py` (3 x ~300 whitened residuals per hand;
   analytic Jacobians for the object's rotation and translation and the finger DoF), a fixed small
   iteration budget (`iterations`) and an early stop once the rotation step is below `tolerance`:
   translation and fingers enter the model linearly, the rotation is the one nonlinearity, and the
   step after one of size w would be ~2 w^2. Typically one iteration. The finger update is bounded
   per frame and in total (`max_finger_step`, `max_finger_offset`, radians from the grasp), so that
   a strained grasp cannot contort the hand.
3. Offhand: hysteresis on the model's per-hand contact probability. When the other hand's
   probability is above `switch_high` and the holder's below `switch_low` for `switch_frames`
   frames in a row, the grasp moves to the receiving hand: its distances and contact pairs are
   re-taken from the last frame (both hands still on the object, the object where it was), and the
   frame is solved with the receiving hand, so the object's path stays continuous.

Speed. A typical frame is ~50 small tensor operations (and ~35 views), so its cost is their dispatch,
not arithmetic. What makes that possible:
- Hand vertices are linear in the frame's fixed joint transforms (forearm, hand): h = W^T qh, with
  qh holding the finger subtree in the hand's frame. qh and the fingers' hand-frame Jacobian are
  re-taken (finger FK + skinning) only when a finger DoF has moved more than `relinearise_angle`
  since they were last taken; in between, vertices follow the fingers to first order (an error of
  ~|lever| * angle^2 / 2: under 0.25 mm at the default 0.08 rad for a fingertip 7 cm from its
  knuckle, and nothing for a hand whose fingers stay put).
- The whitened finger Jacobian is kept while the object's orientation in the hand frame stays
  within `rejacobian_angle` of where it was formed (a Jacobian off by that much only slows the
  convergence a little; the residuals are always evaluated exactly).
- Everything a frame reads is a view prepared once per holding configuration (`_Work`); the one
  synchronisation per Gauss-Newton iteration carries the early-stop test, the finger bounds and the
  strain flag.

Flags (per sample, per frame): `nan_input` (non-finite input; the sample keeps its last pose and
fingers), `no_contact_pairs` and `hand_far_from_object` (a degenerate grasp: the object still
follows the hand by its distances), `grasp_strained` (the hands cannot keep the grasp distances,
RMS above `strain_rms`), `not_held`, `switched_hand@k` (k = the frame index since `start`),
`switch_deferred_far` (the receiving hand is not within `far_distance` of the object yet),
`solver_fallback` (a non-finite solve; the closed-form start is used).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import torch

from service.body.landmarks import Landmarks
from service.body.model import BodyModel, RestBody
from service.optimizer.energy import GraspModel, HandRest, HandRig, _rigid_inverse, grasp_model, object_moments
from service.optimizer.energy import bmm as _bmm
from service.optimizer.handover import open_fingers

SIDES = ("left", "right")
# A two-handed hold keeps each wrist within this share of its arm's length (shoulder to elbow to
# wrist) from the shoulder: the arm IK (service/ik.py) reaches 0.995 of it.
REACH_SHARE = 0.98


@dataclass(frozen=True)
class Weights:
    lambda_d: float = 1.0
    lambda_c: float = 0.005
    lambda_r: float = 0.005


@dataclass
class HandLin:
    """Per hand (B, 2, ...): the linearised hands (see the module docstring)."""

    # Vertex-innermost layouts (V last), so that the per-vertex products run over contiguous memory.
    qh: torch.Tensor  # (B, 2, 4F, V): h^T = stack_c(W_c[:3, :]^T)^T @ qh, at the current fingers (first order)
    dh: torch.Tensor  # (B, 2, K, 3, V) d h / d theta in the hand joint's frame, at `theta`
    theta: torch.Tensor  # (B, 2, K) the finger offset where qh, dh were taken
    jf: torch.Tensor  # (B, 2, K, 3, V) whitened object-frame finger Jacobian W X^T dh
    x: torch.Tensor  # (B, 2, 3, 3) the object's rotation in the hand frame (X) where jf was formed

    @staticmethod
    def zeros(b: int, v: int, f: int, k: int, dtype: torch.dtype) -> "HandLin":
        z = lambda *s: torch.zeros(b, 2, *s, dtype=dtype)  # noqa: E731
        return HandLin(qh=z(4 * f, v), dh=z(k, 3, v), theta=z(k), jf=z(k, 3, v), x=z(3, 3))


@dataclass
class OptimizerState:
    """Everything the optimizer carries from frame to frame (internal dtype, batched over B)."""

    frame: int
    hand_rest: HandRest
    object_pose: torch.Tensor  # (B, 4, 4)
    fingers: torch.Tensor  # (B, 2, 15, 4, 4) local finger rotations (left, right), homogeneous
    finger_offset: torch.Tensor  # (B, 2, K) finger DoF moved since the grasp (radians)
    holding: torch.Tensor  # (B, 2) bool
    attach: torch.Tensor  # (B, 2, 4, 4) the object's pose in each hand joint's frame, last frame
    grasp: GraspModel  # (B, 2, ...) per hand; valid where `holding`
    lin: HandLin  # (B, 2, ...) per hand; valid where `holding`
    counter: torch.Tensor  # (B,) consecutive frames the offhand switch condition held
    persistent: list[set[str]] = field(default_factory=list)  # conditions repeated every frame
    sides: tuple[int, ...] = ()  # hands held by some sample
    uniform: bool = True  # every sample holds with exactly `sides`
    drift: list = field(default_factory=lambda: [0.0, 0.0])  # bounds on the linearisation's drift
    work: object = None  # the solver's views for the current configuration (`_Work`)
    prev_world: torch.Tensor | None = None  # the last frame's joint transforms (the offhand switch reads them)
    offset_max: float = 0.0  # a bound on |finger_offset| (python float)
    held: list = field(default_factory=list)  # per sample: holds with some hand
    dof_drift: list = field(default_factory=list)  # per finger DoF: a bound on its motion since linearised
    strained: list = field(default_factory=list)  # samples whose grasp was strained this frame
    version: int = 0  # bumped whenever a state tensor is replaced (the views in `work` go stale)
    shape_key: tuple = ()  # the body shape (the optimizer's caches are keyed by it)
    fingers33: torch.Tensor | None = None  # the rotation blocks of `fingers` (a view; `fingers` is updated in place)
    reach: torch.Tensor | None = None  # (B, 2) each arm's reach, shoulder to wrist (m): `_keep_in_reach`

    def refresh(self) -> None:
        h = self.holding.tolist()
        self.held = [any(r) for r in h]
        self.sides = tuple(s for s in (0, 1) if any(r[s] for r in h))
        self.uniform = all(r == h[0] for r in h) and all(h[0][s] for s in self.sides)


@dataclass
class FrameResult:
    object_pose: torch.Tensor  # (B, 4, 4) float32, world
    fingers: torch.Tensor  # (B, 30, 3, 3) float32, local rotations in FINGER_JOINTS order
    holding: torch.Tensor  # (B, 2) bool [left, right], after any switch made this frame
    flags: list[list[str]]
    energies: Mapping[str, torch.Tensor]  # E_d, E_c, E_r (unweighted), E (weighted): (B,) float64, lazy
    iterations: int = 0  # Gauss-Newton iterations this frame


class _LazyEnergies(Mapping):
    """A frame's energies, computed on first access (the solver itself does not need them)."""

    def __init__(self, fn, b: int) -> None:
        self._fn, self._b, self._v = fn, b, None

    def _values(self) -> dict:
        if self._v is None:
            v = self._fn() if self._fn is not None else {
                k: torch.zeros(self._b, dtype=torch.float64) for k in ("E_d", "E_c", "E_r", "E")}
            self._v = {k: torch.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0) for k, x in v.items()}
        return self._v

    def __getitem__(self, k):
        return self._values()[k]

    def __iter__(self):
        return iter(("E_d", "E_c", "E_r", "E"))

    def __len__(self) -> int:
        return 4


@dataclass
class _Work:
    """Views into an `OptimizerState` and constants for one holding configuration, so that a frame
    does no indexing work. Rebuilt whenever the state's tensors are replaced or the holding changes."""

    key: tuple
    sel: slice
    n: int
    gather: torch.Tensor  # (n*4F*4 + n*16,) flat indices into world.reshape(B, J*16)
    safe: torch.Tensor  # the gathered values of identity transforms (replaces non-finite input)
    splits: list  # [4F * 4 * n, 16 * n]: the gathered values split into the stack and the hand transforms
    fingers: torch.Tensor  # views into the state ...
    attach: torch.Tensor
    offset: torch.Tensor
    qh: torch.Tensor
    qh_hand: torch.Tensor  # the hand-frame position columns of qh
    dh_flat: torch.Tensor  # (B, n, K, 3V)
    # The joint system's Jacobian, transposed, (B, nK + 7, n, 3, V): rows [fingers of hand 0 | of hand 1
    # | object 6 | residual], columns the hands' whitened residuals (a hand's finger rows are zero on
    # the other hand's columns), so that J J^T is the whole Gauss-Newton system.
    jac: torch.Tensor
    jac_obj: torch.Tensor  # the view of its object-pose and residual rows (the finger rows are filled in)
    c: tuple  # the four (B, 7, n, 3, V) whitened constants of the object rows (masked if not uniform)
    ax: torch.Tensor  # (B, nK + 6, 3M) step -> the rotation vectors of [object, finger joints...] / pi
    axs: torch.Tensor  # ... -> their skew matrices, 4 x 4, flattened (B, nK + 6, 16M)
    base: torch.Tensor  # ... -> the object's translation step in its 4 x 4 (B, nK + 6, 16M), plus `eye`
    eye: torch.Tensor
    lam_eye: torch.Tensor
    mask: torch.Tensor | None  # (B, n) float, None when every sample holds with every hand in `sel`
    sides: list
    hold: torch.Tensor | None
    theta_lin: torch.Tensor  # views of the linearisation's finger offsets and object rotations (in place)
    x_lin: torch.Tensor
    gr: torch.Tensor  # (B, nK + 6) E_r's gradient, and views of its finger and object parts
    gr_fingers: torch.Tensor
    gr_obj: torch.Tensor
    gr_dirty: bool = False  # the finger part holds a previous iteration's value


class ObjectOptimizer:
    """Fits the object into the synthesised hands, one frame at a time.

    body, landmarks: the body model and its landmarks (`hand_vertices_sparse`, ~300 per hand).
    object_vertices (Vo, 3), object frame; object_faces (F, 3) (kept for the quality measures).
    weights: lambda_d, lambda_c, lambda_r (`Weights` or a dict); tau: contact threshold on the
    grasp-frame vertex distances (m); iterations: the Gauss-Newton budget per frame; tolerance:
    early stop once the rotation step is below it (rad; the rest of the problem is linear, and the
    next step would be ~2 tolerance^2);
    finger_dof: 'hinge' (one flexion angle per finger joint, 15 per hand) or 'full' (3 per joint);
    two_hand_fingers: also fit the fingers of a two-handed hold. Off by default: the runtime's
    two-hand grip re-solves both arms so that each hand keeps its grasp on the fitted object, where
    the grasp's own fingers fit; fingers fitted to the networks' disagreeing hands instead curl into
    the object frame after frame (by up to `max_finger_offset`); two_hand_reach: keep a two-handed
    hold's grasps within both arms' reach (`_keep_in_reach`).
    """

    def __init__(self, body: BodyModel, landmarks: Landmarks, object_vertices, object_faces=None, *,
                 weights: Weights | dict | None = None, tau: float = 0.02, iterations: int = 3,
                 tolerance: float = 2e-2, finger_dof: str = "hinge", max_finger_step: float | None = 0.05,
                 max_finger_offset: float | None = 0.5, relinearise_angle: float = 0.08,
                 rejacobian_angle: float = 0.05, far_distance: float = 0.05, strain_rms: float = 0.005,
                 switch_high: float = 0.6, switch_low: float = 0.4, switch_frames: int = 2,
                 two_hand_fingers: bool = False, two_hand_reach: bool = True,
                 dtype: torch.dtype = torch.float64) -> None:
        self.dtype = dtype
        self.two_hand_fingers, self.two_hand_reach = bool(two_hand_fingers), bool(two_hand_reach)
        self.weights = weights if isinstance(weights, Weights) else Weights(**(weights or {}))
        self.tau, self.iterations, self.tolerance = tau, max(1, int(iterations)), tolerance
        self.max_finger_step, self.max_finger_offset = max_finger_step, max_finger_offset
        self.relinearise_angle, self.rejacobian_angle = relinearise_angle, rejacobian_angle
        self.far_distance, self.strain_rms = far_distance, strain_rms
        self.switch_high, self.switch_low, self.switch_frames = switch_high, switch_low, switch_frames
        self.body = body
        self.rig = HandRig(body, landmarks.hand_vertices_sparse, finger_dof=finger_dof, dtype=dtype)
        self.object_vertices = torch.as_tensor(object_vertices).to(dtype)
        if self.object_vertices.ndim != 2 or self.object_vertices.shape[1] != 3 or len(self.object_vertices) == 0 \
                or not bool(torch.isfinite(self.object_vertices).all()):
            raise ValueError(f"object_vertices must be a finite (N, 3) array, got {tuple(self.object_vertices.shape)}")
        self._moments = object_moments(self.object_vertices)
        self.object_faces = None if object_faces is None else torch.as_tensor(object_faces).long()
        names = body.joint_names
        self._arms = [[names.index(f"{j}_{s}") for j in ("upperarm", "lowerarm", "hand")] for s in "lr"]
        self._needed = torch.unique(torch.cat([self.rig.fixed_idx.flatten(), torch.tensor([a[0] for a in self._arms])]))
        self._rest_cache: dict[tuple, HandRest] = {}
        self._static_cache: dict[tuple, dict] = {}
        self._c = _constants(dtype)
        self._query = None  # the object's MeshQuery, for the offhand handover (`_mesh_query`)

    @property
    def num_axes(self) -> int:
        return self.rig.num_axes

    @property
    def num_finger_dof(self) -> int:
        return 15 * self.rig.num_axes

    # ---- helpers ------------------------------------------------------------------------------
    def _expand_rest(self, rest: RestBody, b: int) -> tuple[HandRest, tuple]:
        """The hands' per-shape constants (cached per distinct shape, like `BodyModel.rest`), and the key."""
        key = tuple(round(v, 6) for v in rest.shape.flatten().tolist()) + (rest.shape.shape[0],)
        hr = self._rest_cache.get(key)
        if hr is None:
            hr = self.rig.prepare(rest)
            if len(self._rest_cache) >= 16:
                self._rest_cache.pop(next(iter(self._rest_cache)))
            self._rest_cache[key] = hr
        if hr.wv.shape[0] == b:
            return hr, key
        if hr.wv.shape[0] != 1:
            raise ValueError(f"rest has {hr.wv.shape[0]} shapes for a batch of {b}")
        return hr.expand(b), key

    def _take_grasp(self, hr: HandRest, world: torch.Tensor, fingers: torch.Tensor, pose: torch.Tensor, sel):
        """Grasp model and linearised hands for hands `sel` at the current pose.
        world (B', J, 4, 4), fingers (B', n, 15, 4, 4), pose (B', 4, 4)."""
        qh, dh = self.rig.hand_frame_eval(hr, fingers, sel)
        fixed = world[:, self.rig.fixed_idx[sel]]
        h = qh @ self.rig.stack_fixed(fixed)  # (B', n, V, 3)
        y = (h - pose[:, None, None, :3, 3]) @ pose[:, None, :3, :3]  # R^T (h - T), row vectors
        w = self.weights
        gm = grasp_model(y, self.object_vertices, tau=self.tau, lambda_d=w.lambda_d, lambda_c=w.lambda_c,
                         moments=self._moments)
        return gm, qh.mT.contiguous(), dh.transpose(-1, -2).contiguous()

    @staticmethod
    def _whiten_fingers(dh: torch.Tensor, wh: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """W X^T dh: dh (B, n, K, 3, V) hand frame, wh (B, n, V, 3, 3), x (B, n, 3, 3) -> (B, n, K, 3, V)."""
        d = x.mT.unsqueeze(2) @ dh  # X^T dh, (B, n, K, 3, V)
        w = wh.permute(0, 1, 3, 4, 2).unsqueeze(2)  # (B, n, 1, 3 (row), 3 (col), V)
        return w[..., 0, :] * d[..., 0:1, :] + w[..., 1, :] * d[..., 1:2, :] + w[..., 2, :] * d[..., 2:3, :]

    def _workspace(self, state: OptimizerState, sides: list[int], uniform: bool,
                   hold: torch.Tensor | None = None) -> _Work:
        """The views for holding with `sides` (every sample if `uniform`, else as `hold`, by default
        the state's holding); cached on the state unless `hold` is given."""
        lin, gm = state.lin, state.grasp
        key = (tuple(sides), uniform, state.version)
        wk = state.work
        if hold is None and wk is not None and wk.key == key:
            return wk
        rig, dt = self.rig, self.dtype
        b, n = state.fingers.shape[0], len(sides)
        sel = slice(sides[0], sides[0] + 1) if n == 1 else slice(None)
        mask = None if uniform else (state.holding if hold is None else hold)[:, sel].to(dt)
        nv, k = lin.qh.shape[-1], lin.dh.shape[2]
        st = self._static(state, b, sides, k)
        jac = torch.zeros(b, n * k + 7, n, 3, nv, dtype=dt)
        gr = torch.zeros(b, n * k + 6, dtype=dt)
        cst = gm.whiten_obj[:, sel]
        if mask is not None:
            cst = cst * mask[:, :, None, None, None, None]
        self._fill_finger_rows(jac, lin.jf[:, sel], mask)
        hs = 4 * rig.hand_slot
        wk = _Work(key=key, sel=sel, n=n, gather=st["gather"], safe=st["safe"], splits=st["splits"],
                   fingers=state.fingers[:, sel], attach=state.attach[:, sel], offset=state.finger_offset[:, sel],
                   qh=lin.qh[:, sel], qh_hand=lin.qh[:, sel, hs:hs + 3], dh_flat=lin.dh[:, sel].flatten(3),
                   jac=jac, jac_obj=jac[:, n * k:], c=tuple(cst.transpose(1, 3).unbind(2)), ax=st["ax"], axs=st["axs"],
                   base=st["base"], eye=st["eye"], lam_eye=st["lam_eye"], mask=mask,
                   sides=list(sides), hold=hold, theta_lin=lin.theta[:, sel], x_lin=lin.x[:, sel],
                   gr=gr, gr_fingers=gr[:, :n * k], gr_obj=gr[:, n * k:])
        if hold is None:
            state.work = wk
        return wk

    def _static(self, state: OptimizerState, b: int, sides: list[int], k: int) -> dict:
        """The parts of a workspace that depend only on the shape, the batch size and the hands."""
        key = (state.shape_key, b, tuple(sides))
        st = self._static_cache.get(key)
        if st is not None:
            return st
        rig, dt, n = self.rig, self.dtype, len(sides)
        sel = slice(sides[0], sides[0] + 1) if n == 1 else slice(None)
        fixed = rig.fixed_idx[sel]  # (n, F)
        r_i, c_i = torch.arange(4), torch.arange(4)
        # wstack4[h, 4c + col, r] = world[fixed[h, c], r, col]; hand_w[h, r, col] = world[hand[h], r, col]
        stack_idx = (fixed[:, :, None, None] * 16 + r_i[None, None, None, :] * 4 + c_i[None, None, :, None]).flatten()
        hands = torch.tensor([rig.hand_idx[s] for s in sides])
        hand_idx = (hands[:, None, None] * 16 + r_i[None, :, None] * 4 + c_i[None, None, :]).flatten()
        gather = torch.cat([stack_idx, hand_idx])
        eye_flat = torch.eye(4, dtype=dt).flatten().repeat(self.body.num_joints)
        # the final exponential of a frame, all rotations at once, as products with the step vector
        nk, m_rot = n * k, 1 + 15 * n
        axes = state.hand_rest.axes[:, sel].reshape(b, nk, 3)  # each DoF's axis, in its joint's frame
        ax = torch.zeros(b, nk + 6, m_rot, 3, dtype=dt)
        ax[:, nk:nk + 3, 0] = torch.eye(3, dtype=dt)
        ax[:, torch.arange(nk), 1 + torch.arange(nk) // self.num_axes] = axes
        tmap = torch.zeros(nk + 6, m_rot, 4, 4, dtype=dt)
        for i in range(3):
            tmap[nk + 3 + i, 0, i, 3] = 1.0
        st = {"gather": gather, "safe": eye_flat[gather], "splits": [stack_idx.numel(), hand_idx.numel()],
              "ax": ax.flatten(2) / math.pi,
              "axs": (ax @ self._c["skew4"]).flatten(2), "base": tmap.flatten(1).expand(b, -1, -1),
              "eye": torch.eye(4, dtype=dt).expand(m_rot, 4, 4).reshape(1, 1, -1),
              "lam_eye": (self.weights.lambda_r + 1e-9) * torch.eye(6 + nk, dtype=dt)}
        if len(self._static_cache) >= 64:
            self._static_cache.pop(next(iter(self._static_cache)))
        self._static_cache[key] = st
        return st

    # ---- start --------------------------------------------------------------------------------
    def start(self, rest: RestBody, grasp_world: torch.Tensor, grasp_fingers: torch.Tensor,
              object_pose: torch.Tensor, holding: torch.Tensor) -> OptimizerState:
        """The grasp frame: grasp_world (B, J, 4, 4) joint transforms, grasp_fingers (B, 30, 3, 3)
        local finger rotations (FINGER_JOINTS order), object_pose (B, 4, 4), holding (B, 2) bool."""
        dt = self.dtype
        world = torch.as_tensor(grasp_world).to(dt)
        b = world.shape[0]
        fingers = torch.as_tensor(grasp_fingers).to(dt).reshape(b, 2, 15, 3, 3)
        pose = torch.as_tensor(object_pose).to(dt).reshape(b, 4, 4)
        holding = torch.as_tensor(holding).bool().reshape(b, 2).clone()
        persistent = [set() for _ in range(b)]
        ok = torch.isfinite(torch.cat([world[:, self._needed].flatten(1), fingers.flatten(1), pose.flatten(1)], 1)).all(1)
        if not bool(ok.all()):
            bad = ~ok
            world = torch.where(bad[:, None, None, None], torch.eye(4, dtype=dt), world)
            fingers = torch.where(bad[:, None, None, None, None], torch.eye(3, dtype=dt), fingers)
            pose = _compose(torch.nan_to_num(pose[:, :3, :3]), torch.nan_to_num(pose[:, :3, 3], posinf=0.0, neginf=0.0))
            holding &= ok[:, None]
            for i in torch.nonzero(bad)[:, 0].tolist():
                persistent[i].add("nan_input")
        rots = _as_rotation(torch.cat([pose[:, None, :3, :3], fingers.view(b, 30, 3, 3)], 1))  # rotations, or made so
        if rots is not None:
            pose = _compose(rots[:, 0], pose[:, :3, 3])
            fingers = rots[:, 1:].reshape(b, 2, 15, 3, 3)
        fingers = _homogeneous(fingers)
        hr, shape_key = self._expand_rest(rest, b)
        nv, k = self.rig.vertex_ids.shape[1], self.num_finger_dof
        hand_w = world[:, self.rig.hand_idx]  # (B, 2, 4, 4)
        attach = _rigid_inverse(hand_w) @ pose[:, None]
        held = [s for s in (0, 1) if bool(holding[:, s].any())]
        if held:
            sel = slice(None) if len(held) == 2 else slice(held[0], held[0] + 1)
            gm, qh, dh = self._take_grasp(hr, world, fingers[:, sel], pose, sel)
            jf = self._whiten_fingers(dh, gm.whiten, attach[:, sel, :3, :3])
            side = None if len(held) == 2 else held[0]
            grasp = GraspModel(**{f: _both_sides(v, side) for f, v in vars(gm).items()})
            lin = HandLin(qh=_both_sides(qh, side), dh=_both_sides(dh, side), theta=torch.zeros(b, 2, k, dtype=dt),
                          jf=_both_sides(jf, side), x=_both_sides(attach[:, sel, :3, :3], side))
        else:
            grasp, lin = GraspModel.zeros(b, 2, nv, dt), HandLin.zeros(b, nv, self.rig.num_fixed, k, dt)
        state = OptimizerState(frame=0, hand_rest=hr, object_pose=pose, fingers=fingers,
                               finger_offset=torch.zeros(b, 2, k, dtype=dt), holding=holding, attach=attach,
                               grasp=grasp, lin=lin, counter=torch.zeros(b, dtype=torch.long), persistent=persistent,
                               shape_key=shape_key)
        state.refresh()
        state.fingers33 = state.fingers[..., :3, :3]
        state.prev_world = world
        bones = rest.bone_poses[:, :, :3, 3].to(dt)
        reach = [(bones[:, lo] - bones[:, up]).norm(dim=-1) + (bones[:, hand] - bones[:, lo]).norm(dim=-1)
                 for up, lo, hand in self._arms]
        state.reach = (REACH_SHARE * torch.stack(reach, -1)).expand(b, 2)
        self._grasp_flags(state, torch.ones(b, dtype=torch.bool))
        return state

    def _keep_in_reach(self, state: OptimizerState, world: torch.Tensor) -> None:
        """A two-handed hold: the fitted object moved (translated) until each hand's grasp, the wrist
        where the hand holds as at the grasp, is within its arm's reach of its shoulder. The runtime's
        two-hand grip re-solves both arms onto their grasps; a target past an arm's reach left that
        hand short of it, its fingers in the object (a large torus passed on: 8 cm short, 15 mm deep).
        A few projections, each pulling the object toward every shoulder it is past the reach of."""
        both = state.holding.all(1)
        if not bool(both.any()):
            return
        dt = self.dtype
        shoulder = world[:, [a[0] for a in self._arms], :3, 3].to(dt)  # (B, 2, 3)
        ok = both & torch.isfinite(shoulder.flatten(1)).all(1)
        grip = _rigid_inverse(state.attach)[..., :3, 3:]  # (B, 2, 3, 1) the wrist in the object frame
        pose = state.object_pose.clone()
        for _ in range(4):
            wrist = (pose[:, None, :3, :3] @ grip)[..., 0] + pose[:, None, :3, 3]
            d = wrist - shoulder
            dist = d.norm(dim=-1).clamp_min(1e-9)
            excess = torch.where(ok[:, None], (dist - state.reach).clamp_min(0.0), 0.0)  # (B, 2)
            if float(excess.max()) < 1e-5:
                break
            pose[:, :3, 3] -= (excess[..., None] * d / dist[..., None]).sum(1)
        state.object_pose = pose

    def _mesh_query(self):
        """Exact signed distances to the object (built on first use; None without faces or for
        'full' finger DoF, whose axes are not the flexion axes the handover opens)."""
        if self.object_faces is None or self.rig.finger_dof != "hinge":
            return None
        if self._query is None:
            from service.geometry import MeshQuery

            self._query = MeshQuery(self.object_vertices.float(), self.object_faces)
        return self._query

    @property
    def world_joints(self) -> list[int]:
        """The joints whose transforms `start` and `step` read from `world` (the others may be anything)."""
        return self._needed.tolist()

    def _grasp_flags(self, state: OptimizerState, which: torch.Tensor) -> None:
        g, hold = state.grasp, state.holding
        no_pairs = ((g.num_contacts == 0) & hold).any(1)
        far = ((g.min_distance > self.far_distance) & hold).any(1)
        for i in torch.nonzero(which)[:, 0].tolist():
            for name, cond in (("no_contact_pairs", no_pairs), ("hand_far_from_object", far)):
                if bool(cond[i]):
                    state.persistent[i].add(name)
                else:
                    state.persistent[i].discard(name)

    # ---- step ---------------------------------------------------------------------------------
    def step(self, state: OptimizerState, world: torch.Tensor, contact_prob: torch.Tensor | None = None) -> FrameResult:
        """One generated frame: world (B, J, 4, 4) joint transforms (fingers at the previous frame's
        values; only the forearms and hands are read), contact_prob (B, 2) the model's per-hand
        contact prediction (left, right), or None (no offhand switching)."""
        state.frame += 1
        if not isinstance(world, torch.Tensor):
            world = torch.as_tensor(world)
        b = world.shape[0]
        flags: list[list[str]] = [[] for _ in range(b)]
        if contact_prob is not None and not (state.uniform and len(state.sides) == 2):
            # an offhand switch takes the receiving hand's grasp where both hands were last frame,
            # and this frame already follows the receiving hand
            self._offhand(state, state.prev_world, torch.as_tensor(contact_prob).to(self.dtype).reshape(b, 2), flags)
        state.prev_world = world
        iterations, energies = 0, None
        if state.sides:
            wk = self._workspace(state, list(state.sides), state.uniform)
            g = world.reshape(b, -1).index_select(1, wk.gather).to(self.dtype)
            iterations, energies, out = self._solve(state, wk, g, state.holding)
            if out is not None:  # something was not finite: the input (flagged, kept) or the solve
                bad_input, fallback = out
                if bad_input:
                    for i in bad_input:
                        flags[i].append("nan_input")
                    hold = state.holding.clone()
                    hold[bad_input] = False
                    sides = [s for s in (0, 1) if bool(hold[:, s].any())]
                    if sides:  # solve again without them (they keep their last pose and fingers)
                        g = torch.where(hold.any(1)[:, None], g, wk.safe)
                        wk = self._workspace(state, sides, False, hold)
                        iterations, energies, out = self._solve(state, wk, g, hold)
                        fallback = [] if out is None else out[1]
                for i in fallback:
                    flags[i].append("solver_fallback")
            for i in state.strained:
                flags[i].append("grasp_strained")
            if len(state.sides) == 2 and self.two_hand_reach:
                self._keep_in_reach(state, world)
        for i in range(b):
            if state.persistent[i]:
                flags[i].extend(sorted(state.persistent[i]))
            if not state.held[i]:
                flags[i].append("not_held")
        return FrameResult(object_pose=state.object_pose.to(torch.float32, copy=True),
                           fingers=state.fingers33.to(torch.float32, copy=True).view(b, 30, 3, 3),
                           holding=state.holding.clone(), flags=flags, energies=_LazyEnergies(energies, b),
                           iterations=iterations)

    def _solve(self, state: OptimizerState, wk: _Work, g: torch.Tensor, hold: torch.Tensor):
        """One frame for the samples holding with `wk`'s hands. Returns iterations, the lazy
        energies, and None, or (rows with non-finite input, rows whose solve failed); in the first
        case nothing was written to the state."""
        dt, w, c = self.dtype, self.weights, self._c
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
                r_m = 0.5 * r_m @ (3.0 * self._c["eye3"] - r_m.mT @ r_m)
            pose0 = _compose(r_m, m[..., :3, 3])
        if wk.mask is not None:
            pose0 = torch.where(hold[:, sel].any(1)[:, None, None], pose0, pose_prev)
        # the linearised hands and the finger Jacobian stay fresh (see the module docstring)
        x_now = None
        if n == 2 or wk.mask is not None:
            x_now = hand_w[..., :3, :3].mT @ pose0[..., :3, :3].unsqueeze(1)
            orth = (pose0[..., :3, :3].mT @ pose0[..., :3, :3] - self._c["eye3"]).abs().amax()
            dr = torch.stack([(wk.offset - wk.theta_lin).abs().amax(), (x_now - wk.x_lin).abs().amax(), orth])
            dr = torch.nan_to_num(dr, nan=0.0).tolist()
            state.drift = dr[:2]
            if dr[2] > 1e-9 and n == 2:  # the hands disagree a lot: project exactly
                pose0 = _compose(_nearest_rotation(m[..., :3, :3]), m[..., :3, 3])
                if wk.mask is not None:
                    pose0 = torch.where(hold[:, sel].any(1)[:, None, None], pose0, pose_prev)
                x_now = hand_w[..., :3, :3].mT @ pose0[..., :3, :3].unsqueeze(1)
        if state.drift[0] > self.relinearise_angle or state.drift[1] > self.rejacobian_angle:
            if x_now is None:
                x_now = wk.attach[..., :3, :3]
            self._refresh_lin(state, wk, x_now, relinearise=state.drift[0] > self.relinearise_angle)
        # 2. Gauss-Newton; z: the hand vertices in the object's frame (homogeneous), g_obj: E_r's
        # gradient (object frame), from inv(pose) @ pose_prev = [R^T R_prev | -R^T (T - T_prev)]
        nv, k = wk.qh.shape[-1], wk.dh_flat.shape[2]
        z, g_obj = self._to_object_frame(pose0, wstack, wk, pose_prev, b, n, nv)
        z_first = z
        c0, c1, c2, c3 = wk.c
        nk, big, lam_r = n * k, 6 + n * k, w.lambda_r
        theta, step_acc, iterations, turned, mx = None, None, 0, 0.0, [0.0]
        for it in range(self.iterations):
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
            if it + 1 == self.iterations or rot_step < self.tolerance or not math.isfinite(sum(mx)):
                break
            # the rotation is the one nonlinearity left (translation and fingers enter linearly)
            inc = rodrigues4(delta[..., nk:nk + 3], c)
            inc[:, :3, 3] = delta[..., nk + 3:]
            step_acc = inc if step_acc is None else step_acc @ inc
            pose_it = pose0 @ step_acc
            off = hand_w[..., :3, :3] @ (theta.unsqueeze(2) @ wk.dh_flat).view(b, n, 3, nv)  # fingers, world
            z, g_obj = self._to_object_frame(pose_it, wstack, wk, pose_prev, b, n, nv, off)
        if not math.isfinite(sum(mx)):
            bad_in = (~torch.isfinite(g).all(1)).nonzero()[:, 0].tolist()
            if bad_in:
                return iterations, None, (bad_in, [])
        # 3. finger bounds; the last object increment and the fingers, in one exponential
        clamped = False
        bound = self.max_finger_step
        if bound is not None and (iterations > 1 or max(mx[:nk], default=0.0) > bound):
            theta, clamped = theta.clamp(-bound, bound), True
        bound = self.max_finger_offset
        if bound is not None and state.offset_max + (self.max_finger_step or math.inf) > bound:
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
        step = self.max_finger_step or math.inf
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
        limit = w.lambda_d * self.strain_rms ** 2 * nv * self.object_vertices.shape[0]
        state.strained = [i for i, (e, cnt) in enumerate(zip(e_list, counts)) if cnt and e > limit * cnt]
        mask, dh_flat = wk.mask, wk.dh_flat

        def energies():  # the hands at the new fingers, in the new object frame, from the first z
            x = hand_w[..., :3, :3].mT @ pose0[:, None, :3, :3]  # the object's rotation in the hand frame
            off = x.mT @ (theta.unsqueeze(2) @ dh_flat).view(b, n, 3, -1)
            z0 = z_first[:, :, 0, :, 0].transpose(1, 2)  # (B, n, 3, V)
            zz = step_acc[:, None, :3, :3].mT @ (z0 + off - step_acc[:, None, :3, 3:4])
            zz = zz.mT  # (B, n, V, 3)
            return self._energies(gm, sel, zz, pose, pose_prev[:, :3, :3], pose_prev[:, :3, 3], theta, mask)

        return iterations, energies, (None if not fallback else ([], fallback))

    def _to_object_frame(self, pose, wstack, wk, pose_prev, b, n, nv, off=None):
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
        return z, a.view(b, 12) @ self._c["er3"]

    def _energies(self, gm: GraspModel, sel, zz, pose, r_prev, t_prev, theta, mask):
        """zz (B, n, V, 3): the hand vertices in the object's frame."""
        w = self.weights
        rr, tt = pose[:, :3, :3], pose[:, :3, 3]
        e_d, e_c = _grasp_energies(gm, sel, zz, mask)
        rot = (r_prev.mT @ rr).flatten(1) @ _VEE.to(rr)
        e_r = (rot * rot).sum(-1) + ((tt - t_prev) ** 2).sum(-1) + (theta ** 2).flatten(1).sum(1)
        return {"E_d": e_d, "E_c": e_c, "E_r": e_r, "E": w.lambda_d * e_d + w.lambda_c * e_c + w.lambda_r * e_r}

    def _refresh_lin(self, state: OptimizerState, wk: _Work, x_now: torch.Tensor, relinearise: bool) -> None:
        """Re-take the hands' linearisation (finger FK + skinning) and/or the whitened finger
        Jacobian, and point the workspace at them. The linearisation goes into new tensors, so that
        earlier frames' lazy energies keep theirs."""
        lin, sel, k = state.lin, wk.sel, state.lin.dh.shape[2]
        if relinearise:
            qh, dh = self.rig.hand_frame_eval(state.hand_rest, state.fingers[:, sel], sel)
            lin.qh, lin.dh = lin.qh.clone(), lin.dh.clone()
            lin.qh[:, sel], lin.dh[:, sel], lin.theta[:, sel] = qh.mT, dh.transpose(-1, -2), state.finger_offset[:, sel]
            hs = 4 * self.rig.hand_slot
            wk.qh, wk.qh_hand, wk.dh_flat = lin.qh[:, sel], lin.qh[:, sel, hs:hs + 3], lin.dh[:, sel].flatten(3)
            state.dof_drift = [0.0] * len(state.dof_drift)
        jf = self._whiten_fingers(lin.dh[:, sel], state.grasp.whiten[:, sel], x_now)
        lin.jf[:, sel], lin.x[:, sel] = jf, x_now
        self._fill_finger_rows(wk.jac, jf, wk.mask)
        state.drift = [0.0 if relinearise else state.drift[0], 0.0]

    def _fill_finger_rows(self, jac: torch.Tensor, jf: torch.Tensor, mask: torch.Tensor | None) -> None:
        """Write each hand's whitened finger Jacobian jf (B, n, K, 3, V) into its rows and columns of
        the joint Jacobian (B, nK + 7, n, 3, V). Without `two_hand_fingers`, a sample that holds with
        both hands gets no finger rows: its fingers keep the grasp's (the step's finger part is 0)."""
        n, k = jf.shape[1], jf.shape[2]
        if n == 2 and not self.two_hand_fingers:
            if mask is None:  # every sample holds with both hands
                return
            mask = mask * (mask.sum(1, keepdim=True) < 2)
        if mask is not None:
            jf = jf * mask[..., None, None, None]
        for h in range(n):
            jac[:, h * k:(h + 1) * k, h] = jf[:, h]

    # ---- offhand ------------------------------------------------------------------------------
    def _offhand(self, state: OptimizerState, world: torch.Tensor, prob: torch.Tensor, flags: list[list[str]]) -> None:
        """Hysteresis on the contact probabilities; a due switch re-takes the grasp on the receiving
        hand from `world` (the previous frame's joints) at the object's current (previous-frame) pose."""
        p_ok = torch.isfinite(prob).all(1)
        if not bool(p_ok.all()):
            for i in torch.nonzero(~p_ok)[:, 0].tolist():
                flags[i].append("nan_input")
            prob = torch.nan_to_num(prob, nan=0.0)
        giver = state.holding
        single = giver.sum(1) == 1
        p_give = torch.where(giver, prob, 0.0).sum(1)
        p_recv = torch.where(giver, 0.0, prob).sum(1)
        cond = single & p_ok & (p_recv > self.switch_high) & (p_give < self.switch_low)
        state.counter = torch.where(cond, state.counter + 1, torch.zeros_like(state.counter))
        due = state.counter >= self.switch_frames
        if not bool(due.any()):
            return
        world = torch.as_tensor(world).to(self.dtype)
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
            gm, qh, dh = self._take_grasp(state.hand_rest.take(idx), world[idx], state.fingers[idx, sel],
                                          state.object_pose[idx], sel)
            near = gm.min_distance[:, 0] <= self.far_distance
            for j, i in enumerate(idx.tolist()):
                if not bool(near[j]):
                    flags[i].append("switch_deferred_far")
            if not bool(near.any()):
                continue
            take, rows_t = idx[near], torch.zeros_like(rows)
            rows_t[take] = True
            query = self._mesh_query()
            if query is not None:  # its relaxed fingers opened out of the object first (handover.py)
                hr_t = state.hand_rest.take(take)
                opened = open_fingers(self.rig, query, hr_t, world[take], state.fingers[take, recv],
                                      state.object_pose[take], recv)
                state.fingers[take, recv] = opened
                gm, qh, dh = self._take_grasp(hr_t, world[take], opened[:, None], state.object_pose[take], sel)
                near = torch.ones(len(take), dtype=torch.bool)
            # the receiving hand's grasp, taken where the object is now
            grasp = GraspModel(**{f: v.clone() for f, v in vars(state.grasp).items()})
            for f, v in vars(gm).items():
                getattr(grasp, f)[take, recv] = v[near, 0]
            state.grasp = grasp
            hand_w = world[take, self.rig.hand_idx[recv]]
            attach = _rigid_inverse(hand_w) @ state.object_pose[take]
            state.attach = state.attach.clone()
            state.attach[take, recv] = attach
            state.finger_offset = state.finger_offset.clone()
            state.finger_offset[take, recv] = 0.0
            lin = state.lin
            state.lin = lin = HandLin(**{f: v.clone() for f, v in vars(lin).items()})
            lin.qh[take, recv], lin.dh[take, recv], lin.theta[take, recv] = qh[near, 0], dh[near, 0], 0.0
            lin.x[take, recv] = attach[:, :3, :3]
            lin.jf[take, recv] = self._whiten_fingers(dh[near], gm.whiten[near], attach[:, None, :3, :3])[:, 0]
            new_hold = torch.zeros_like(state.holding)
            new_hold[:, recv] = True
            state.holding = torch.where(rows_t[:, None], new_hold, state.holding)
            state.counter = torch.where(rows_t, torch.zeros_like(state.counter), state.counter)
            state.drift = [0.0, 0.0]
            state.version += 1
            for i in take.tolist():
                flags[i].append(f"switched_hand@{state.frame}")
            self._grasp_flags(state, rows_t)
        state.refresh()


def _grasp_energies(gm: GraspModel, sel, z: torch.Tensor, wts: torch.Tensor | None):
    """E_d (second-order model) and E_c (exact) summed over the holding hands, z (B, n, V, 3)."""
    dz = z - gm.y[:, sel]
    e_d = ((gm.metric_d[:, sel] * dz[..., None, :]).sum(-1) * dz).sum((-1, -2))  # (B, n)
    dc = z - gm.contact_c[:, sel]
    e_c = (gm.contact_n[:, sel] * (dc * dc).sum(-1)).sum(-1) + gm.contact_k[:, sel]
    if wts is not None:
        e_d, e_c = e_d * wts, e_c * wts
    return e_d.sum(1), e_c.sum(1)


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


__all__ = ["FrameResult", "HandLin", "ObjectOptimizer", "OptimizerState", "Weights"]
