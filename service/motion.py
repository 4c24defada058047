"""A synthesised motion: what the runtime produces and the exporters (JSON, glTF) consume."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Which hand holds the object in a frame.
HOLD_NONE, HOLD_LEFT, HOLD_RIGHT, HOLD_BOTH = 0, 1, 2, 3
HOLD_NAMES = ("none", "left", "right", "both")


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
        f = self.num_frames
        assert self.root_translation.shape == (f, 3)
        assert self.object_translation.shape == (f, 3) and self.object_rotation.shape == (f, 4)
        assert self.holding.shape == (f,)
        for a in (self.rotations, self.root_translation, self.object_translation, self.object_rotation):
            assert np.isfinite(a).all(), "non-finite values in a motion"
