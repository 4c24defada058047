"""Fabricate a tiny GRAB copy in GRAB's exact layout (for tests only; the real data is never used).

GRAB's layout as its published loader reads it (facts, not its code): `grab/s<k>/<object>_<action>
[_<n>].npz`, each key a 0-d array (`.item()`) holding a string, a number or a nested dict of
float32 arrays: `gender`, `sbj_id`, `obj_name`, `motion_intent`, `framerate` (120), `n_frames`,
`n_comps` (24), `body` {`params`: transl, global_orient, body_pose (63), left/right_hand_pose
(n_comps PCA coefficients), jaw/leye/reye_pose, expression, fullpose (165); `vtemp`}, `lhand` /
`rhand` {`params`: global_orient, hand_pose, transl, fullpose; `vtemp`}, `object` {`params`:
transl, global_orient; `object_mesh`}, `table` {`params`; `table_mesh`}, `contact` {`body`
(T, 10475), `object` (T, n_object_vertices)}, with the mesh paths relative to grab/'s parent
(`tools/subject_meshes/<gender>/s<k>.ply`, `tools/object_meshes/contact_meshes/<object>.ply`).
The world is Z-up.

The motion is made up: a subject of the fabricated SMPL-X body (tests/fixtures_smplx.py) with
its own betas (the subject mesh is that shaped template, so a fit must find them), standing on
the floor facing a random direction, arms down; the object on a table 0.45 m in front, touched
by the right hand (GRAB's part ids) from `GRASP_FRAME` on and lifted 20 cm while the elbow bends.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

try:
    from tests.fixtures_smplx import fabricate_smplx_arrays, write_tiny_smplx
except ImportError:  # pragma: no cover
    from fixtures_smplx import fabricate_smplx_arrays, write_tiny_smplx

FRAMERATE = 120.0
N_COMPS = 24
GRASP_FRAME = 12
N_FRAMES = GRASP_FRAME + 14 * 15 + 12  # 1.75 s after the grasp and a little more
R_HAND, R_INDEX1, L_HAND, L_INDEX1 = 22, 41, 21, 26  # GRAB's contact part ids
# (subject, gender, file stem): s1 validation, s10 test, the rest train (the paper's split).
TAKES = (
    (1, "male", "mug_drink_1"), (1, "male", "cup_pass_1"),
    (2, "female", "mug_drink_1"), (2, "female", "mug_lift"),
    (3, "male", "cup_pass_2"), (3, "male", "mug_drink_2"),
    (10, "female", "mug_drink_1"), (10, "female", "cup_pass_1"),
)
SHORT_TAKE = (2, "female", "cup_drink_1")  # ends 0.5 s after its grasp: skipped
SUBJECT_BETAS = {s: np.array([0.4 * np.sin(s), -0.3 * np.cos(s), 0.2, 0.1 * s / 10, 0.0, -0.1]) for s in (1, 2, 3, 10)}


def _rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v).as_matrix()


def _matrix_to_rotvec(m: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(m).as_rotvec()


def object_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    """A closed box for the object, centred on its centroid, z up (GRAB's meshes are centred)."""
    import trimesh

    size = {"mug": (0.09, 0.09, 0.10), "cup": (0.08, 0.08, 0.09)}.get(name, (0.08, 0.08, 0.08))
    mesh = trimesh.creation.box(extents=size)
    mesh = mesh.subdivide()
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _write_ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(verts, faces, process=False).export(path)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def sequence_arrays(subject: int, gender: str, stem: str, model: dict, n_frames: int = N_FRAMES,
                    seed: int = 0) -> dict:
    """The dict of one GRAB sequence file (before each value is wrapped in a 0-d array)."""
    rng = np.random.default_rng([seed, subject, sum(map(ord, stem))])
    obj, action = stem.split("_")[:2]
    t = np.arange(n_frames)
    lift = _smoothstep((t - GRASP_FRAME) / (1.2 * FRAMERATE))  # (T,) 0 -> 1 after the grasp
    betas = SUBJECT_BETAS[subject]
    shaped = model["v_template"] + model["shapedirs"][..., :len(betas)] @ betas
    j0 = model["J_regressor"][0] @ shaped  # the pelvis joint, model coordinates

    # The body: model Y-up -> world Z-up (about x), then a yaw; feet on the floor.
    yaw = rng.uniform(-np.pi, np.pi)
    r_go = _rotvec_to_matrix(np.array([0, 0, yaw])) @ _rotvec_to_matrix(np.array([np.pi / 2, 0, 0]))
    go = np.tile(_matrix_to_rotvec(r_go), (n_frames, 1))
    place = rng.uniform(-0.5, 0.5, 2)
    transl = np.zeros((n_frames, 3))
    transl[:, :2] = place - j0[:2]
    transl[:, 2] = -(shaped[:, 1].min() - j0[1]) - j0[2]
    transl[:, 0] += 0.01 * np.sin(t / 40.0)  # a little sway
    body_pose = np.zeros((n_frames, 21, 3))
    body_pose[:, 15] = [0, 0, -1.2]  # left shoulder (SMPL-X joint 16): the arm down
    body_pose[:, 16] = [0, 0, 1.2]  # right shoulder (17)
    body_pose[:, 18] = np.stack([np.zeros(n_frames), -1.0 * lift, np.zeros(n_frames)], 1)  # right elbow (19)
    body_pose[:, 2] = np.stack([0.1 * lift, np.zeros(n_frames), np.zeros(n_frames)], 1)  # spine1 (3)
    hand = rng.normal(0, 0.2, (2, N_COMPS)) * np.linspace(0.5, 1.0, n_frames)[:, None, None]

    # The object on a table in front of the subject, lifted after the grasp.
    verts, _ = object_mesh(obj)
    forward = r_go @ np.array([0.0, 0.0, 1.0])
    table_top = 0.8
    o_transl = np.zeros((n_frames, 3))
    o_transl[:, :2] = place + 0.45 * forward[:2] / np.linalg.norm(forward[:2])
    o_transl[:, 2] = table_top - verts[:, 2].min() + 0.2 * lift
    o_go = np.stack([np.zeros(n_frames), np.zeros(n_frames), yaw + 0.3 * lift], 1)
    contact_obj = np.zeros((n_frames, len(verts)), np.int32)
    side = verts[:, 0] > 0.03
    contact_obj[GRASP_FRAME:, side] = R_INDEX1
    contact_obj[GRASP_FRAME:, np.flatnonzero(side)[:3]] = R_HAND
    contact_body = np.zeros((n_frames, model["v_template"].shape[0]), np.int32)
    contact_body[GRASP_FRAME:, :20] = 1

    f32 = lambda a: np.asarray(a, np.float32)
    z3 = np.zeros((n_frames, 3))
    fullpose = np.concatenate([go, body_pose.reshape(n_frames, 63), z3, z3, z3,
                               np.zeros((n_frames, 90))], 1)
    mano = lambda: {"params": {"global_orient": f32(z3), "hand_pose": f32(np.zeros((n_frames, N_COMPS))),
                               "transl": f32(z3), "fullpose": f32(np.zeros((n_frames, 45)))},
                    "vtemp": f"tools/subject_meshes/{gender}/s{subject}_lhand.ply"}
    return {
        "gender": gender, "sbj_id": f"s{subject}", "obj_name": obj, "motion_intent": action,
        "framerate": FRAMERATE, "n_frames": n_frames, "n_comps": N_COMPS,
        "body": {"params": {"transl": f32(transl), "global_orient": f32(go), "body_pose": f32(body_pose.reshape(n_frames, 63)),
                            "left_hand_pose": f32(hand[:, 0]), "right_hand_pose": f32(hand[:, 1]),
                            "jaw_pose": f32(z3), "leye_pose": f32(z3), "reye_pose": f32(z3),
                            "expression": f32(np.zeros((n_frames, 10))), "fullpose": f32(fullpose)},
                 "vtemp": f"tools/subject_meshes/{gender}/s{subject}.ply"},
        "lhand": mano(), "rhand": mano(),
        "object": {"params": {"transl": f32(o_transl), "global_orient": f32(o_go)},
                   "object_mesh": f"tools/object_meshes/contact_meshes/{obj}.ply"},
        "table": {"params": {"transl": f32(np.tile([*o_transl[0, :2], table_top - 0.02], (n_frames, 1))),
                             "global_orient": f32(z3)},
                  "table_mesh": "tools/object_meshes/contact_meshes/table.ply"},
        "contact": {"body": contact_body, "object": contact_obj},
    }


def write_sequence(path: Path, data: dict) -> Path:
    """One GRAB file: every value a 0-d array, the dicts pickled (GRAB's own encoding)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    wrapped = {}
    for k, v in data.items():
        a = np.empty((), dtype=object)
        a[()] = v
        wrapped[k] = a if isinstance(v, dict) else np.array(v)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **wrapped)
    return path


def write_tiny_grab(root: Path, *, takes=TAKES, short: bool = True) -> tuple[Path, Path]:
    """GRAB's layout under root (root/grab/s<k>/..., root/tools/...) and a tiny SMPL-X model;
    returns (the grab folder, the SMPL-X model file)."""
    root = Path(root)
    model_file = write_tiny_smplx(root / "models" / "SMPLX_NEUTRAL.npz")
    model = fabricate_smplx_arrays()
    faces = model["f"].astype(np.int64)
    grab = root / "grab"
    for subject, gender, stem in list(takes) + ([SHORT_TAKE] if short else []):
        n = GRASP_FRAME + 60 if (subject, gender, stem) == SHORT_TAKE else N_FRAMES
        data = sequence_arrays(subject, gender, stem, model, n_frames=n)
        write_sequence(grab / f"s{subject}" / f"{stem}.npz", data)
        mesh = root / data["body"]["vtemp"]
        if not mesh.exists():
            betas = SUBJECT_BETAS[subject]
            _write_ply(mesh, model["v_template"] + model["shapedirs"][..., :len(betas)] @ betas, faces)
        omesh = root / data["object"]["object_mesh"]
        if not omesh.exists():
            _write_ply(omesh, *object_mesh(stem.split("_")[0]))
    return grab, model_file
