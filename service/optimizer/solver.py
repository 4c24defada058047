"""The object optimizer: per generated frame, the object's 6-DoF pose and the holding hands' fingers.

This module holds `ObjectOptimizer` (start, step, the workspaces); the frame's Gauss-Newton solve
(steps 1-2) is solve.py, the offhand switch (3) handover.py, the carried data state.py, the
rotation helpers lie.py.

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
   probability is above `switch_high` for `switch_frames` frames in a row (whatever the holder's:
   in the data both hands hold for two keyframes before the holder lets go), the grasp moves to
   the receiving hand: its distances and contact pairs are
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

import torch

from service.body.landmarks import Landmarks
from service.body.model import BodyModel, RestBody
from service.optimizer.energy import GraspModel, HandRest, HandRig, _rigid_inverse, grasp_model, object_moments
from service.optimizer.handover import switch_hand
from service.optimizer.lie import _as_rotation, _both_sides, _compose, _constants, _homogeneous
from service.optimizer.solve import solve_frame
from service.optimizer.state import FrameResult, HandLin, OptimizerState, Weights, _LazyEnergies, _Work

SIDES = ("left", "right")
# A two-handed hold keeps each wrist within this share of its arm's length (shoulder to elbow to
# wrist) from the shoulder: the arm IK (service/ik.py) reaches 0.995 of it.
REACH_SHARE = 0.98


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
                 switch_high: float = 0.6, switch_frames: int = 2,
                 two_hand_fingers: bool = False, two_hand_reach: bool = True,
                 dtype: torch.dtype = torch.float64) -> None:
        self.dtype = dtype
        self.two_hand_fingers, self.two_hand_reach = bool(two_hand_fingers), bool(two_hand_reach)
        self.weights = weights if isinstance(weights, Weights) else Weights(**(weights or {}))
        self.tau, self.iterations, self.tolerance = tau, max(1, int(iterations)), tolerance
        self.max_finger_step, self.max_finger_offset = max_finger_step, max_finger_offset
        self.relinearise_angle, self.rejacobian_angle = relinearise_angle, rejacobian_angle
        self.far_distance, self.strain_rms = far_distance, strain_rms
        self.switch_high, self.switch_frames = switch_high, switch_frames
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
                               grasp=grasp, lin=lin, counter=torch.zeros(b, dtype=torch.long),
                               gave=torch.zeros(b, 2, dtype=torch.bool), persistent=persistent,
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
            switch_hand(self, state, state.prev_world, torch.as_tensor(contact_prob).to(self.dtype).reshape(b, 2), flags)
        state.prev_world = world
        iterations, energies = 0, None
        if state.sides:
            wk = self._workspace(state, list(state.sides), state.uniform)
            g = world.reshape(b, -1).index_select(1, wk.gather).to(self.dtype)
            iterations, energies, out = solve_frame(self, state, wk, g, state.holding)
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
                        iterations, energies, out = solve_frame(self, state, wk, g, hold)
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


__all__ = ["FrameResult", "HandLin", "ObjectOptimizer", "OptimizerState", "Weights"]
