"""The SMPL-X backend (`IMOS_BODY_BACKEND=smplx`, `IMOS_SMPLX_MODEL=/path/to/SMPLX_NEUTRAL.npz`).

The SMPL-X model files are under SMPL-X's own licence (https://smpl-x.is.tue.mpg.de): this
project never downloads, ships or requires them. A user who has accepted that licence points
`IMOS_SMPLX_MODEL` at their own `.npz` (or at a folder holding `SMPLX_NEUTRAL.npz`). The arrays are
read with numpy (only those the body needs: the ~120 MB of pose correctives are never loaded);
SMPL-X's joint names and keypoint vertex ids come from the `smplx` package
(`pip install imos-service[smplx]`).

How SMPL-X maps onto `BodyModel` (docs/ARCHITECTURE.md, "Assets and substitutes"):

* **The project's rig layout.** SMPL-X's kinematic tree is the project's 53-joint layout
  (`service/body/skeleton.py`) joint for joint: `SMPLX_TO_RIG` names, for each of SMPL-X's 55
  joints, the rig joint it is (pelvis -> pelvis, left_hip -> thigh_l, spine1 -> spine_01,
  left_shoulder -> upperarm_l, left_wrist -> hand_l, left_index1 -> index_01_l, ...), and a test
  checks the parents agree. So the paper's SMPL-X groups (`SMPLX_GROUPS`: body 0-15, arms 16-21,
  fingers 25-54) are exactly the rig's `BODY_JOINTS`, `ARM_JOINTS`, `FINGER_JOINTS`, and the
  networks, grasp initialiser, optimizer, data check and evaluation run unchanged on either body.
  Two differences, both explicit: the rig's `Root` (index 0) is added, on the floor under the
  rest pelvis, carrying the translation with its rotation at rest (as on Anny); SMPL-X's `jaw`
  and two eyes are not joints of the rig (their skin weights go to `head`; GRAB's jaw and eye
  poses are dropped).
* **Names.** `body.joint_names` are the rig's (so bundles, data and code index joints one way);
  `body.export_joint_names` are SMPL-X's own (`pelvis`, `left_hip`, ..., and `root` for the added
  Root), used for the glTF nodes.
* **Shape**: the first `num_betas` betas (default `NUM_BETAS` = 6, the six shape values the API and
  the networks take), each in [-3, 3], default 0. Expression is not exposed (zero).
* **Rest body**: shaped template `v_template + shapedirs . betas`, joints `J_regressor` of it.
  SMPL-X bones carry no orientation: rest bone poses are identity rotations at the rest joints, so
  a joint's local rotation is exactly SMPL-X's per-joint axis-angle rotation (as a matrix). The
  rest pose is SMPL-X's T-pose; hands are flat at identity (`flat_hand_mean=True`).
* **Re-rooted** like Anny: the Root (x, z of the rest pelvis, y of the lowest rest vertex) is at
  the origin, so the rest feet stand on y = 0. An `smplx` call with translation `transl` and betas
  b has `root_translation = transl + rest_root_offset(b)` (`smplx_root_offset`).
* Skinning is linear blend skinning with the model's `weights`; the pose correctives
  (`posedirs`) are ignored (exact where they are zero).
* **Frame**: SMPL-X's native model frame (+Y up, facing +Z, the body's left at +X, metres) is the
  public frame (`service/body/frame.py`); no conversion.
* **Landmarks** (`keypoint_vertices`, `landmark_vertices`): nose, eyes, ears, fingertips, big
  toes and heels at the SMPL-X vertex ids of `smplx.vertex_ids.vertex_ids["smplx"]` (the one
  definition); mouth, chest, palms and sole contacts by the geometric rules of
  `service/body/landmarks.py`, shared with Anny.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from service.body.model import BodyModel

log = logging.getLogger(__name__)

NAME = "smplx"
RIG = "smplx-rig53"  # SMPL-X's tree in the project's 53-joint layout (module docstring)
NUM_JOINTS = 55  # SMPL-X's own joints (the model file's J_regressor rows)
NUM_BETAS = 6
# For each SMPL-X joint (smplx.joint_names.JOINT_NAMES order), the rig joint it is; None: not a
# rig joint (skinned to `head`).
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # SMPL-X's finger order
SMPLX_TO_RIG: tuple[str | None, ...] = (
    "pelvis", "thigh_l", "thigh_r", "spine_01", "calf_l", "calf_r", "spine_02", "foot_l", "foot_r",
    "spine_03", "ball_l", "ball_r", "neck_01", "clavicle_l", "clavicle_r", "head",
    "upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r", "hand_l", "hand_r",
    None, None, None,  # jaw, left_eye_smplhf, right_eye_smplhf
) + tuple(f"{f}_{i:02d}_{s}" for s in "lr" for f in _FINGERS for i in (1, 2, 3))
# The paper's SMPL-X joint groups, in SMPL-X joint indices.
SMPLX_GROUPS: dict[str, tuple[int, ...]] = {
    "body": tuple(range(16)), "arms": tuple(range(16, 22)), "fingers": tuple(range(25, 55)),
}
FOLDED_INTO_HEAD = (22, 23, 24)
ROOT_EXPORT_NAME = "root"
# Rig landmark name -> the `smplx.vertex_ids.vertex_ids["smplx"]` key of its vertex.
KEYPOINT_IDS = {
    "nose": "nose", "left_eye": "leye", "right_eye": "reye", "left_ear": "lear", "right_ear": "rear",
    "left_big_toe": "LBigToe", "right_big_toe": "RBigToe", "left_heel": "LHeel", "right_heel": "RHeel",
}
FINGERTIP_IDS = {f"tip_{f}_{s}": f"{s}{f}" for s in "lr" for f in ("thumb", "index", "middle", "ring", "pinky")}
BETA_RANGE = (-3.0, 3.0)
DEFAULT_FILE = "SMPLX_NEUTRAL.npz"
# The arrays `smplx.SMPLX(..., use_pca=False, use_face_contour=False)` reads from the file.
REQUIRED_KEYS: tuple[str, ...] = (
    "v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights",
    "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr",
    "lmk_faces_idx", "lmk_bary_coords",
)
_EXPECTED = (
    f"an SMPL-X model .npz such as {DEFAULT_FILE} (or a folder holding one), obtained by you "
    "from https://smpl-x.is.tue.mpg.de under SMPL-X's licence; this project does not ship it"
)


def resolve_model_file(model_path: Path | str) -> Path:
    """The `.npz` file `model_path` names (a folder means its SMPLX_NEUTRAL.npz)."""
    path = Path(model_path).expanduser()
    if path.is_dir():
        candidate = path / DEFAULT_FILE
        if not candidate.is_file():
            raise FileNotFoundError(
                f"SMPL-X model folder {str(path)!r} holds no {DEFAULT_FILE}; expected {_EXPECTED}"
            )
        path = candidate
    if not path.exists():
        raise FileNotFoundError(f"SMPL-X model file {str(path)!r} does not exist; expected {_EXPECTED}")
    if not path.is_file():
        raise FileNotFoundError(f"SMPL-X model path {str(path)!r} is not a file; expected {_EXPECTED}")
    if path.suffix.lower() != ".npz":
        raise ValueError(
            f"SMPL-X model file {str(path)!r} is not an .npz (only the .npz release is supported); "
            f"expected {_EXPECTED}"
        )
    return path


def validate_model_file(path: Path) -> None:
    """Raise ValueError unless `path` is an .npz with SMPL-X's keys and array shapes."""
    shape_keys = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise ValueError("it holds a single array, not an .npz archive")
            keys = set(data.files)
            shapes = {k: data[k].shape for k in shape_keys if k in keys}
    except Exception as e:  # not a zip, truncated, corrupt member, pickled arrays where not allowed
        raise ValueError(
            f"{str(path)!r} could not be read as an SMPL-X model .npz ({type(e).__name__}: {e}); "
            f"expected {_EXPECTED}"
        ) from e
    missing = [k for k in REQUIRED_KEYS if k not in keys]
    if missing:
        raise ValueError(
            f"{str(path)!r} is not a valid SMPL-X model .npz: missing keys {missing} "
            f"(found {sorted(keys)}); expected {_EXPECTED}"
        )

    v = shapes["v_template"][0] if len(shapes["v_template"]) == 2 else None
    expect = {
        "v_template": (v, 3),
        "f": (None, 3),
        "shapedirs": (v, 3, None),
        "posedirs": (v, 3, None),
        "J_regressor": (NUM_JOINTS, v),
        "kintree_table": (2, NUM_JOINTS),
        "weights": (v, NUM_JOINTS),
    }
    bad = []
    for key, want in expect.items():
        got = shapes[key]
        if len(got) != len(want) or any(w is not None and g != w for g, w in zip(got, want)):
            bad.append(f"{key} {tuple(got)} (expected {tuple('N' if w is None else w for w in want)})")
    if bad:
        raise ValueError(
            f"{str(path)!r} is not a valid SMPL-X model .npz: unexpected array shapes: "
            f"{'; '.join(bad)}; expected {_EXPECTED}"
        )


def smplx_vertex_ids() -> dict[str, int]:
    """SMPL-X's keypoint vertex ids, as the `smplx` package defines them."""
    from smplx.vertex_ids import vertex_ids

    return dict(vertex_ids["smplx"])


def rig_layout() -> tuple[list[int], tuple[str, ...]]:
    """(SMPL-X joint of each rig joint, -1 for the added Root; SMPL-X-style export names)."""
    from smplx.joint_names import JOINT_NAMES

    from service.body.skeleton import JOINT_NAMES as RIG_JOINTS

    source = [-1 if n == "Root" else SMPLX_TO_RIG.index(n) for n in RIG_JOINTS]
    names = tuple(ROOT_EXPORT_NAME if j < 0 else JOINT_NAMES[j] for j in source)
    return source, names


def _read_arrays(path: Path, num_betas: int) -> dict[str, np.ndarray]:
    """The arrays the body needs, float64 (lazily read: posedirs stay on disk)."""
    with np.load(path, allow_pickle=False) as data:
        out = {k: np.asarray(data[k]) for k in ("v_template", "f", "J_regressor", "kintree_table", "weights")}
        shapedirs = data["shapedirs"]
        if shapedirs.shape[-1] < num_betas:
            raise ValueError(f"{str(path)!r}: shapedirs has {shapedirs.shape[-1]} directions, fewer than "
                             f"num_betas={num_betas}")
        out["shapedirs"] = np.asarray(shapedirs[..., :num_betas])
    return out


def load_smplx_body(model_path: Path, num_betas: int = NUM_BETAS) -> BodyModel:
    """A `BodyModel` from a user-supplied SMPL-X `.npz` (see the module docstring for the mapping)."""
    t0 = time.perf_counter()
    if num_betas < 1:
        raise ValueError(f"num_betas must be at least 1; got {num_betas}")
    path = resolve_model_file(model_path)
    validate_model_file(path)
    try:
        source, export_names = rig_layout()
        ids = smplx_vertex_ids()
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise RuntimeError(
            "the SMPL-X backend needs the `smplx` package: pip install 'imos-service[smplx]'"
        ) from e
    a = _read_arrays(path, num_betas)
    n_v = a["v_template"].shape[0]
    if max(ids.values()) >= n_v:
        raise ValueError(f"{str(path)!r} has {n_v} vertices; SMPL-X's keypoint vertex ids go up to "
                         f"{max(ids.values())} (SMPL-X has 10475 vertices); expected {_EXPECTED}")
    smplx_parents = [-1] + [int(p) for p in a["kintree_table"][0, 1:]]
    _check_tree(path, smplx_parents, source)

    from service.body.skeleton import JOINT_INDEX, PARENTS

    v_template = torch.from_numpy(a["v_template"].astype(np.float64))  # (V, 3)
    shapedirs = torch.from_numpy(a["shapedirs"].astype(np.float64))  # (V, 3, n_betas)
    j_regressor = torch.from_numpy(np.asarray(a["J_regressor"], dtype=np.float64))  # (55, V)
    smplx_weights = np.asarray(a["weights"], dtype=np.float64)  # (V, 55)
    weights = np.zeros((smplx_weights.shape[0], len(source)))  # (V, 53): Root gets none
    for rig_j, sx in enumerate(source):
        if sx >= 0:
            weights[:, rig_j] = smplx_weights[:, sx]
    weights[:, JOINT_INDEX["head"]] += smplx_weights[:, list(FOLDED_INTO_HEAD)].sum(1)
    rows = [max(sx, 0) for sx in source]  # the Root's row is replaced below

    def shaped(betas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, n_betas) -> SMPL-X model coordinates: rig joints (B, 53, 3), vertices, Root (B, 3)."""
        if betas.dim() != 2 or betas.shape[-1] != num_betas:
            raise ValueError(f"SMPL-X shape must be (B, {num_betas}) betas; got {tuple(betas.shape)}")
        verts = v_template + torch.einsum("bl,mkl->bmk", betas.to(torch.float64), shapedirs)  # (B, V, 3)
        joints = torch.einsum("jv,bvk->bjk", j_regressor, verts)[:, rows]  # (B, 53, 3)
        root = _root_point(joints[:, JOINT_INDEX["pelvis"]], verts)  # (B, 3)
        joints[:, 0] = root
        return joints, verts, root

    def root_offset(betas: torch.Tensor) -> torch.Tensor:
        """(B, n_betas) -> (B, 3) the Root's rest position in SMPL-X's model coordinates: an `smplx`
        call's `transl` is `root_translation - root_offset(betas)`."""
        return shaped(betas.reshape(-1, num_betas).double())[2]

    def rest_fn(betas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        joints, verts, root = shaped(betas)
        poses = torch.eye(4, dtype=torch.float64).repeat(betas.shape[0], len(rows), 1, 1)
        poses[..., :3, 3] = joints - root[:, None]
        return poses, verts - root[:, None]

    body = BodyModel(
        name=NAME, rig=RIG, joint_names=tuple(_rig_names()), parents=PARENTS,
        faces=np.asarray(a["f"], dtype=np.int64), skin_weights=torch.from_numpy(weights).float(),
        rest_fn=rest_fn,
        shape_params={f"beta_{i}": [BETA_RANGE[0], BETA_RANGE[1], 0.0] for i in range(num_betas)},
    )
    body.export_joint_names = export_names
    body.smplx_root_offset = root_offset
    body.smplx_joint_of_rig = tuple(source)
    body.keypoint_vertices = {label: _one(ids[key]) for label, key in KEYPOINT_IDS.items()}
    body.landmark_vertices = {name: _one(ids[key]) for name, key in FINGERTIP_IDS.items()}
    log.info("SMPL-X body (%d betas, %d vertices) loaded from %s in %.2f s",
             num_betas, weights.shape[0], path, time.perf_counter() - t0)
    return body


def _rig_names() -> tuple[str, ...]:
    from service.body.skeleton import JOINT_NAMES as RIG_JOINTS

    return RIG_JOINTS


def _one(vertex_id: int) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.tensor([int(vertex_id)]), torch.ones(1)


def _root_point(pelvis: torch.Tensor, verts: torch.Tensor) -> torch.Tensor:
    """(B, 3) pelvis, (B, V, 3) rest vertices -> the Root: under the pelvis, at the lowest vertex."""
    root = pelvis.clone()
    root[:, 1] = verts[..., 1].min(-1).values
    return root


def _check_tree(path: Path, smplx_parents: list[int], source: list[int]) -> None:
    """The file's kinematic tree must be SMPL-X's, which is the rig's (module docstring)."""
    from service.body.skeleton import PARENTS

    bad = []
    for rig_j, sx in enumerate(source):
        if sx < 0:
            continue
        want = PARENTS[rig_j]
        got = smplx_parents[sx]
        got_rig = source.index(got) if got >= 0 else 0  # SMPL-X's root hangs under the rig's Root
        if got_rig != want:
            bad.append(rig_j)
    if bad:
        raise ValueError(f"{str(path)!r}: kintree_table is not SMPL-X's kinematic tree (rig joints {bad} "
                         f"have other parents); expected {_EXPECTED}")
