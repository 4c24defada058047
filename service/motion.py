"""A synthesised motion: what the runtime produces and the exporters (JSON, glTF) consume."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from service.limits import HOLDING

# Which hand holds the object in a frame.
HOLD_NONE, HOLD_LEFT, HOLD_RIGHT, HOLD_BOTH = 0, 1, 2, 3
HOLD_NAMES = HOLDING  # indexed by the codes above


class InvalidMotion(ValueError):
    """A generated motion that must not be returned (inconsistent or non-finite arrays)."""


@dataclass
class Motion:
    """One sample, in the public frame (+Y up, facing +Z, metres), at `fps` frames per second.

    `rotations` are each joint's rotation relative to its rest (bind) orientation, in the joint's
    frame (identity = rest pose); exporters compose them with the bind local rotation to give
    the node-local rotation of glTF and of the JSON output.
    """

    fps: float
    rotations: np.ndarray  # (F, J, 4) float32 unit quaternions [x, y, z, w], relative to rest
    root_translation: np.ndarray  # (F, 3) world position of the Root joint
    object_name: str
    object_translation: np.ndarray  # (F, 3) object frame origin (base centre) in the world
    object_rotation: np.ndarray  # (F, 4) [x, y, z, w] object frame -> world
    holding: np.ndarray  # (F,) int: HOLD_NONE | HOLD_LEFT | HOLD_RIGHT | HOLD_BOTH
    shape: np.ndarray  # (S,) body shape parameters
    flags: list[str] = field(default_factory=list)  # optimizer / runtime flags

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    def validate(self) -> None:
        """Raises InvalidMotion if the arrays disagree on the frame count or hold non-finite values."""
        f = self.num_frames
        shapes = {"root_translation": (self.root_translation, (f, 3)), "holding": (self.holding, (f,)),
                  "object_translation": (self.object_translation, (f, 3)),
                  "object_rotation": (self.object_rotation, (f, 4))}
        for name, (a, want) in shapes.items():
            if a.shape != want:
                raise InvalidMotion(f"{name} has shape {a.shape}, not {want}")
        for name in ("rotations", "root_translation", "object_translation", "object_rotation"):
            if not np.isfinite(getattr(self, name)).all():
                raise InvalidMotion(f"non-finite values in {name}")
