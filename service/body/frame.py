"""The public frame (glTF): right-handed, +Y up, metres, the character facing +Z.

Anny works Z-up, facing -Y. One rotation about X maps Anny's frame to the public one:
(x, y, z) -> (x, z, -y), which sends up (+Z) to +Y and Anny's facing (-Y) to +Z.
Everything in this project past the body backends is in the public frame.
"""

from __future__ import annotations

import torch

ANNY_TO_PUBLIC = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

UP = torch.tensor([0.0, 1.0, 0.0])
FORWARD = torch.tensor([0.0, 0.0, 1.0])
# The character's left, facing +Z with +Y up, is +X.
LEFT = torch.tensor([1.0, 0.0, 0.0])

CONVENTION = {
    "handedness": "right",
    "up": "+Y",
    "forward": "+Z (the character faces +Z)",
    "left": "+X (the character's left hand side)",
    "units": "metres",
    "rotations": "unit quaternions [x, y, z, w], local to the parent joint",
}


def anny_to_public(transforms: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) world transforms in Anny's frame -> the public frame."""
    c = torch.eye(4, dtype=transforms.dtype, device=transforms.device)
    c[:3, :3] = ANNY_TO_PUBLIC.to(transforms)
    return c @ transforms


def anny_points_to_public(points: torch.Tensor) -> torch.Tensor:  # (..., 3) -> (..., 3)
    return points @ ANNY_TO_PUBLIC.to(points).T
