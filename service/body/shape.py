"""Body shape: Anny's six phenotype values, each in [0, 1]."""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch

PHENOTYPES: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height", "proportions")
SHAPE_RANGE = (0.0, 1.0)
DEFAULT_SHAPE: dict[str, float] = {name: 0.5 for name in PHENOTYPES}
SHAPE_DOC = {
    "gender": "0 female .. 1 male",
    "age": "0 child .. 0.5 adult (25) .. 1 old (90)",
    "muscle": "0 .. 1",
    "weight": "0 thin .. 1 heavy",
    "height": "0 short .. 1 tall",
    "proportions": "0 .. 1 (idealised proportions)",
}


class ShapeError(ValueError):
    pass


def shape_vector(shape: Mapping[str, float] | None = None) -> torch.Tensor:
    """A validated phenotype dict (missing names take the default) -> (6,) float32 tensor."""
    shape = dict(shape or {})
    unknown = set(shape) - set(PHENOTYPES)
    if unknown:
        raise ShapeError(f"unknown shape parameters {sorted(unknown)}; accepted: {list(PHENOTYPES)}")
    values = []
    for name in PHENOTYPES:
        v = float(shape.get(name, DEFAULT_SHAPE[name]))
        if not math.isfinite(v) or not SHAPE_RANGE[0] <= v <= SHAPE_RANGE[1]:
            raise ShapeError(f"shape.{name} = {v} is out of range; accepted: a number in [0, 1]")
        values.append(v)
    return torch.tensor(values, dtype=torch.float32)


def body_shape_vector(shape: Mapping[str, float] | None, params: Mapping[str, list[float]]) -> torch.Tensor:
    """A shape for a body whose shape parameters are `params` ({name: [lo, hi, default]}, the
    body model's `shape_params`): Anny's six phenotypes, or another backend's own (SMPL-X's betas,
    service/body/smplx_backend.py). The API names Anny's phenotypes; on another body they are
    accepted only at their defaults (then the body's own default shape), never reinterpreted."""
    if list(params) == list(PHENOTYPES):
        return shape_vector(shape)
    shape = dict(shape or {})
    if shape and set(shape) <= set(PHENOTYPES):
        changed = sorted(n for n, v in shape.items() if abs(float(v) - DEFAULT_SHAPE[n]) > 1e-9)
        if changed:
            raise ShapeError(f"shape.{changed[0]}: this service's body model takes its own shape parameters "
                             f"{list(params)}, not Anny's phenotypes; accepted: the phenotypes at their "
                             f"defaults ({DEFAULT_SHAPE[changed[0]]}), which give the body's default shape")
        shape = {}
    unknown = set(shape) - set(params)
    if unknown:
        raise ShapeError(f"unknown shape parameters {sorted(unknown)}; accepted: {list(params)}")
    values = []
    for name, (lo, hi, default) in params.items():
        v = float(shape.get(name, default))
        if not math.isfinite(v) or not lo <= v <= hi:
            raise ShapeError(f"shape.{name} = {v} is out of range; accepted: a number in [{lo}, {hi}]")
        values.append(v)
    return torch.tensor(values, dtype=torch.float32)


def shape_params_info() -> dict[str, list[float]]:
    """{name: [lo, hi, default]}"""
    return {n: [SHAPE_RANGE[0], SHAPE_RANGE[1], DEFAULT_SHAPE[n]] for n in PHENOTYPES}
