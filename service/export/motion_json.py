"""The JSON form of synthesised motions: a plain dict the API wraps in its response schema.

Conventions (docs/ARCHITECTURE.md, "Coordinate frames and rotations"): the public frame (+Y up,
metres, the character facing +Z),
rotations as unit quaternions [x, y, z, w] local to the parent joint. A joint's node-local
rotation is its bind (rest) local rotation composed with the motion's relative rotation,
q_node = q_bind * q_rel (Hamilton product; as matrices R_bind @ D), exactly what the glTF
export animates, so node-local rotations, bind translations and the root translation give the
world joints by plain forward kinematics:
    W_root = [R(q_node[root]) | root_translation],  W_c = W_parent @ [R(q_node[c]) | t_bind[c]].

Shared helpers here (`bind_local`, `node_local_rotations`, `quat_continuity`) are used by the glTF
exporter too. A motion at another frame rate is the runtime's own interpolation
(`service.runtime.interpolate.interpolate_motion`), so an exported file resampled here and a
request served at that rate hold the same frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import roma
import torch

from service.body.frame import CONVENTION
from service.motion import HOLD_NAMES, Motion
from service.runtime.interpolate import interpolate_motion


# ---- shared helpers -------------------------------------------------------------------------
def bind_local(rest) -> tuple[np.ndarray, np.ndarray]:
    """The rest (bind) local transform of each joint in its parent, for the first shape of `rest`.

    Returns translations (J, 3) and unit quaternions (J, 4) [x, y, z, w] with w >= 0, float64.
    The root's is its rest world transform (Root has no parent).
    """
    local = rest.local[0].detach().double()
    q = roma.rotmat_to_unitquat(local[:, :3, :3])
    q = torch.where(q[:, 3:4] < 0, -q, q)
    return local[:, :3, 3].numpy().copy(), q.numpy().copy()


def quat_continuity(q: np.ndarray) -> np.ndarray:
    """(F, ..., 4) unit quaternions along time -> the same rotations, normalised, with no sign
    jumps: q[t] is flipped to -q[t] where its dot with q[t-1] is negative (so LINEAR/slerp
    interpolation between keyframes takes the short arc). The first frame gets w >= 0."""
    q = np.array(q, dtype=np.float64, copy=True)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    if len(q) == 0:
        return q
    # Flipping q[t-1] flips the sign of its dot with q[t], so frame t's sign is the first frame's
    # times the running product of the raw neighbour dots' signs (a zero dot keeps the sign).
    step = np.where((q[1:] * q[:-1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)  # (F-1, ..., 1)
    first = np.where(q[:1, ..., 3:4] < 0, -1.0, 1.0)
    return q * np.concatenate([first, first * np.cumprod(step, axis=0)])


def node_local_rotations(motion: Motion, bind_quat: np.ndarray) -> np.ndarray:
    """Node-local rotations (F, J, 4) [x, y, z, w], float64: q_bind * q_rel per joint and frame,
    sign-continuous along time."""
    rel = torch.as_tensor(np.asarray(motion.rotations), dtype=torch.float64)
    bind = torch.as_tensor(bind_quat, dtype=torch.float64).expand_as(rel)
    q = roma.quat_product(bind, roma.quat_normalize(rel))
    return quat_continuity(q.numpy())


def check_motions(motions: Sequence[Motion], num_joints: int) -> None:
    if not motions:
        raise ValueError("no motions to export")
    for m in motions:
        m.validate()
        if m.rotations.shape[1:] != (num_joints, 4):
            raise ValueError(f"motion rotations must be (F, {num_joints}, 4); got {m.rotations.shape}")
        if m.num_frames < 1:
            raise ValueError("a motion needs at least one frame")


def _r(x, decimals: int) -> list:
    """Rounded to `decimals`, every zero written as 0.0 (+ 0.0 turns -0.0 into 0.0): a zero's sign
    is noise of the arithmetic (slerp at weight 0 takes it from the next keyframe), and the streamed
    frames (service.runtime.stream) must give the same bytes."""
    return (np.round(np.asarray(x, dtype=np.float64), decimals) + 0.0).tolist()


# ---- the JSON builder -----------------------------------------------------------------------
def motion_to_json(
    motions: Sequence[Motion],
    body,
    rest,
    *,
    include_positions: bool = False,
    fps: float | None = None,
    decimals: int = 6,
) -> dict:
    """Motions (samples of one request: one body shape, one object) -> a JSON-ready dict.

    body: the `BodyModel`; rest: `body.rest(shape)` for the samples' shape (batch of 1).
    fps: output frame rate (None: the motions' own; otherwise each motion is resampled).
    include_positions: add world joint positions per frame, from `body.forward_kinematics`.

    Layout (arrays are nested lists rounded to `decimals`):
        {"fps", "num_frames", "duration_s", "convention",
         "skeleton": {"joints": [J names], "parents": [J ints, -1 for Root],
                      "bind_translations": [J][3], "bind_rotations": [J][4] (xyzw, local to parent)},
         "samples": [{"index", "num_frames", "root_translation": [F][3],
                      "rotations": [F][J][4] (node-local, xyzw), "positions"?: [F][J][3],
                      "object": {"name", "translation": [F][3], "rotation": [F][4]},
                      "holding": [F] of "none" | "left" | "right" | "both", "flags": [str]}]}
    """
    check_motions(motions, body.num_joints)
    if fps is not None:
        motions = [interpolate_motion(m, fps) for m in motions]
    out_fps = float(motions[0].fps)
    if any(abs(float(m.fps) - out_fps) > 1e-9 for m in motions):
        raise ValueError("all samples must share one frame rate (pass fps= to resample)")
    bind_t, bind_q = bind_local(rest)
    samples = []
    for i, m in enumerate(motions):
        rot = node_local_rotations(m, bind_q)
        sample = {
            "index": i,
            "num_frames": m.num_frames,
            "root_translation": _r(m.root_translation, decimals),
            "rotations": _r(rot, decimals),
        }
        if include_positions:
            with torch.no_grad():
                world = body.forward_kinematics(
                    rest,
                    torch.as_tensor(np.asarray(m.rotations), dtype=torch.float32)[None],
                    torch.as_tensor(np.asarray(m.root_translation), dtype=torch.float32)[None],
                )
            sample["positions"] = _r(world[0, ..., :3, 3].numpy(), decimals)
        sample["object"] = {
            "name": m.object_name,
            "translation": _r(m.object_translation, decimals),
            "rotation": _r(quat_continuity(m.object_rotation), decimals),
        }
        sample["holding"] = [HOLD_NAMES[int(h)] for h in np.asarray(m.holding)]
        sample["flags"] = list(m.flags)
        samples.append(sample)
    num_frames = max(m.num_frames for m in motions)
    return {
        "fps": out_fps,
        "num_frames": num_frames,
        "duration_s": round((num_frames - 1) / out_fps, decimals),
        "convention": dict(CONVENTION),
        "skeleton": {
            "joints": list(body.joint_names),
            "parents": list(body.parents),
            "bind_translations": _r(bind_t, decimals),
            "bind_rotations": _r(bind_q, decimals),
        },
        "samples": samples,
    }
