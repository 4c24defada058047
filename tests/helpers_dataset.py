"""A tiny random keyframe dataset in the exact format of model_export.dataset, for tests and timing.

Motions are smooth and depend on the intent and object (so that a model can learn something):
each joint turns about a fixed axis by an amount that ramps over the sequence; the root sways; the
object follows the holding hand's side. Ten subjects, each with a fixed shape.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import roma
import torch

from model_export.dataset import save_meta, save_split
from service.body.rotations import matrix_to_rot6d
from service.body.skeleton import JOINT_NAMES
from service.vocabulary import INTENTS, OBJECTS


def random_split(n: int, rng: np.random.Generator, n_frames: int = 15) -> dict[str, np.ndarray]:
    j = len(JOINT_NAMES)
    intent = rng.integers(0, len(INTENTS), n)
    obj = rng.integers(0, len(OBJECTS), n)
    subject = rng.integers(1, 11, n)
    subj_rng = np.random.default_rng(1234)
    subject_shapes = subj_rng.uniform(0.2, 0.8, (10, 6))
    shape = subject_shapes[subject - 1]
    # per-intent axes and amplitudes; a minimum-jerk-like ramp over the frames
    intent_axes = np.random.default_rng(99).normal(0, 0.4, (len(INTENTS), j, 3))
    ramp = np.sin(np.linspace(0, np.pi, n_frames)) ** 2  # (T,)
    rotvec = (intent_axes[intent][:, None] * ramp[None, :, None, None]
              + rng.normal(0, 0.05, (n, 1, j, 3)) + rng.normal(0, 0.01, (n, n_frames, j, 3)))
    rotvec[:, :, 0] = 0.0  # Root's rotation is identity
    rot6d = matrix_to_rot6d(roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float32))).numpy()
    root = np.zeros((n, n_frames, 3), np.float32)
    root[..., 0] = rng.normal(0, 0.3, (n, 1))
    root[..., 2] = rng.normal(0, 0.3, (n, 1))
    root[..., 1] = -0.05 * ramp[None] * (intent[:, None] % 3)
    hands = np.zeros((n, 2), np.float32)
    hands[np.arange(n), rng.integers(0, 2, n)] = 1.0
    side = np.where(hands[:, 0] > 0, 0.2, -0.2)
    obj_transl = root + np.stack([side[:, None] + 0 * ramp, 0.8 + 0.3 * ramp[None].repeat(n, 0),
                                  0.4 + 0 * ramp[None].repeat(n, 0)], -1)
    obj_rv = np.zeros((n, n_frames, 3), np.float32)
    obj_rv[..., 1] = ramp[None] * (obj[:, None] % 5) * 0.3
    obj_rot6d = matrix_to_rot6d(roma.rotvec_to_rotmat(torch.as_tensor(obj_rv))).numpy()
    contact = np.repeat(hands[:, None], n_frames, 1)
    return {
        "rot6d": rot6d.astype(np.float32), "root_transl": root.astype(np.float32),
        "obj_transl": obj_transl.astype(np.float32), "obj_rot6d": obj_rot6d.astype(np.float32),
        "contact": contact.astype(np.float32), "shape": shape.astype(np.float32),
        "intent": intent.astype(np.int64), "object": obj.astype(np.int64),
        "subject": subject.astype(np.int64), "fps": np.full(n, 10.0, np.float32), "hands": hands,
    }


def write_random_dataset(folder: Path, n: int = 40, seed: int = 0, n_frames: int = 15,
                         n_val: int | None = None) -> Path:
    """Writes train (n), val and test (n_val, default n // 4) splits and meta.json; returns the folder."""
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    n_val = max(n // 4, 4) if n_val is None else n_val
    for split, size in (("train", n), ("val", n_val), ("test", n_val)):
        save_split(folder, split, random_split(size, rng, n_frames))
    save_meta(folder, {
        "intents": list(INTENTS), "objects": list(OBJECTS), "joint_names": list(JOINT_NAMES),
        "body_model": "anny", "rig": "game_engine", "T": n_frames, "k": 4, "fps": 10.0,
        "source": {"generator": "tests.helpers_dataset", "seed": seed},
    })
    return folder


if __name__ == "__main__":
    import sys

    # python tests/helpers_dataset.py OUT [N_TRAIN [N_VAL]]
    write_random_dataset(Path(sys.argv[1]), n=int(sys.argv[2]) if len(sys.argv) > 2 else 40,
                         n_val=int(sys.argv[3]) if len(sys.argv) > 3 else None)
