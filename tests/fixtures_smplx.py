"""Fabricate a tiny, fake SMPL-X model file in SMPL-X's exact `.npz` layout (for tests only).

The real SMPL-X files are under SMPL-X's licence and are never downloaded, committed or needed.
This writes every key a real `SMPLX_*.npz` holds, with the same dtypes, array ranks and vertex
count (10,475, so SMPL-X's own keypoint vertex ids are valid), and the real 55-joint kinematic
tree, but a made-up body: a T-posed mannequin of axis-aligned boxes, one per bone (gridded so
the palms, face and chest have skin to find landmarks on), each rigidly skinned to its joint; a
small cube at every joint that `J_regressor` averages (so the rest joints are exact); the
vertices at SMPL-X's keypoint ids (`smplx.vertex_ids`: nose, eyes, ears, fingertips, toes,
heels) placed where those features are on a person; the rest of the 10,475 vertices a strip of
small triangles inside the pelvis. 10 shape + 10 expression directions (the v1.0 layout; v1.1
has 300 + 100): beta_0 stretches the body's height, beta_1 its width, beta_2 its depth, the rest
small seeded affine fields. Zero pose correctives (stored compressed, as zeros).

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
NUM_VERTICES = 10475  # SMPL-X's
NUM_SHAPE, NUM_EXPRESSION = 10, 10  # shapedirs' last axis: betas then expression dirs (v1.0)
NUM_POSE_BASIS = (NUM_JOINTS - 1) * 9  # 486
UINT32_MINUS_ONE = 4294967295  # how the real files write the root's parent

# Rest joint positions (metres, +Y up, facing +Z, the subject's left at +X), roughly SMPL-X's T-pose.
_BODY = {
    0: (0.003, -0.35, 0.012),  # pelvis (SMPL-X's pelvis is not at the origin)
    1: (0.06, -0.44, 0.0), 2: (-0.06, -0.44, 0.0), 3: (0.0, -0.24, -0.01),
    4: (0.11, -0.82, 0.0), 5: (-0.11, -0.82, 0.0), 6: (0.0, -0.11, 0.02),
    7: (0.09, -1.22, -0.04), 8: (-0.09, -1.22, -0.04), 9: (0.0, -0.05, 0.02),
    10: (0.10, -1.29, 0.08), 11: (-0.10, -1.29, 0.08), 12: (0.0, 0.16, -0.02),
    13: (0.08, 0.08, -0.01), 14: (-0.08, 0.08, -0.01), 15: (0.0, 0.24, 0.0),
    16: (0.17, 0.11, -0.02), 17: (-0.17, 0.11, -0.02), 18: (0.43, 0.09, -0.04),
    19: (-0.43, 0.09, -0.04), 20: (0.68, 0.09, -0.03), 21: (-0.68, 0.09, -0.03),
    22: (0.0, 0.24, 0.05), 23: (0.032, 0.33, 0.09), 24: (-0.032, 0.33, 0.09),
}
# Per finger in SMPL-X order (index, middle, pinky, ring, thumb): first joint's offset from the
# left wrist, and the step to the next joint.
_FINGERS = ((0.09, 0.0, 0.03), (0.095, 0.0, 0.0), (0.08, 0.0, -0.04), (0.09, 0.0, -0.02),
            (0.03, -0.015, 0.045))
_STEP = {0: (0.03, 0.0, 0.0), 4: (0.025, -0.008, 0.018)}
_BOX = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
_BOX_FACES = np.array([
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
])
HEAD_FRONT_Z = 0.11
NOSE = (0.0, 0.30, HEAD_FRONT_Z + 0.015)


def joint_positions() -> np.ndarray:
    """(55, 3) rest joint locations of the fabricated skeleton."""
    pos = np.zeros((NUM_JOINTS, 3))
    for j, p in _BODY.items():
        pos[j] = p
    for side, wrist, first in ((1.0, 20, 25), (-1.0, 21, 40)):
        for f, off in enumerate(_FINGERS):
            base = pos[wrist] + np.array(off) * [side, 1, 1]
            for k in range(3):
                pos[first + 3 * f + k] = base + k * finger_step(f) * [side, 1, 1]
    return pos


def finger_step(f: int) -> np.ndarray:
    return np.array(_STEP.get(f, _STEP[0]))


class _Mesh:
    """Vertices, faces and each vertex's joint, built piece by piece."""

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.joint: list[np.ndarray] = []
        self.n = 0

    def add(self, verts: np.ndarray, faces: np.ndarray, joint: int) -> int:
        start = self.n
        self.verts.append(verts)
        self.faces.append(faces + start)
        self.joint.append(np.full(len(verts), joint))
        self.n += len(verts)
        return start

    def box(self, lo, hi, joint: int, n: int = 2) -> int:
        """A box gridded with n points per edge, its faces outward."""
        verts, faces = gridded_box(np.asarray(lo, float), np.asarray(hi, float), n)
        return self.add(verts, faces, joint)

    def triangle(self, p, joint: int, size: float = 0.002) -> int:
        """A tiny triangle whose first vertex is exactly p; returns that vertex's index."""
        p = np.asarray(p, float)
        verts = np.stack([p, p + [size, 0, 0], p + [0, size, 0]])
        return self.add(verts, np.array([[0, 1, 2]]), joint)


def gridded_box(lo: np.ndarray, hi: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) outward faces of the box [lo, hi], n grid points per edge."""
    t = np.linspace(0.0, 1.0, n)
    index: dict[tuple[int, int, int], int] = {}
    verts, faces = [], []

    def vid(i, j, k):
        key = (i, j, k)
        if key not in index:
            index[key] = len(verts)
            verts.append(lo + (hi - lo) * np.array([t[i], t[j], t[k]]))
        return index[key]

    last = n - 1
    for axis in range(3):
        a, b = [x for x in range(3) if x != axis]
        for side in (0, last):
            for u in range(last):
                for v in range(last):
                    quad = []
                    for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[axis], ijk[a], ijk[b] = side, u + du, v + dv
                        quad.append(vid(*ijk))
                    # (a, b, axis) is right-handed for axis 0 and 2 and left-handed for 1.
                    outward = (side == last) == (axis != 1)
                    q = quad if outward else quad[::-1]
                    faces += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    return np.array(verts), np.array(faces)


def _segment(a, b, r) -> tuple[np.ndarray, np.ndarray]:
    a, b, r = np.asarray(a, float), np.asarray(b, float), np.broadcast_to(np.asarray(r, float), (3,))
    return np.minimum(a, b) - r, np.maximum(a, b) + r


def _build_mannequin() -> tuple[_Mesh, dict[int, int], dict[str, int]]:
    """The mesh (build order), each joint's cube start, and the landmark vertices by keypoint name."""
    pos = joint_positions()
    m = _Mesh()
    cubes = {j: m.add(pos[j] + 0.004 * _BOX, _BOX_FACES, j) for j in range(NUM_JOINTS)}
    m.box((-0.16, -0.47, -0.09), (0.16, -0.28, 0.10), 0, n=7)  # pelvis
    for s, (hip, knee, ankle, foot) in (("l", (1, 4, 7, 10)), ("r", (2, 5, 8, 11))):
        m.box(*_segment(pos[hip], pos[knee], 0.07), hip, n=7)
        m.box(*_segment(pos[knee], pos[ankle], 0.05), knee, n=7)
        x = pos[ankle][0]
        m.box((x - 0.045, -1.335, -0.09), (x + 0.045, -1.19, 0.08), ankle, n=5)  # foot
        m.box((x - 0.045, -1.335, 0.08), (x + 0.05, -1.275, 0.17), foot, n=4)  # toes
    m.box((-0.14, -0.28, -0.09), (0.14, -0.11, 0.10), 3, n=7)  # spine1
    m.box((-0.15, -0.11, -0.09), (0.15, -0.02, 0.11), 6, n=7)  # spine2
    m.box((-0.17, -0.02, -0.10), (0.17, 0.14, 0.12), 9, n=9)  # spine3, the chest
    m.box((-0.05, 0.14, -0.05), (0.05, 0.22, 0.05), 12, n=5)  # neck
    m.box((-0.08, 0.22, -0.09), (0.08, 0.45, HEAD_FRONT_Z), 15, n=9)  # head
    m.box((-0.04, 0.225, 0.03), (0.04, 0.255, 0.10), 22, n=3)  # jaw, inside the head
    for side, collar, shoulder, elbow, wrist, first in ((1, 13, 16, 18, 20, 25), (-1, 14, 17, 19, 21, 40)):
        m.box(*_segment(pos[collar], pos[shoulder], 0.04), collar, n=5)
        m.box(*_segment(pos[shoulder], pos[elbow], 0.045), shoulder, n=7)
        m.box(*_segment(pos[elbow], pos[wrist], 0.035), elbow, n=7)
        x0, x1 = pos[wrist][0], pos[wrist][0] + side * 0.085
        z = pos[wrist][2]
        m.box((min(x0, x1), 0.075, z - 0.055), (max(x0, x1), 0.105, z + 0.045), wrist, n=9)  # palm
        for f in range(5):
            step = finger_step(f) * [side, 1, 1]
            for k in range(3):
                j = first + 3 * f + k
                end = pos[j] + step * (0.8 if k == 2 else 1.0)
                m.box(*_segment(pos[j], end, 0.008), j, n=4)

    # The keypoints at SMPL-X's vertex ids, each the first vertex of a tiny triangle on the skin.
    marks: dict[str, int] = {}
    marks["nose"] = m.triangle(NOSE, 15)
    # The lips, on the midline 3.5 cm below the nose tip (landmarks.py's mouth rule finds them).
    for dx in (-0.004, 0.0, 0.004):
        m.triangle((dx, NOSE[1] - 0.035, HEAD_FRONT_Z + 0.008 - abs(dx)), 22)
    # The sternum, on the midline halfway between spine3 and the neck (the chest rule's band).
    for dx in (-0.004, 0.0, 0.004):
        m.triangle((dx, 0.5 * (pos[9][1] + pos[12][1]), 0.122 - abs(dx)), 9)
    for s, sign, eye in (("l", 1, 23), ("r", -1, 24)):
        marks[f"{s}eye"] = m.triangle((sign * 0.032, 0.33, HEAD_FRONT_Z + 0.001), eye)
        marks[f"{s}ear"] = m.triangle((sign * 0.085, 0.31, -0.01), 15)
        x = pos[7 if s == "l" else 8][0]
        marks[f"{s.upper()}Heel"] = m.triangle((x, -1.335, -0.091), 7 if s == "l" else 8)
        marks[f"{s.upper()}BigToe"] = m.triangle((x - sign * 0.03, -1.33, 0.171), 10 if s == "l" else 11)
        marks[f"{s.upper()}SmallToe"] = m.triangle((x + sign * 0.04, -1.33, 0.165), 10 if s == "l" else 11)
    for side, s, first in ((1, "l", 25), (-1, "r", 40)):
        for f, name in enumerate(("index", "middle", "pinky", "ring", "thumb")):
            j = first + 3 * f + 2
            tip = pos[j] + finger_step(f) * [side, 1, 1] * 0.8 + np.array([side * 0.0085, 0, 0])
            marks[f"{s}{name}"] = m.triangle(tip, j)
    return m, cubes, marks


def _pad(m: _Mesh, total: int) -> None:
    """Fill up to `total` vertices with a strip of small triangles deep inside the pelvis."""
    k = total - m.n
    if k < 3:
        raise AssertionError(f"the mannequin has {m.n} vertices, more than {total - 3}")
    i = np.arange(k)
    verts = np.stack([-0.1 + 0.2 * i / k, -0.38 + 0.01 * (i % 2), 0.01 * ((i // 2) % 2)], 1)
    faces = np.stack([i[:-2], i[1:-1], i[2:]], 1)
    faces[1::2] = faces[1::2][:, [0, 2, 1]]  # consistent winding along the strip
    m.add(verts, faces, 0)


def _permutation(n: int, marks: dict[str, int]) -> np.ndarray:
    """new index of each built vertex: the landmark vertices at SMPL-X's ids, the rest in order."""
    from smplx.vertex_ids import vertex_ids

    ids = vertex_ids["smplx"]
    new = np.full(n, -1)
    for name, built in marks.items():
        new[built] = ids[name]
    free = np.setdiff1d(np.arange(n), new[new >= 0])
    new[new < 0] = free
    return new


def fabricate_smplx_arrays(seed: int = 0) -> dict[str, np.ndarray]:
    """All the arrays of a tiny SMPL-X-layout model, keyed as in the real `.npz`."""
    rng = np.random.default_rng(seed)
    m, cubes, marks = _build_mannequin()
    _pad(m, NUM_VERTICES)
    new = _permutation(m.n, marks)
    v_template = np.zeros((NUM_VERTICES, 3))
    v_template[new] = np.concatenate(m.verts)
    joint_of = np.zeros(NUM_VERTICES, dtype=np.int64)
    joint_of[new] = np.concatenate(m.joint)
    faces = new[np.concatenate(m.faces)].astype(np.uint32)

    # Shape: height, width, depth, then small smooth fields; expression: the head only.
    n_dirs = NUM_SHAPE + NUM_EXPRESSION
    shapedirs = np.zeros((NUM_VERTICES, 3, n_dirs))
    floor = v_template[:, 1].min()
    shapedirs[:, 1, 0] = 0.03 * (v_template[:, 1] - floor)
    shapedirs[:, 0, 1] = 0.03 * v_template[:, 0]
    shapedirs[:, 2, 2] = 0.03 * v_template[:, 2]
    lin = rng.normal(0.0, 0.004, size=(3, 3, NUM_SHAPE - 3))
    shapedirs[..., 3:NUM_SHAPE] = np.einsum("vi,ikl->vkl", v_template, lin)
    head = np.isin(joint_of, (15, 22, 23, 24))
    shapedirs[head, :, NUM_SHAPE:] = rng.normal(0.0, 0.001, size=(int(head.sum()), 3, NUM_EXPRESSION))

    j_regressor = np.zeros((NUM_JOINTS, NUM_VERTICES))
    for j, start in cubes.items():
        j_regressor[j, new[start:start + 8]] = 1.0 / 8.0
    weights = np.zeros((NUM_VERTICES, NUM_JOINTS))
    weights[np.arange(NUM_VERTICES), joint_of] = 1.0

    kintree = np.stack([np.array(PARENTS, dtype=np.int64), np.arange(NUM_JOINTS)])
    kintree[0, 0] = UINT32_MINUS_ONE

    def hand_components() -> np.ndarray:
        q, _ = np.linalg.qr(rng.normal(size=(45, 45)))
        return q.T.copy()

    n_f = faces.shape[0]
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
        "lmk_bary_coords": rng.dirichlet(np.ones(3), size=51),
        "weights": weights,
        "posedirs": np.zeros((NUM_VERTICES, 3, NUM_POSE_BASIS)),
        "dynamic_lmk_faces_idx": rng.integers(0, n_f, size=(79, 17)).astype(np.int64),
        "part2num": np.array({n: j for j, n in enumerate(names)}, dtype=object),
        "vt": rng.uniform(0.0, 1.0, size=(NUM_VERTICES, 2)),
        "hands_meanr": rng.normal(0.0, 0.15, size=45),
        "dynamic_lmk_bary_coords": rng.dirichlet(np.ones(3), size=(79, 17)),
        "v_template": v_template,
        "hands_coeffsl": rng.normal(0.0, 0.3, size=(8, 45)),
        "f": faces,
        "shapedirs": shapedirs,
    }


_CACHE: dict[int, dict[str, np.ndarray]] = {}


def write_tiny_smplx(path: Path | str, seed: int = 0, drop: tuple[str, ...] = ()) -> Path:
    """Write the fabricated model to `path` (an `.npz`), leaving out the keys in `drop`."""
    path = Path(path)
    if seed not in _CACHE:
        _CACHE[seed] = fabricate_smplx_arrays(seed)
    arrays = {k: v for k, v in _CACHE[seed].items() if k not in drop}
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:  # a file object keeps np.savez from appending ".npz"
        np.savez_compressed(fh, **arrays)
    return path


if __name__ == "__main__":
    out = write_tiny_smplx(sys.argv[1] if len(sys.argv) > 1 else "tiny_smplx.npz")
    print(out)
