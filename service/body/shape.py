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


def shape_params_info() -> dict[str, list[float]]:
    """{name: [lo, hi, default]}"""
    return {n: [SHAPE_RANGE[0], SHAPE_RANGE[1], DEFAULT_SHAPE[n]] for n in PHENOTYPES}
