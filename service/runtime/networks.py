"""The bundle's networks behind numpy calls (onnxruntime sessions), and their noise.

    condition encoder: object one-hot, intent embedding, body shape, holding hands -> phi
    per frame t >= 1: arm step -> body step (+ root and contact heads), or one whole step
                      (past k frames of pose, object and root, phi, noise z) -> frame t

Noise: one numpy Generator (PCG64) per sample, spawned from the request's seed, draws that
sample's unit noise for every frame; so a request and seed give the same output bit for bit, and
sample i does not depend on how many samples were asked for.
"""

from __future__ import annotations

import numpy as np

from service.runtime.bundle import Bundle

N_ARM, N_BODY = 6, 16


def unit_noise(seeds: np.random.SeedSequence, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """(num_samples, frames, latent) float32 unit noise; sample i from the i-th stream spawned from `seeds`."""
    return np.stack([np.random.Generator(np.random.PCG64(c)).standard_normal((frames, latent), dtype=np.float32)
                     for c in seeds.spawn(num_samples)])


def sample_noise(seed: int, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """A request's noise: (num_samples, frames, latent) from SeedSequence(seed)."""
    return unit_noise(np.random.SeedSequence(int(seed)), num_samples, frames, latent)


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
        if self.decoupled:
            self._arm, self._body = s["arm_step"], s["body_step"]
        else:
            self._whole = s["whole_step"]

    @property
    def latent(self) -> int:
        return self.lat_arm + self.lat_body

    def encode(self, onehot: np.ndarray, text: np.ndarray, shape: np.ndarray, hands: np.ndarray) -> np.ndarray:
        """(B,51), (B,E), (B,6), hands (B,2) [left, right] holding at the grasp -> phi (B, P)."""
        feeds = {"object_onehot": _f32(onehot), "text_emb": _f32(text), "shape": _f32(shape)}
        if self.hands_input:
            feeds["hands"] = _f32(hands)
        return self._enc.run(["phi"], feeds)[0]

    def step(self, phi, past_pose, past_obj, past_root, z):
        """One frame: past_pose (B,k,22,6) [arms | body] -> pose (B,22,6), root (B,3), contact logits (B,2)."""
        if self.decoupled:
            arm = self._arm.run(["arm"], {"phi": phi, "past_arm": np.ascontiguousarray(past_pose[:, :, :N_ARM]),
                                          "past_obj": past_obj, "z": np.ascontiguousarray(z[:, :self.lat_arm])})[0]
            body, root, logits = self._body.run(
                ["body", "root", "contact_logits"],
                {"phi": phi, "past_body": np.ascontiguousarray(past_pose[:, :, N_ARM:]), "arm": arm,
                 "past_obj": past_obj, "past_root": past_root, "z": np.ascontiguousarray(z[:, self.lat_arm:])})
            return np.concatenate([arm, body], 1), root, logits
        pose, root, logits = self._whole.run(["pose", "root", "contact_logits"],
                                             {"phi": phi, "past_pose": past_pose, "past_obj": past_obj,
                                              "past_root": past_root, "z": np.ascontiguousarray(z)})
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
        noise = _f32(noise)
        if self.decoupled:
            arm_h, body_h = hist(pose0[:, :N_ARM]), hist(pose0[:, N_ARM:])
            if past is not None:
                arm_h[:, :pad], body_h[:, :pad] = past[0][:, :, :N_ARM], past[0][:, :, N_ARM:]
            z_arm = np.ascontiguousarray(noise[..., :la].transpose(1, 0, 2))
            z_body = np.ascontiguousarray(noise[..., la:].transpose(1, 0, 2))
            arm_run, body_run = _runner(self._arm, ["arm"]), _runner(self._body, ["body", "root", "contact_logits"])
        else:
            pose_h = hist(pose0)
            if past is not None:
                pose_h[:, :pad] = past[0]
            z_all = np.ascontiguousarray(noise.transpose(1, 0, 2))
            whole_run = _runner(self._whole, ["pose", "root", "contact_logits"])
        for t in range(1, n_frames):
            past = slice(t - 1, t - 1 + k)
            now = t + pad
            past_obj, past_root = obj_h[:, past], root_h[:, past]
            if self.decoupled:
                arm = arm_run({"phi": phi, "past_arm": arm_h[:, past], "past_obj": past_obj, "z": z_arm[t - 1]})[0]
                body, r, c = body_run({"phi": phi, "past_body": body_h[:, past], "arm": arm, "past_obj": past_obj,
                                       "past_root": past_root, "z": z_body[t - 1]})
                arm_h[:, now], body_h[:, now] = arm, body
            else:
                p, r, c = whole_run({"phi": phi, "past_pose": pose_h[:, past], "past_obj": past_obj,
                                     "past_root": past_root, "z": z_all[t - 1]})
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


def _f32(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)
