"""Fabricate a tiny, fake SMPL-X model file in SMPL-X's exact `.npz` layout (for tests only).

The real SMPL-X files are under SMPL-X's licence and are never downloaded, committed or needed.
This writes every key a real `SMPLX_*.npz` (v1.1) holds, with the same dtypes and array ranks,
and the real 55-joint kinematic tree, but a made-up body: an axis-aligned box of 8 vertices
around each joint of a plausible skeleton (440 vertices, 660 faces), seeded random shape and
expression directions (300 + 100, as in the v1.1 release), zero pose correctives, and seeded
random linear-blend weights over each vertex's own joint, its parent and one other joint.

Deterministic: the same seed gives byte-identical files. `python tests/fixtures_smplx.py OUT.npz`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

# SMPL-X's kinematic tree (kintree_table[0], root first), joint order as smplx.joint_names.
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
    20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53,
)
NUM_JOINTS = 55
NUM_SHAPE, NUM_EXPRESSION = 300, 100  # shapedirs' last axis: betas then expression dirs
NUM_POSE_BASIS = (NUM_JOINTS - 1) * 9  # 486
UINT32_MINUS_ONE = 4294967295  # how the real files write the root's parent

# Rest joint positions (metres, +Y up, facing +Z, the subject's left at +X), roughly SMPL-X's.
_BODY = {
    0: (0.003, -0.35, 0.012),  # pelvis (SMPL-X's pelvis is not at the origin)
    1: (0.06, -0.44, 0.0), 2: (-0.06, -0.44, 0.0), 3: (0.0, -0.24, -0.01),
    4: (0.11, -0.82, 0.0), 5: (-0.11, -0.82, 0.0), 6: (0.0, -0.11, 0.02),
    7: (0.09, -1.22, -0.04), 8: (-0.09, -1.22, -0.04), 9: (0.0, -0.05, 0.02),
    10: (0.12, -1.28, 0.08), 11: (-0.12, -1.28, 0.08), 12: (0.0, 0.16, -0.02),
    13: (0.08, 0.08, -0.01), 14: (-0.08, 0.08, -0.01), 15: (0.0, 0.24, 0.03),
    16: (0.17, 0.11, -0.02), 17: (-0.17, 0.11, -0.02), 18: (0.43, 0.09, -0.04),
    19: (-0.43, 0.09, -0.04), 20: (0.68, 0.09, -0.03), 21: (-0.68, 0.09, -0.03),
    22: (0.0, 0.20, 0.05), 23: (0.03, 0.29, 0.09), 24: (-0.03, 0.29, 0.09),
}
# Per finger (index, middle, pinky, ring, thumb): first joint's offset from the wrist (left hand).
_FINGERS = ((0.09, 0.0, 0.03), (0.095, 0.0, 0.01), (0.08, 0.0, -0.03), (0.09, 0.0, -0.01),
            (0.03, -0.02, 0.04))
_BOX = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
# 12 triangles of a box whose corners are indexed as in _BOX (bit 2: x, bit 1: y, bit 0: z).
_BOX_FACES = np.array([
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
])


def joint_positions() -> np.ndarray:
    """(55, 3) rest joint locations of the fabricated skeleton."""
    pos = np.zeros((NUM_JOINTS, 3))
    for j, p in _BODY.items():
        pos[j] = p
    for side, wrist, first in ((1.0, 20, 25), (-1.0, 21, 40)):
        for f, off in enumerate(_FINGERS):
            step = np.array([0.03, -0.01, 0.02]) if f == 4 else np.array([0.03, 0.0, 0.0])
            base = pos[wrist] + np.array(off) * [side, 1, 1]
            for k in range(3):
                pos[first + 3 * f + k] = base + k * step * [side, 1, 1]
    return pos


def _half_size(j: int) -> float:
    return 0.006 if j >= 25 else 0.012 if j in (22, 23, 24) else 0.03


def fabricate_smplx_arrays(seed: int = 0) -> dict[str, np.ndarray]:
    """All the arrays of a tiny SMPL-X-layout model, keyed as in the real `.npz`."""
    rng = np.random.default_rng(seed)
    joints = joint_positions()
    n_v = 8 * NUM_JOINTS
    v_template = np.concatenate([joints[j] + _half_size(j) * _BOX for j in range(NUM_JOINTS)])
    faces = np.concatenate([_BOX_FACES + 8 * j for j in range(NUM_JOINTS)]).astype(np.uint32)

    # Smooth-ish shape directions: per component a random affine field plus a little noise.
    n_dirs = NUM_SHAPE + NUM_EXPRESSION
    lin = rng.normal(0.0, 0.02, size=(3, 3, n_dirs))
    shapedirs = np.einsum("vi,ikl->vkl", v_template, lin)
    shapedirs += rng.normal(0.0, 0.002, size=(n_v, 3, n_dirs))
    shapedirs[..., 10:] *= 0.2  # later components matter less, as in a PCA basis

    j_regressor = np.zeros((NUM_JOINTS, n_v))
    weights = np.zeros((n_v, NUM_JOINTS))
    for j in range(NUM_JOINTS):
        rows = slice(8 * j, 8 * j + 8)
        j_regressor[j, rows] = 1.0 / 8.0
        if PARENTS[j] < 0:
            weights[rows, j] = 1.0
            continue
        own = rng.uniform(0.5, 0.9, size=8)
        par = (1.0 - own) * rng.uniform(0.4, 1.0, size=8)
        other = rng.integers(0, NUM_JOINTS, size=8)
        weights[rows, j] += own
        weights[rows, PARENTS[j]] += par
        weights[np.arange(8 * j, 8 * j + 8), other] += 1.0 - own - par

    kintree = np.stack([np.array(PARENTS, dtype=np.int64), np.arange(NUM_JOINTS)])
    kintree[0, 0] = UINT32_MINUS_ONE

    def hand_components() -> np.ndarray:
        q, _ = np.linalg.qr(rng.normal(size=(45, 45)))
        return q.T.copy()

    n_f = faces.shape[0]
    lmk_bary = rng.dirichlet(np.ones(3), size=51)
    dyn_bary = rng.dirichlet(np.ones(3), size=(79, 17))
    vt = rng.uniform(0.0, 1.0, size=(n_v, 2))
    names = [f"joint_{j}" for j in range(NUM_JOINTS)]
    return {
        "hands_componentsl": hand_components(),
        "ft": faces.copy(),
        "lmk_faces_idx": rng.integers(0, n_f, size=51).astype(np.uint32),
        "J_regressor": j_regressor,
        "hands_componentsr": hand_components(),
        "kintree_table": kintree,
        "hands_coeffsr": rng.normal(0.0, 0.3, size=(8, 45)),
        "joint2num": np.array({n: j for j, n in enumerate(names)}, dtype=object),
        "hands_meanl": rng.normal(0.0, 0.15, size=45),
        "lmk_bary_coords": lmk_bary,
        "weights": weights,
        "posedirs": np.zeros((n_v, 3, NUM_POSE_BASIS)),
        "dynamic_lmk_faces_idx": rng.integers(0, n_f, size=(79, 17)).astype(np.int64),
        "part2num": np.array({n: j for j, n in enumerate(names)}, dtype=object),
        "vt": vt,
        "hands_meanr": rng.normal(0.0, 0.15, size=45),
        "dynamic_lmk_bary_coords": dyn_bary,
        "v_template": v_template,
        "hands_coeffsl": rng.normal(0.0, 0.3, size=(8, 45)),
        "f": faces,
        "shapedirs": shapedirs,
    }


def write_tiny_smplx(path: Path | str, seed: int = 0, drop: tuple[str, ...] = ()) -> Path:
    """Write the fabricated model to `path` (an `.npz`), leaving out the keys in `drop`."""
    path = Path(path)
    arrays = {k: v for k, v in fabricate_smplx_arrays(seed).items() if k not in drop}
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:  # a file object keeps np.savez from appending ".npz"
        np.savez(fh, **arrays)
    return path


if __name__ == "__main__":
    out = write_tiny_smplx(sys.argv[1] if len(sys.argv) > 1 else "tiny_smplx.npz")
    print(out)
