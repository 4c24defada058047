"""The bundle's networks behind numpy calls (onnxruntime sessions), and their noise.

    condition encoder: object one-hot, intent embedding, body shape, holding hands -> phi
    per frame t >= 1: arm step -> body step (+ root and contact heads), or one whole step
                      (past k frames of pose, object and root, phi, noise z, the frame's progress
                      through the intent) -> frame t

Classifier-free guidance (bundles whose manifest has `guidance.scale` w != 1, trained with some
takes' intent embedding zeroed): every step runs twice in one batch, with the intent and with the
zero embedding ("no intent"), on the same past and noise, and takes
    out = out_none + w * (out_intent - out_none)
(rotations re-orthonormalised); the guided frame is the past of both. w > 1 moves each frame away
from what the object and body alone would do, toward what the intent does.

Noise: one numpy Generator (PCG64) per sample, spawned from the request's seed, draws that
sample's unit noise for every frame; so a request and seed give the same output bit for bit, and
sample i does not depend on how many samples were asked for. Bundles whose manifest has
`noise_scale.scale` s (`imos export --noise-scale`, chosen on validation) feed s x that noise to the
steps: with s < 1 the samples stay nearer the prior's mean (the truncation trick), more typical of
the intent and less spread.
"""

from __future__ import annotations

import numpy as np

from service.body.rotations import matrix_to_rot6d_np, rot6d_to_matrix_np
from service.runtime.bundle import Bundle

N_ARM, N_BODY = 6, 16


def unit_noise(seeds: np.random.SeedSequence, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """(num_samples, frames, latent) float32 unit noise; sample i from the i-th stream spawned from `seeds`."""
    return np.stack([np.random.Generator(np.random.PCG64(c)).standard_normal((frames, latent), dtype=np.float32)
                     for c in seeds.spawn(num_samples)])


def sample_noise(seed: int, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """A request's noise: (num_samples, frames, latent) from SeedSequence(seed)."""
    return unit_noise(np.random.SeedSequence(int(seed)), num_samples, frames, latent)


def keyframe_progress(t: int, n_keyframes: int) -> float:
    """Where keyframe t sits in an intent the networks learned over `n_keyframes` keyframes (the
    bundle's T): 0 at the grasp frame, 1 at the last; a longer request holds 1 after it (the intent
    is done at its learned pace, then held), and a chained segment counts from its own frame 0."""
    return min(t, n_keyframes - 1) / (n_keyframes - 1)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class Networks:
    """The bundle's graphs behind numpy calls; all arrays float32, batch first."""

    def __init__(self, bundle: Bundle) -> None:
        m = bundle.manifest
        self.k, self.T = int(m["k"]), int(m["T"])
        self.lat_arm, self.lat_body = int(m["latent"]["arm"]), int(m["latent"]["body"])
        self.decoupled = bundle.decoupled
        s = bundle.sessions
        self._enc = s["condition_encoder"]
        # Bundles since the holding hands joined the condition take them as an input.
        self.hands_input = "hands" in m["graphs"]["condition_encoder"]["inputs"]
        # Bundles since the steps see the frame's progress through the intent take it as an input.
        step_graph = m["graphs"]["arm_step" if self.decoupled else "whole_step"]
        self.phase_input = "progress" in step_graph["inputs"]
        self.guidance = float(m.get("guidance", {}).get("scale", 1.0))  # 1: the intent's output alone
        self.noise_scale = float(m.get("noise_scale", {}).get("scale", 1.0))  # 1: the unit noise as drawn
        if self.decoupled:
            self._arm, self._body = s["arm_step"], s["body_step"]
        else:
            self._whole = s["whole_step"]

    @property
    def latent(self) -> int:
        return self.lat_arm + self.lat_body

    def encode(self, onehot: np.ndarray, text: np.ndarray, shape: np.ndarray, hands: np.ndarray) -> np.ndarray:
        """(B,51), (B,E), (B,6), hands (B,2) [left, right] holding at the grasp -> phi (B, P); with
        guidance phi (B, 2, P): [:, 0] with the intent, [:, 1] with none (the zero embedding)."""
        if self.guidance != 1.0:
            both = [np.concatenate([x, x]) for x in (onehot, text, shape, hands)]
            both[1][len(text):] = 0.0
            phi = self.encode_one(*both)
            return np.ascontiguousarray(np.stack([phi[:len(text)], phi[len(text):]], 1))
        return self.encode_one(onehot, text, shape, hands)

    def encode_one(self, onehot, text, shape, hands) -> np.ndarray:
        feeds = {"object_onehot": _f32(onehot), "text_emb": _f32(text), "shape": _f32(shape)}
        if self.hands_input:
            feeds["hands"] = _f32(hands)
        return self._enc.run(["phi"], feeds)[0]

    def progress(self, t: int, batch: int) -> dict[str, np.ndarray]:
        """The `progress` feed of frame t, (B, 1), for bundles whose steps take it; else no feed."""
        if not self.phase_input:
            return {}
        return {"progress": np.full((batch, 1), keyframe_progress(t, self.T), np.float32)}

    def scaled_noise(self, noise) -> np.ndarray:
        """The noise the step graphs get: the bundle's noise scale x the unit noise (float32)."""
        return _f32(noise) if self.noise_scale == 1.0 else _f32(noise * np.float32(self.noise_scale))

    def step(self, phi, past_pose, past_obj, past_root, z, t: int):
        """Frame t: past_pose (B,k,22,6) [arms | body] -> pose (B,22,6), root (B,3), contact logits (B,2).
        z (B, latent): the unit noise (scaled by the bundle's noise scale, as in rollout)."""
        prog = self.progress(t, phi.shape[0])
        z = self.scaled_noise(z)
        if self.decoupled:
            arm = self._arm.run(["arm"], {"phi": phi, "past_arm": np.ascontiguousarray(past_pose[:, :, :N_ARM]),
                                          "past_obj": past_obj, "z": np.ascontiguousarray(z[:, :self.lat_arm]),
                                          **prog})[0]
            body, root, logits = self._body.run(
                ["body", "root", "contact_logits"],
                {"phi": phi, "past_body": np.ascontiguousarray(past_pose[:, :, N_ARM:]), "arm": arm,
                 "past_obj": past_obj, "past_root": past_root, "z": np.ascontiguousarray(z[:, self.lat_arm:]),
                 **prog})
            return np.concatenate([arm, body], 1), root, logits
        pose, root, logits = self._whole.run(["pose", "root", "contact_logits"],
                                             {"phi": phi, "past_pose": past_pose, "past_obj": past_obj,
                                              "past_root": past_root, "z": np.ascontiguousarray(z), **prog})
        return pose, root, logits

    def rollout(self, phi, pose0, root0, obj0, noise, n_frames: int, obj_traj=None, object_fn=None,
                contact0=None, past=None) -> dict[str, np.ndarray]:
        """Frames 0..n_frames-1 from the grasp frame: pose0 (B,22,6), root0 (B,3), obj0 (B,9) canonical.
        noise (B, n_frames-1, latent). The object at frame t >= 1 is obj_traj[:, t] (teacher-forced),
        else object_fn(t, pose_t, root_t, logits_t) -> (B, 9), else it stays where it was.
        past: the k-1 frames before frame 0, (pose (B,k-1,22,6), root (B,k-1,3), obj (B,k-1,9)), for a
        segment that continues a motion (service/runtime/chain.py); None: frame 0 repeated.
        Returns pose (B,F,22,6), root (B,F,3), contact logits (B,F,2), obj (B,F,9)."""
        b, k, la = phi.shape[0], self.k, self.lat_arm
        # Histories padded in front with k-1 copies of frame 0 (the grasp standing in for the frames
        # before it, as in training): frame t sits at t + k - 1 and its past is one slice.
        pad = k - 1
        hist = lambda x0: np.repeat(_f32(x0)[:, None], pad + n_frames, 1)  # noqa: E731
        root_h, obj_h = hist(root0), hist(obj0)
        if past is not None:
            root_h[:, :pad], obj_h[:, :pad] = past[1], past[2]
        contact = np.zeros((b, n_frames, 2), np.float32)
        if contact0 is not None:
            contact[:, 0] = contact0
        phi = _f32(phi)
        noise = self.scaled_noise(noise)
        guided = phi.ndim == 3  # (B, 2, P): classifier-free guidance (encode)
        if guided:
            phi = np.ascontiguousarray(np.concatenate([phi[:, 0], phi[:, 1]]))  # (2B, P)
        if self.decoupled:
            arm_h, body_h = hist(pose0[:, :N_ARM]), hist(pose0[:, N_ARM:])
            if past is not None:
                arm_h[:, :pad], body_h[:, :pad] = past[0][:, :, :N_ARM], past[0][:, :, N_ARM:]
            z_arm = np.ascontiguousarray(noise[..., :la].transpose(1, 0, 2))
            z_body = np.ascontiguousarray(noise[..., la:].transpose(1, 0, 2))
            arm_run, body_run = _runner(self._arm, ["arm"]), _runner(self._body, ["body", "root", "contact_logits"])
            if guided:
                arm_run, body_run = _guided(arm_run, self.guidance, (True,)), _guided(body_run, self.guidance,
                                                                                       (True, False, False))
        else:
            pose_h = hist(pose0)
            if past is not None:
                pose_h[:, :pad] = past[0]
            z_all = np.ascontiguousarray(noise.transpose(1, 0, 2))
            whole_run = _runner(self._whole, ["pose", "root", "contact_logits"])
            if guided:
                whole_run = _guided(whole_run, self.guidance, (True, False, False))
        for t in range(1, n_frames):
            past = slice(t - 1, t - 1 + k)
            now = t + pad
            past_obj, past_root = obj_h[:, past], root_h[:, past]
            prog = self.progress(t, b)
            if self.decoupled:
                arm = arm_run({"phi": phi, "past_arm": arm_h[:, past], "past_obj": past_obj, "z": z_arm[t - 1],
                               **prog})[0]
                body, r, c = body_run({"phi": phi, "past_body": body_h[:, past], "arm": arm, "past_obj": past_obj,
                                       "past_root": past_root, "z": z_body[t - 1], **prog})
                arm_h[:, now], body_h[:, now] = arm, body
            else:
                p, r, c = whole_run({"phi": phi, "past_pose": pose_h[:, past], "past_obj": past_obj,
                                     "past_root": past_root, "z": z_all[t - 1], **prog})
                pose_h[:, now] = p
            root_h[:, now], contact[:, t] = r, c
            if obj_traj is not None:
                obj_h[:, now] = obj_traj[:, t]
            elif object_fn is not None:
                obj_h[:, now] = object_fn(t, np.concatenate([arm, body], 1) if self.decoupled else p, r, c)
            else:
                obj_h[:, now] = obj_h[:, now - 1]
        pose = np.concatenate([arm_h, body_h], 2)[:, pad:] if self.decoupled else pose_h[:, pad:]
        return {"pose": pose, "root": root_h[:, pad:], "contact": contact, "obj": obj_h[:, pad:]}


def _runner(session, outputs: list[str]):
    """feeds -> outputs. The inference session's own binding when it has one: it skips the Python
    wrapper's per-call input validation (~40 us a call), which matters at ~30 calls a rollout; the
    graphs' inputs were checked against the manifest when the bundle was loaded."""
    inner = getattr(session, "_sess", None)
    if inner is not None and hasattr(inner, "run"):
        return lambda feeds: inner.run(outputs, feeds, None)
    return lambda feeds: session.run(outputs, feeds)


def _guided(run, scale: float, rotations: tuple[bool, ...]):
    """A step runner for classifier-free guidance: feeds whose phi is (2B, P) [intent; none] and the
    rest (B, ...) -> outputs (B, ...) = none + scale * (intent - none), 6D rotations re-orthonormalised."""

    def step(feeds):
        b = feeds["phi"].shape[0] // 2
        both = {k: v if k == "phi" else np.concatenate([v, v]) for k, v in feeds.items()}
        outs = []
        for out, is_rot in zip(run(both), rotations):
            mix = out[b:] + scale * (out[:b] - out[b:])
            outs.append(matrix_to_rot6d_np(rot6d_to_matrix_np(mix)) if is_rot else np.ascontiguousarray(mix))
        return outs

    return step


def _f32(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)
