"""The keyframe dataset contract (docs/ARCHITECTURE.md, "Keyframe dataset"): what every data source
writes and training reads.

A dataset folder holds `meta.json` and one `.npz` per split (`train`, `val`, `test`) with arrays
over N sequences of T keyframes and J joints (all in the public frame):

    rot6d        [N, T, J, 6]  local joint rotations relative to rest (6D, service.body.rotations)
    root_transl  [N, T, 3]     world position of the Root joint
    obj_transl   [N, T, 3]     object frame origin in the world
    obj_rot6d    [N, T, 6]     object rotation (object frame -> world), 6D
    contact      [N, T, 2]     1 where the left / right hand holds the object
    shape        [N, S]        body shape parameters
    intent       [N]           index into meta["intents"]
    object       [N]           index into meta["objects"]
    subject      [N]           subject number (1..10)
    fps          [N]           keyframe rate
    hands        [N, 2]        which hands grasp at frame 0 (left, right)

Frame 0 is the moment of grasp: object at rest on the table, upright. Full-rate motions (for
evaluation) sit beside it as `<split>_full.npz`, padded to the longest, with `length [N]`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

SPLITS = ("train", "val", "test")
KEYFRAME_ARRAYS = ("rot6d", "root_transl", "obj_transl", "obj_rot6d", "contact", "shape",
                   "intent", "object", "subject", "fps", "hands")


def save_split(folder: Path, split: str, arrays: dict[str, np.ndarray], full: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / (f"{split}_full.npz" if full else f"{split}.npz")
    np.savez_compressed(path, **arrays)
    return path


def load_split(folder: Path, split: str, full: bool = False) -> dict[str, np.ndarray]:
    path = Path(folder) / (f"{split}_full.npz" if full else f"{split}.npz")
    if not path.exists():
        raise FileNotFoundError(f"no {split} split at {path}")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    if not full:
        missing = set(KEYFRAME_ARRAYS) - set(arrays)
        if missing:
            raise ValueError(f"{path} lacks arrays {sorted(missing)}")
    return arrays


def grasp_start_takes(key: dict[str, np.ndarray]) -> np.ndarray:
    """The indices of a split's takes that start at a grasp: not the chained ones (`lead` >= 0,
    `imos data synth --chained-fraction`), which start where another intent left the body, a start
    no request can ask for. Validation, evaluation and retrieval use only these."""
    n = len(key["intent"])
    return np.flatnonzero(key["lead"] < 0) if "lead" in key else np.arange(n)


def save_meta(folder: Path, meta: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))


def load_meta(folder: Path) -> dict:
    return json.loads((Path(folder) / "meta.json").read_text())
