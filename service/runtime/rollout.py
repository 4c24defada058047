"""The roll-out: keyframes 1 .. n-1 after frame 0, the networks frame by frame
(service/runtime/networks.py), each frame completed in the world frame by forward kinematics and
the object tracker (service/runtime/tracking.py). A single request (`Synthesizer.generate`) and
each continuing segment of a chain (service/runtime/chain.py) roll out through `roll_out`.

    frame t of the networks (canonical: arms and body 6D, root, contact logits)
      -> rotations at t (fingers carried from t-1), root + offset  (world frame)
      -> forward kinematics of the chains the tracker and the two-hand grip read
      -> tracker: object pose, fingers, holding hands; the two-hand grip re-solves the arms
      -> keyframe t final (emit), the object's canonical pose fed to frame t+1

The canonical frame is frame 0's root at the horizontal origin (training's convention); offset is
that root's horizontal part, per sample.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from service.body.rotations import matrix_to_rot6d_np, rot6d_to_matrix_np
from service.runtime.networks import sigmoid

SWITCH_FLAG = "switched_hand@"  # the tracker's flag, numbered from its start: renumbered from `first`


@dataclass
class Frame:
    """One keyframe of every sample, world frame, before in_place."""

    rot: np.ndarray  # (B, J, 3, 3) local rotations relative to rest
    root: np.ndarray  # (B, 3)
    obj: np.ndarray  # (B, 4, 4) object -> world
    holding: np.ndarray  # (B, 2) bool [left, right]


def canonical_object(pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Object poses (..., 4, 4) world -> (..., 9) canonical [translation - offset, 6D]."""
    return np.concatenate([pose[..., :3, 3] - offset, matrix_to_rot6d_np(pose[..., :3, :3])], -1)


def roll_out(synth, rest, tracker, state, grip, phi: np.ndarray, noise: np.ndarray, frame0: Frame, flags, *,
             history: list[Frame] | None = None, first: int = 0, emit=None) -> tuple[Frame, dict[str, float]]:
    """Keyframes 0 .. n-1 (n = noise frames + 1) from frame0, as arrays (B, F, ...) in a Frame.

    tracker, state: the object tracker started at frame 0; grip: the two-hand grip or None;
    phi (B, P) the condition; noise (B, n-1, latent); flags: one list per sample, extended in place;
    history: the k-1 keyframes before frame 0 (a chain's), None: frame 0 stands in for them;
    first: frame 0's index in the motion (flags and emit count from it); emit(first + t, rot, root,
    object_pose, holding) gets keyframe t >= 1 as soon as it is final (views, read-only).
    Returns the keyframes and the stage timings (ms)."""
    net, body = synth.networks, synth.body
    pose_idx, fingers = synth._pose_idx, synth._finger_idx
    n = noise.shape[1] + 1
    keys = Frame(*(np.repeat(a[:, None], n, 1) for a in (frame0.rot, frame0.root, frame0.obj, frame0.holding)))
    offset = frame0.root * np.array([1.0, 0.0, 1.0], np.float32)  # (B, 3)
    chain = body.chain_closure(list(tracker.world_joints) + synth._arm_joints)
    stage = {"networks": 0.0, "fk": 0.0, "optimizer": 0.0}
    clock = [time.perf_counter()]

    def object_fn(t, pose_t, root_t, logits_t):
        t1 = time.perf_counter()
        stage["networks"] += t1 - clock[0]
        rot = keys.rot[:, t]
        rot[:, fingers] = keys.rot[:, t - 1][:, fingers]
        rot[:, pose_idx] = rot6d_to_matrix_np(pose_t)
        keys.root[:, t] = root_t + offset
        world = torch.from_numpy(body.forward_kinematics_chain(rest, rot, keys.root[:, t], chain))
        t2 = time.perf_counter()
        res = tracker.step(state, world, torch.from_numpy(sigmoid(logits_t.astype(np.float64))))
        pose_now = res.object_pose.numpy()
        keys.obj[:, t] = pose_now
        rot[:, fingers] = res.fingers.numpy()
        keys.holding[:, t] = res.holding.numpy()
        if grip is not None:  # keep both hands on a two-handed object
            rot[:] = grip(world, res.object_pose, res.holding, rot)
        for mine, new in zip(flags, res.flags):
            for f in new:
                f = f"{SWITCH_FLAG}{int(f[len(SWITCH_FLAG):]) + first}" if f.startswith(SWITCH_FLAG) else f
                if f not in mine:
                    mine.append(f)
        t3 = time.perf_counter()
        stage["fk"] += t2 - t1
        stage["optimizer"] += t3 - t2
        if emit is not None:  # keyframe t is final (the stream's time is in no stage)
            emit(first + t, rot, keys.root[:, t], keys.obj[:, t], keys.holding[:, t])
        clock[0] = time.perf_counter()
        return canonical_object(pose_now, offset)

    past = None
    if history:  # (B, k-1, ...) canonical, as frame 0
        h = Frame(*(np.stack(a, 1) for a in zip(*((f.rot, f.root, f.obj, f.holding) for f in history))))
        past = (matrix_to_rot6d_np(h.rot[:, :, pose_idx]), h.root - offset[:, None], canonical_object(h.obj, offset[:, None]))
    net.rollout(phi, matrix_to_rot6d_np(frame0.rot[:, pose_idx]), frame0.root - offset,
                canonical_object(frame0.obj, offset), noise, n, object_fn=object_fn,
                contact0=frame0.holding.astype(np.float32), past=past)
    stage["networks"] += time.perf_counter() - clock[0]
    return keys, {f"{k}_ms": 1000 * v for k, v in stage.items()}
