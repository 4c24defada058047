"""The data the object optimizer carries: its weights, the per-frame state, a frame's result, and
the workspace views a frame reads (`_Work`); see solver.py for what they hold and why."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import torch

from service.optimizer.energy import GraspModel, HandRest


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
    # (B, 2) bool: the hand that handed the object over and has not let go since (its probability
    # still above switch_high); it cannot take the object back until it has
    gave: torch.Tensor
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

