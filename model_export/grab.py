"""GRAB -> the keyframe dataset (`imos data grab --grab-dir DIR --smplx-model PATH --out DIR`).

GRAB (Taheri et al., ECCV 2020, https://grab.is.tue.mpg.de) and SMPL-X are under their own
licences: this project never ships or downloads them; a user who holds both points this command
at their copies. The output is the keyframe dataset of docs/ARCHITECTURE.md, "Keyframe dataset"
(`model_export/dataset.py`), on the SMPL-X body in the rig's joint layout
(`service/body/smplx_backend.py`), so `imos data check`, `imos train`, `imos export` and
`imos evaluate` run on it unchanged.

**GRAB's layout** (as its published loader reads it): `DIR/s1 .. s10/<object>_<action>[_<n>].npz`,
each an `.npz` of 0-d arrays (`np.load(..., allow_pickle=True)[k].item()`): `gender`, `sbj_id`,
`obj_name`, `motion_intent`, `framerate`, `n_frames`, `n_comps`; `body` {`params`: {`transl`,
`global_orient`, `body_pose`, `left_hand_pose`, `right_hand_pose` (PCA, `n_comps` wide),
`jaw_pose`, ...}, `vtemp`: the subject's mesh}; `lhand`, `rhand` (MANO, unused here); `object`
{`params`: {`transl`, `global_orient`}, `object_mesh`}; `table`; `contact` {`body` (T, 10475),
`object` (T, n_object_vertices): the body part touching each object vertex, 0 for none}. Mesh
paths are relative to DIR's parent. GRAB's world is Z-up; an object's vertices are
`v @ R(global_orient) + transl`; the body is an `smplx.SMPLX` with `v_template` = the subject's
mesh, PCA hands and `flat_hand_mean=False`.

**Preprocessing** (the paper's, as docs/ARCHITECTURE.md states it):

* the contact window: frame 0 is the grasp, the first frame where a hand part touches the object;
* 15 keyframes at 8 fps from it (1.75 s; every 15th frame at GRAB's 120 fps), and the same
  1.75 s at 30 fps beside them; a take shorter than that after its grasp is skipped (listed);
* the intent from the sequence name, mapped onto the 29 words of `service.vocabulary`
  (`lift` kept unless `--no-lift`, which drops it as the paper does); names outside the
  vocabulary are skipped (listed in `meta.json`);
* split by subject as the synthetic data: s1 validation, s10 test, the rest train.

**Conversion.** The subject's shape: the first `NUM_BETAS` betas of the given SMPL-X model fitted
to the subject's mesh by linear least squares (GRAB gives a mesh, not betas). Rotations: SMPL-X's
local axis-angles (hands from their PCA coefficients plus the hand mean) onto the rig joints;
jaw and eyes dropped. Frame: GRAB's Z-up world turned to the public frame and about +Y so that
the body faces +Z at the grasp, shifted so that the Root is above the origin there. The object
frame: origin at the base centre of the mesh as it stands at the grasp, axes the world's turned
180 degrees about +Y there (how the library stands an object before the character,
docs/ARCHITECTURE.md, "Objects and grasps"); the networks are conditioned on the library object of
the same name. GRAB's own meshes are also prepared as uploaded objects (decimated, grasp sites
inferred: `service/objects/upload.py`) into `OUT/objects`, their ids in `meta.json`
(`grab_objects`): with `IMOS_OBJECT_DIR=OUT/objects` a request may name one by id.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from model_export.dataset import SPLITS, save_meta, save_split

# GRAB's body-part ids in `contact` (its tools/utils.py `contact_ids`): the hands and their fingers.
LEFT_HAND_PARTS = frozenset([21, *range(26, 41)])
RIGHT_HAND_PARTS = frozenset([22, *range(41, 56)])
# The sequence-name action words of GRAB that the vocabulary spells otherwise.
ACTION_WORDS = {"switchON": "on", "switchon": "on"}
_NAME = re.compile(r"^(?P<object>[a-z]+)_(?P<action>[A-Za-z]+)(?:_(?P<take>\d+))?$")
SOURCE = "grab"

# Where each key lives and what it must be: (path, dims), "T" = n_frames, "C" = n_comps.
_ARRAYS = {
    ("body", "params", "transl"): ("T", 3),
    ("body", "params", "global_orient"): ("T", 3),
    ("body", "params", "body_pose"): ("T", 63),
    ("body", "params", "left_hand_pose"): ("T", "C"),
    ("body", "params", "right_hand_pose"): ("T", "C"),
    ("object", "params", "transl"): ("T", 3),
    ("object", "params", "global_orient"): ("T", 3),
    ("contact", "object"): ("T", None),
}
_SCALARS = ("gender", "sbj_id", "obj_name", "framerate", "n_frames", "n_comps")
_PATHS = (("body", "vtemp"), ("object", "object_mesh"))


class GrabFormatError(ValueError):
    """A GRAB file that is not in GRAB's format; the message names the file and the key."""


@dataclass
class Sequence:
    path: Path
    subject: int
    object: str
    intent: str
    framerate: float
    n_frames: int
    arrays: dict[tuple[str, ...], np.ndarray]
    vtemp: str
    object_mesh: str


# ---- reading ----------------------------------------------------------------------------------


def parse_name(path: Path) -> tuple[str, str]:
    """`mug_drink_1.npz` -> ("mug", "drink"); GRAB's spellings mapped onto the vocabulary."""
    m = _NAME.match(path.stem)
    if not m:
        raise GrabFormatError(f"{path}: the name is not GRAB's <object>_<action>[_<n>].npz")
    action = m["action"]
    return m["object"], ACTION_WORDS.get(action, action)


def read_sequence(path: Path) -> Sequence:
    """One GRAB sequence file, checked key by key (GrabFormatError names the file and the key)."""
    try:
        with np.load(path, allow_pickle=True) as npz:
            raw = {k: npz[k] for k in npz.files}
    except Exception as e:  # not a zip, truncated, not an npz
        raise GrabFormatError(f"{path}: not a readable GRAB .npz ({type(e).__name__}: {e})") from e
    data = {k: (v.item() if v.dtype == object and v.shape == () else v) for k, v in raw.items()}

    def get(*keys):
        node = data
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                where = ".".join(keys[: i + 1])
                have = sorted(node) if isinstance(node, dict) else type(node).__name__
                raise GrabFormatError(f"{path}: missing key {where!r} (found {have})")
            node = node[k]
        return node

    scalars = {k: np.asarray(get(k)).item() for k in _SCALARS}
    n, c = int(scalars["n_frames"]), int(scalars["n_comps"])
    arrays = {}
    for keys, dims in _ARRAYS.items():
        a = np.asarray(get(*keys))
        want = tuple({"T": n, "C": c}.get(d, d) if isinstance(d, str) else d for d in dims)
        if a.ndim != len(want) or any(w is not None and g != w for g, w in zip(a.shape, want)):
            shown = ", ".join("n_frames" if d == "T" else "n_comps" if d == "C" else str(d or "N") for d in dims)
            wanted = ", ".join(str(w if w is not None else "N") for w in want)
            raise GrabFormatError(f"{path}: key {'.'.join(keys)!r} has shape {a.shape}, expected ({shown}) = "
                                  f"({wanted})")
        arrays[keys] = a
    paths = {keys: str(get(*keys)) for keys in _PATHS}
    subject = re.fullmatch(r"s(\d+)", str(scalars["sbj_id"]))
    if subject is None:
        raise GrabFormatError(f"{path}: key 'sbj_id' is {scalars['sbj_id']!r}, expected s1 .. s10")
    obj, intent = parse_name(path)
    return Sequence(path=path, subject=int(subject[1]), object=obj, intent=intent,
                    framerate=float(scalars["framerate"]), n_frames=n, arrays=arrays,
                    vtemp=paths[("body", "vtemp")], object_mesh=paths[("object", "object_mesh")])


def resolve_asset(grab_dir: Path, rel: str, what: str, seq: Path) -> Path:
    """GRAB's mesh paths are relative to the parent of the folder holding s1 .. s10."""
    for base in (grab_dir.parent, grab_dir):
        if (base / rel).is_file():
            return base / rel
    raise GrabFormatError(f"{seq}: {what} {rel!r} not found under {grab_dir.parent} (GRAB's tools/ folder)")


def read_mesh_vertices(path: Path) -> np.ndarray:
    import trimesh

    mesh = trimesh.load(path, process=False, force="mesh")
    return np.asarray(mesh.vertices, dtype=np.float64)


# ---- conversion -------------------------------------------------------------------------------


class Converter:
    """GRAB sequences onto the SMPL-X body in the rig's layout (module docstring)."""

    def __init__(self, smplx_model: Path, grab_dir: Path) -> None:
        from service.body.smplx_backend import (
            NUM_BETAS,
            load_smplx_body,
            resolve_model_file,
        )

        self.grab_dir = Path(grab_dir)
        self.body = load_smplx_body(smplx_model)
        self.num_betas = NUM_BETAS
        path = resolve_model_file(smplx_model)
        with np.load(path, allow_pickle=False) as m:
            self.v_template = np.asarray(m["v_template"], np.float64)
            self.shapedirs = np.asarray(m["shapedirs"][..., :NUM_BETAS], np.float64)
            self.hands = {s: (np.asarray(m[f"hands_components{s}"], np.float64),
                              np.asarray(m[f"hands_mean{s}"], np.float64)) for s in "lr"}
        self._betas: dict[str, np.ndarray] = {}
        self._base: dict[str, np.ndarray] = {}

    def betas(self, seq: Sequence) -> np.ndarray:
        """(NUM_BETAS,) fitted to the subject's mesh (cached per mesh)."""
        if seq.vtemp not in self._betas:
            mesh = resolve_asset(self.grab_dir, seq.vtemp, "subject mesh (body.vtemp)", seq.path)
            v = read_mesh_vertices(mesh)
            if v.shape != self.v_template.shape:
                raise GrabFormatError(f"{mesh}: the subject mesh has {v.shape[0]} vertices, the SMPL-X model "
                                      f"{self.v_template.shape[0]} (GRAB's meshes are SMPL-X's topology)")
            a = self.shapedirs.reshape(-1, self.num_betas)
            self._betas[seq.vtemp] = np.linalg.lstsq(a, (v - self.v_template).reshape(-1), rcond=None)[0]
        return self._betas[seq.vtemp]

    def local_rotations(self, seq: Sequence, frames: np.ndarray) -> torch.Tensor:
        """(F, 53, 3, 3) rig rotations from SMPL-X's local axis-angles (hands from PCA + mean)."""
        import roma

        p = {k[-1]: v[frames].astype(np.float64) for k, v in seq.arrays.items() if k[0] == "body"}
        hands = []
        for s, key in (("l", "left_hand_pose"), ("r", "right_hand_pose")):
            comps, mean = self.hands[s]
            coeffs = p[key]
            hands.append(coeffs @ comps[: coeffs.shape[1]] + mean)  # (F, 45)
        aa = np.concatenate([p["global_orient"], p["body_pose"], np.zeros((len(frames), 9)), *hands], 1)
        rot = roma.rotvec_to_rotmat(torch.from_numpy(aa.reshape(len(frames), 55, 3)))  # (F, 55, 3, 3)
        eye = torch.eye(3, dtype=rot.dtype).expand(len(frames), 1, 3, 3)
        return torch.cat([eye if s < 0 else rot[:, s:s + 1] for s in self.body.smplx_joint_of_rig], 1)

    def convert(self, seq: Sequence, key_frames: np.ndarray, full_frames: np.ndarray) -> dict:
        """Keyframe and full-rate arrays of one take (frames index GRAB's frames; [0] the grasp)."""
        import roma

        from service.body.frame import ANNY_TO_PUBLIC
        from service.body.rotations import matrix_to_rot6d

        zup = ANNY_TO_PUBLIC.double()  # the rotation (x, y, z) -> (x, z, -y) takes any Z-up frame to +Y up
        betas = self.betas(seq)
        b = torch.from_numpy(betas)[None]
        root_offset = self.body.smplx_root_offset(b)[0]  # the Root's rest position, SMPL-X coordinates
        rest = self.body.rest(b.float())
        pelvis_rest = rest.bone_poses[0, 1, :3, 3].double() + root_offset  # J0: SMPL-X's pelvis joint
        pelvis_local = rest.bone_poses[0, 1, :3, 3].double()  # its offset from the Root
        frames = np.concatenate([key_frames, full_frames])
        rot = self.local_rotations(seq, frames)  # (F, 53, 3, 3)
        go = rot[:, 1]  # SMPL-X's global orientation (the pelvis)
        # Turn about +Y so that the body faces +Z at the grasp (SMPL-X faces +Z in its model frame).
        facing = zup @ go[0] @ torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
        yaw = roma.rotvec_to_rotmat(torch.tensor([0.0, -float(torch.atan2(facing[0], facing[2])), 0.0],
                                                 dtype=torch.float64))
        world = yaw @ zup  # GRAB world -> public
        rot[:, 1] = world @ go
        transl = torch.from_numpy(seq.arrays[("body", "params", "transl")][frames].astype(np.float64))
        root = (pelvis_rest + transl) @ world.T - pelvis_local  # (F, 3)
        shift = torch.tensor([float(root[0, 0]), 0.0, float(root[0, 2])], dtype=torch.float64)
        root = root - shift

        o_rot = roma.rotvec_to_rotmat(torch.from_numpy(
            seq.arrays[("object", "params", "global_orient")][frames].astype(np.float64))).transpose(-1, -2)
        o_t = torch.from_numpy(seq.arrays[("object", "params", "transl")][frames].astype(np.float64))
        w_rot = world @ o_rot  # mesh -> public, (F, 3, 3)
        w_t = o_t @ world.T - shift
        base = torch.from_numpy(self.base_centre(seq, w_rot[0], w_t[0]))  # mesh coordinates
        turn = roma.rotvec_to_rotmat(torch.tensor([0.0, np.pi, 0.0], dtype=torch.float64))
        obj_rot = w_rot @ w_rot[0].T @ turn  # object frame -> world
        obj_t = (w_rot @ base) + w_t

        parts = seq.arrays[("contact", "object")][frames]
        contact = np.stack([np.isin(parts, list(LEFT_HAND_PARTS)).any(1),
                            np.isin(parts, list(RIGHT_HAND_PARTS)).any(1)], 1).astype(np.float32)
        k = len(key_frames)

        def pack(sl: slice) -> dict[str, np.ndarray]:
            return {"rot6d": matrix_to_rot6d(rot[sl].float()).numpy(), "root_transl": root[sl].float().numpy(),
                    "obj_transl": obj_t[sl].float().numpy(), "obj_rot6d": matrix_to_rot6d(obj_rot[sl].float()).numpy(),
                    "contact": contact[sl]}

        return {"key": pack(slice(0, k)), "full": pack(slice(k, None)), "shape": betas.astype(np.float32),
                "hands": contact[0].copy(), "table": obj_t[0].float().numpy(),
                "object_rest": o_rot[0].numpy()}  # mesh -> GRAB's Z-up world, as it stands at the grasp

    def base_centre(self, seq: Sequence, rot0: torch.Tensor, t0: torch.Tensor) -> np.ndarray:
        """The object's base centre (bounding-box centre in x, z; the lowest y) as it stands at the grasp,
        in the mesh's own coordinates."""
        mesh = resolve_asset(self.grab_dir, seq.object_mesh, "object mesh (object.object_mesh)", seq.path)
        v = torch.from_numpy(read_mesh_vertices(mesh)) @ rot0.T + t0  # (V, 3) public
        lo, hi = v.min(0).values, v.max(0).values
        base = torch.stack([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
        return (rot0.T @ (base - t0)).numpy()


# ---- the window -------------------------------------------------------------------------------


def contact_window(seq: Sequence, key_fps: float, keyframes: int, full_fps: float) -> tuple[np.ndarray, np.ndarray]:
    """GRAB frames of the keyframes and of the full-rate frames from the grasp (ValueError if short)."""
    parts = seq.arrays[("contact", "object")]
    hands = np.isin(parts, list(LEFT_HAND_PARTS | RIGHT_HAND_PARTS)).any(1)
    if not hands.any():
        raise ValueError("no frame where a hand touches the object")
    start = int(np.argmax(hands))
    duration = (keyframes - 1) / key_fps
    key = start + np.round(np.arange(keyframes) * seq.framerate / key_fps).astype(int)
    full = start + np.round(np.arange(round(duration * full_fps) + 1) * seq.framerate / full_fps).astype(int)
    if key[-1] >= seq.n_frames:
        raise ValueError(f"{seq.n_frames - start} frames after the grasp (frame {start}), fewer than "
                         f"{duration:.2f} s at {seq.framerate:g} fps")
    return key, full


# ---- GRAB's object meshes ----------------------------------------------------------------------


OBJECTS_FOLDER = "objects"  # inside the dataset: an object store (service/objects/store.py)


def prepare_objects(takes: list[dict], grab_dir: Path, out: Path) -> dict:
    """Each GRAB object mesh once, as an uploaded object (service/objects/upload.py: decimated to the
    optimizer's budget, grasp sites, points and intents inferred), stood as it rests at its first
    take's grasp, into `out/objects`; returns {name: id and what was inferred, or the error}."""
    import io

    import trimesh

    from service.objects.store import DiskObjectStore
    from service.objects.upload import UploadError, UploadOptions, prepare

    store = DiskObjectStore(out / OBJECTS_FOLDER)
    result: dict[str, dict] = {}
    for take in takes:
        seq = take["seq"]
        if seq.object in result:
            continue
        path = resolve_asset(grab_dir, seq.object_mesh, "object mesh (object.object_mesh)", seq.path)
        mesh = trimesh.load(path, process=False, force="mesh")
        mesh.apply_transform(_affine(take["object_rest"]))  # upright as on the table (GRAB's world: +Z up)
        buf = io.BytesIO()
        mesh.export(buf, file_type="ply")
        try:
            obj = prepare(buf.getvalue(), UploadOptions(format="ply", name=seq.object, units="m", up="+z"))
        except UploadError as e:
            result[seq.object] = {"file": seq.object_mesh, "error": str(e)}
            continue
        store.put(obj)
        result[seq.object] = {"file": seq.object_mesh, "id": obj.id, "kind": obj.kind,
                              "vertices": len(obj.spec.mesh.vertices), "full_vertices": len(obj.full_mesh.vertices),
                              "grasp_sites": len(obj.spec.sites), "intents": list(obj.intents)}
    return result


def _affine(rot: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot
    return m


# ---- the dataset ------------------------------------------------------------------------------


def find_sequences(grab_dir: Path) -> list[Path]:
    seqs = sorted(grab_dir.glob("s*/*.npz"), key=lambda p: (int(p.parent.name[1:] or 0), p.name)
                  if p.parent.name[1:].isdigit() else (99, p.name))
    if not seqs:
        raise FileNotFoundError(f"{grab_dir} holds no GRAB sequences (expected s1 .. s10/<object>_<action>_<n>.npz)")
    return seqs


def convert_grab(grab_dir: Path, smplx_model: Path, out: Path, *, lift: bool = True,
                 limit: int | None = None, progress: bool = True) -> dict:
    """Write the keyframe dataset of the GRAB sequences under grab_dir; returns meta.json's content."""
    from model_export.synth.generator import SPLIT_OF
    from model_export.synth.sequence import FULL_FPS, KEY_FPS, KEYFRAMES
    from service.vocabulary import INTENTS, OBJECTS

    t0 = time.perf_counter()
    grab_dir, out = Path(grab_dir), Path(out)
    conv = Converter(smplx_model, grab_dir)
    paths = find_sequences(grab_dir)[:limit]
    takes, skipped = [], []
    for i, path in enumerate(paths):
        seq = read_sequence(path)  # a format error stops the run: it names the file and the key
        reason = _skip_reason(seq, lift, INTENTS, OBJECTS, SPLIT_OF)
        if reason is None:
            try:
                key_f, full_f = contact_window(seq, KEY_FPS, KEYFRAMES, FULL_FPS)
            except ValueError as e:
                reason = str(e)
        if reason is not None:
            skipped.append({"file": str(path.relative_to(grab_dir)), "reason": reason})
            continue
        take = conv.convert(seq, key_f, full_f)
        take.update(seq=seq, index=i, grasp_frame=int(key_f[0]))
        takes.append(take)
        if progress:
            print(f"[{i + 1}/{len(paths)}] {path.relative_to(grab_dir)}: {seq.intent} {seq.object}", flush=True)
    if not takes:
        raise ValueError(f"no usable GRAB sequence under {grab_dir}: {skipped[:5]}")
    counts = {}
    for split in SPLITS:
        rs = [t for t in takes if SPLIT_OF[t["seq"].subject] == split]
        counts[split] = len(rs)
        if rs:
            _save(out, split, rs, INTENTS, OBJECTS, KEY_FPS, FULL_FPS)
    grab_objects = prepare_objects(takes, grab_dir, out)
    meta = _meta(conv, takes, skipped, counts, grab_dir, lift, KEYFRAMES, KEY_FPS, FULL_FPS, INTENTS, OBJECTS,
                 SPLIT_OF, time.perf_counter() - t0)
    meta["grab_objects"] = grab_objects
    save_meta(out, meta)
    return meta


def _skip_reason(seq: Sequence, lift: bool, intents, objects, split_of) -> str | None:
    if seq.object not in objects:
        return f"object {seq.object!r} is not in the vocabulary"
    if seq.intent not in intents:
        return f"intent {seq.intent!r} is not one of the vocabulary's {len(intents)} intents"
    if seq.intent == "lift" and not lift:
        return "lift (dropped by --no-lift, as the paper does)"
    if seq.subject not in split_of:
        return f"subject s{seq.subject} is not one of GRAB's s1 .. s10"
    return None


def _save(out: Path, split: str, rs: list[dict], intents, objects, key_fps: float, full_fps: float) -> None:
    key = {name: np.stack([r["key"][name] for r in rs]) for name in rs[0]["key"]}
    key.update(
        shape=np.stack([r["shape"] for r in rs]),
        intent=np.array([intents.index(r["seq"].intent) for r in rs], np.int64),
        object=np.array([objects.index(r["seq"].object) for r in rs], np.int64),
        subject=np.array([r["seq"].subject for r in rs], np.int64),
        fps=np.full(len(rs), key_fps, np.float32),
        hands=np.stack([r["hands"] for r in rs]),
        index=np.array([r["index"] for r in rs], np.int64),
        table=np.stack([r["table"] for r in rs]),
        grasp_frame=np.array([r["grasp_frame"] for r in rs], np.int64),
    )
    save_split(out, split, key)
    full = {name: np.stack([r["full"][name] for r in rs]) for name in rs[0]["full"]}
    full.update(length=np.full(len(rs), full["rot6d"].shape[1], np.int64),
                fps=np.full(len(rs), full_fps, np.float32), index=key["index"])
    save_split(out, split, full, full=True)


def _meta(conv: Converter, takes, skipped, counts, grab_dir, lift, keyframes, key_fps, full_fps, intents, objects,
          split_of, seconds: float) -> dict:
    from service.body.skeleton import JOINT_NAMES

    by_split = {s: {(t["seq"].intent, t["seq"].object) for t in takes if split_of[t["seq"].subject] == s}
                for s in SPLITS}
    heldout = sorted(by_split["test"] - by_split["train"] - by_split["val"])
    return {
        "source": SOURCE, "grab_dir": str(grab_dir), "lift": lift,
        "body_model": conv.body.name, "rig": conv.body.rig, "joint_names": list(JOINT_NAMES),
        "shape_params": list(conv.body.shape_params), "intents": list(intents), "objects": list(objects),
        "keyframes": keyframes, "keyframe_fps": key_fps, "full_fps": full_fps,
        "splits": {s: sorted(k for k, v in split_of.items() if v == s) for s in SPLITS},
        "counts": counts, "heldout_pairs": [list(p) for p in heldout],
        "subjects": {str(t["seq"].subject): [float(x) for x in t["shape"]] for t in takes},
        "skipped": skipped, "conversion_seconds": round(seconds, 1),
    }


# ---- the command ------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--grab-dir", required=True, help="GRAB's folder holding s1 .. s10 (its tools/ beside it)")
    parser.add_argument("--smplx-model", required=True, help="your SMPL-X model .npz (or a folder holding "
                        "SMPLX_NEUTRAL.npz)")
    parser.add_argument("--out", required=True, help="the dataset folder to write")
    parser.add_argument("--no-lift", action="store_true", help="drop the lift sequences, as the paper does")
    parser.add_argument("--limit", type=int, default=None, help="the first N sequence files (sorted)")
    parser.add_argument("--json", action="store_true", help="print meta.json's content")


def run(args: argparse.Namespace) -> int:
    try:
        meta = convert_grab(Path(args.grab_dir), Path(args.smplx_model), Path(args.out), lift=not args.no_lift,
                            limit=args.limit, progress=not args.json)
    except (GrabFormatError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"imos data grab: {e}") from None
    if args.json:
        print(json.dumps(meta, indent=1))
    else:
        print(f"{sum(meta['counts'].values())} takes ({meta['counts']}), {len(meta['skipped'])} skipped, "
              f"in {meta['conversion_seconds']} s -> {args.out}")
    return 0
