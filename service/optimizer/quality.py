"""Quality measures of a hand-held object, shared by the optimizer's benchmark and the evaluation.

All in metres/radians (callers convert to mm/degrees for reports). The object is given as its
object-frame mesh plus a pose per frame; hand points are moved into the object's frame, so one
unbatched mesh serves every frame. Signed distances are exact (`service.geometry`, negative inside,
inside-ness by winding number): ~50 ms for 300 points x 320 faces, so these are for evaluation,
not for the solver loop.
"""

from __future__ import annotations

import roma
import torch

from service.geometry import signed_distance


def _to_object_frame(points: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    """points (..., N, 3) world, object_pose (..., 4, 4) -> (..., N, 3) in the object's frame."""
    pose = object_pose.to(points.dtype)
    return (points - pose[..., None, :3, 3]) @ pose[..., :3, :3]


def hand_signed_distance(hand_vertices: torch.Tensor, object_pose: torch.Tensor, mesh_vertices: torch.Tensor,
                         mesh_faces: torch.Tensor) -> torch.Tensor:
    """Signed distance of each hand vertex to the object surface (negative inside): (..., N)."""
    p = _to_object_frame(hand_vertices.double(), object_pose.double())
    v = torch.as_tensor(mesh_vertices).double()
    f = torch.as_tensor(mesh_faces).long()
    with torch.no_grad():
        return signed_distance(p, v, f)


def contact_distance(hand_vertices: torch.Tensor, object_pose: torch.Tensor, mesh_vertices: torch.Tensor,
                     mesh_faces: torch.Tensor, sd: torch.Tensor | None = None) -> torch.Tensor:
    """How far the holding hand is from touching the object: max(0, min_i sd_i), (...). 0 = in contact."""
    sd = hand_signed_distance(hand_vertices, object_pose, mesh_vertices, mesh_faces) if sd is None else sd
    return sd.amin(-1).clamp_min(0.0)


def penetration_depth(hand_vertices: torch.Tensor, object_pose: torch.Tensor, mesh_vertices: torch.Tensor,
                      mesh_faces: torch.Tensor, sd: torch.Tensor | None = None) -> torch.Tensor:
    """The deepest hand vertex inside the object: max(0, -min_i sd_i), (...)."""
    sd = hand_signed_distance(hand_vertices, object_pose, mesh_vertices, mesh_faces) if sd is None else sd
    return (-sd.amin(-1)).clamp_min(0.0)


def object_jitter(object_pose: torch.Tensor) -> dict[str, torch.Tensor]:
    """Jitter of an object trajectory (..., T, 4, 4): mean norm of the second finite difference of
    the translation (m / frame^2) and of the rotation (rad / frame^2), and the largest per-frame
    step (m, rad; a jump shows here)."""
    pose = object_pose.double()
    t = pose[..., :3, 3]
    r = pose[..., :3, :3]
    zero = torch.zeros(pose.shape[:-3], dtype=torch.float64)
    if pose.shape[-3] < 2:
        return {"translation": zero, "rotation": zero, "max_step_translation": zero, "max_step_rotation": zero}
    vel_t = t[..., 1:, :] - t[..., :-1, :]
    vel_r = roma.rotmat_to_rotvec(r[..., :-1, :, :].transpose(-1, -2) @ r[..., 1:, :, :])  # body-frame steps
    out = {"max_step_translation": vel_t.norm(dim=-1).amax(-1), "max_step_rotation": vel_r.norm(dim=-1).amax(-1)}
    if pose.shape[-3] < 3:
        out.update(translation=zero, rotation=zero)
        return out
    out["translation"] = (vel_t[..., 1:, :] - vel_t[..., :-1, :]).norm(dim=-1).mean(-1)
    out["rotation"] = (vel_r[..., 1:, :] - vel_r[..., :-1, :]).norm(dim=-1).mean(-1)
    return out


def frame_quality(hand_vertices: torch.Tensor, object_pose: torch.Tensor, mesh_vertices: torch.Tensor,
                  mesh_faces: torch.Tensor) -> dict[str, torch.Tensor]:
    """Contact distance and penetration depth (m) of the holding hand's vertices, per frame (...)."""
    sd = hand_signed_distance(hand_vertices, object_pose, mesh_vertices, mesh_faces)
    return {"contact": contact_distance(hand_vertices, object_pose, mesh_vertices, mesh_faces, sd=sd),
            "penetration": penetration_depth(hand_vertices, object_pose, mesh_vertices, mesh_faces, sd=sd)}
