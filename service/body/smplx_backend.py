"""The SMPL-X backend (`IMOS_BODY_BACKEND=smplx`, `IMOS_SMPLX_MODEL=/path/to/SMPLX_NEUTRAL.npz`).

The SMPL-X model files are under SMPL-X's own licence (https://smpl-x.is.tue.mpg.de): this
project never downloads, ships or requires them. A user who has accepted that licence points
`IMOS_SMPLX_MODEL` at their own `.npz` (or at a folder holding `SMPLX_NEUTRAL.npz`); the file is
read through the `smplx` package (`pip install imos-service[smplx]`).

How SMPL-X maps onto `BodyModel`:

* Rig "smplx", the 55 joints of SMPL-X's kinematic tree (`smplx.joint_names.JOINT_NAMES[:55]`:
  pelvis, 21 body joints, jaw, two eyes, 2 x 15 finger joints), parents from `kintree_table`.
* Shape: the first `num_betas` betas, `beta_0 .. beta_{n-1}`, each in [-3, 3], default 0.
  Expression coefficients are not exposed (always zero).
* Rest body: shaped template `v_template + shapedirs . betas`; rest joints `J_regressor` applied to
  it. SMPL-X bones carry no orientation, so the rest bone poses are identity rotations translated
  to the rest joint locations, and a joint's local rotation D_c is exactly SMPL-X's per-joint
  axis-angle rotation (as a matrix). Hands are flat at identity: SMPL-X's `hands_mean` offset
  (`flat_hand_mean=False` in the `smplx` package) and its hand PCA are not applied.
* Unlike the Anny backend the rest body is NOT re-rooted: the pelvis stays where SMPL-X puts it
  (near, not at, the origin, and the feet are not on y = 0). So for this backend
  `root_translation` in `BodyModel.forward_kinematics` is the pelvis's world position; an
  `smplx` call with translation `transl` corresponds to
  `root_translation = rest.bone_poses[:, 0, :3, 3] + transl`.
* Skinning is plain linear blend skinning with the model's `weights`: SMPL-X's pose-corrective
  blend shapes (`posedirs`) are ignored, so posed vertices differ from the `smplx` package's by
  those correctives (exact when they are zero).
* SMPL-X's native frame (+Y up, facing +Z, metres) is already the public frame.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from service.body.model import BodyModel

log = logging.getLogger(__name__)

NAME = RIG = "smplx"
NUM_JOINTS = 55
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


def load_smplx_body(model_path: Path, num_betas: int = 10) -> BodyModel:
    """A `BodyModel` from a user-supplied SMPL-X `.npz` (see the module docstring for the mapping)."""
    t0 = time.perf_counter()
    if num_betas < 1:
        raise ValueError(f"num_betas must be at least 1; got {num_betas}")
    path = resolve_model_file(model_path)
    validate_model_file(path)
    try:
        import smplx
        from smplx.joint_names import JOINT_NAMES
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise RuntimeError(
            "the SMPL-X backend needs the `smplx` package: pip install 'imos-service[smplx]'"
        ) from e

    try:
        sm = smplx.SMPLX(
            model_path=str(path), ext="npz", num_betas=num_betas, use_pca=False,
            flat_hand_mean=True, use_face_contour=False, dtype=torch.float64, batch_size=1,
        )
    except Exception as e:
        raise ValueError(f"the smplx package could not load {str(path)!r} ({type(e).__name__}: {e}); "
                         f"expected {_EXPECTED}") from e

    n_betas = int(sm.num_betas)
    v_template = sm.v_template.detach().clone()  # (V, 3) float64
    shapedirs = sm.shapedirs.detach().clone()  # (V, 3, n_betas)
    j_regressor = sm.J_regressor.detach().clone()  # (55, V)
    parents = tuple(int(p) for p in sm.parents.tolist())
    parents = (-1,) + parents[1:]
    bad = [j for j, p in enumerate(parents) if j > 0 and not 0 <= p < j]
    if bad:
        raise ValueError(f"{str(path)!r}: kintree_table is not a tree in joint order (joints {bad})")
    faces = np.asarray(sm.faces, dtype=np.int64)
    weights = sm.lbs_weights.detach().float().clone()  # (V, 55)
    del sm  # keep only what the body model needs (posedirs alone are ~120 MB in float64)

    def rest_fn(betas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if betas.dim() != 2 or betas.shape[-1] != n_betas:
            raise ValueError(f"SMPL-X shape must be (B, {n_betas}) betas; got {tuple(betas.shape)}")
        betas = betas.to(torch.float64)
        verts = v_template + torch.einsum("bl,mkl->bmk", betas, shapedirs)  # (B, V, 3)
        joints = torch.einsum("jv,bvk->bjk", j_regressor, verts)  # (B, 55, 3)
        poses = torch.eye(4, dtype=torch.float64).repeat(betas.shape[0], NUM_JOINTS, 1, 1)
        poses[..., :3, 3] = joints
        return poses, verts

    body = BodyModel(
        name=NAME,
        rig=RIG,
        joint_names=tuple(JOINT_NAMES[:NUM_JOINTS]),
        parents=parents,
        faces=faces,
        skin_weights=weights,
        rest_fn=rest_fn,
        shape_params={f"beta_{i}": [BETA_RANGE[0], BETA_RANGE[1], 0.0] for i in range(n_betas)},
    )
    log.info("SMPL-X body (%d betas, %d vertices) loaded from %s in %.2f s",
             n_betas, weights.shape[0], path, time.perf_counter() - t0)
    return body
