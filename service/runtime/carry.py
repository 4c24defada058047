"""The rigid-carry rule: a held object keeps its pose in the holding hand's frame.

The runtime's fallback object tracker (`RigidCarry`) and closed-loop training (the object fed back
to the networks is the one their predicted hands carry) use this one function, so that training
sees the object as the service moves it when the optimizer is not there to fit it.
"""

from __future__ import annotations

import torch


def carrying_side(holding: torch.Tensor) -> torch.Tensor:
    """holding (B, 2) bool [left, right] -> (B,) 1 where the right hand holds, else 0 (left)."""
    return holding[:, 1].long()


def carried_pose(hand_world: torch.Tensor, attach: torch.Tensor, holding: torch.Tensor) -> torch.Tensor:
    """hand_world (B, 2, 4, 4) the hands' world transforms [left, right]; attach (B, 2, 4, 4) the
    object's pose in each hand's frame; holding (B, 2) bool -> the object's world pose (B, 4, 4),
    carried by the right hand if it holds, else by the left."""
    b = torch.arange(hand_world.shape[0])
    side = carrying_side(holding)
    return hand_world[b, side] @ attach[b, side]
