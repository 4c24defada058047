"""`imos evaluate --model DIR --data DIR [--split test] [--repeats 20] --out docs/eval`: the paper's
Table 2 (MPJPE, AVE, FID, recognition accuracy, diversity, multimodality) plus physical measures
(contact, penetration, foot skating, jitter, object-hand drift) and the per-intent semantic checks
of `imos data check`, for the ground truth, this model, its three ablations and two baselines,
separately on the held-out test subject and on the held-out intent-object pairs.

Every generated motion goes through the service's own pipeline: `service.runtime.Synthesizer`
(grasp initialiser, the networks through onnxruntime, the object optimizer, interpolation). Each
test sequence is generated on its own conditions: the subject's shape, its intent and object, the
hands that grasp at frame 0 and its grasp placement (the object's frame-0 position in the data,
which is the character frame the runtime takes `object_position` in: rest root at the origin,
facing +Z). Sample r of every sequence (same seeds for every model) forms repeat r. Chained takes
(`lead` >= 0, `imos data synth --chained-fraction`) start where another intent left the body, which
no request can ask for: they are left out (`config.chained_left_out`), and nearest-neighbour
retrieval never returns a chained train take; `imos evaluate-chains` measures chains.

Protocol (see model_export/metrics.py for the definitions):
- joint metrics and the classifier use the keyframes (15 at 8 fps) of the 23 non-finger joints;
  the physical measures use the full-rate motion (what the service returns, 30 fps), contact and
  penetration every `--frame-step`-th frame, skating, jitter and drift at every frame;
- FID compares the set of generated motions of a repeat with the set of real ones;
- generated rows: repeat r = sample r of each sequence; physical measures on the first
  `--physical-repeats` samples (they cost ~0.2 s a motion); the ground truth and the baselines are
  deterministic, so their repeats are bootstrap resamples of the sequences; diversity and
  multimodality are always computed on the whole set, pairs drawn with the repeat's seed;
- confidence intervals are t intervals over the repeats (metrics.mean_ci).

Sequences can run in `--workers` processes; with `--cache DIR` each (row, sequence) result is
kept, so that an interrupted run, or one with a new ablation bundle, only computes what is missing.
Cost (measured): ~0.7 CPU-s a sequence per bundle for 20 samples, ~0.22 CPU-s per physically
measured motion, ~0.25 CPU-s per deterministic row; see the report's timing section.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import pickle
import platform
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from model_export import metrics as M
from model_export.baselines import TAKE_ARRAYS, Baselines, pose_matrix
from model_export.classifier import Recognizer, joint_positions
from service.limits import SAMPLES_MAX, SEED_MAX

ABLATION_ROWS = ("random-text", "no-attention", "no-decoupling")
BASELINE_ROWS = ("nn-retrieval", "intent-mean")
ROW_ORDER = ("gt", "ours") + ABLATION_ROWS + BASELINE_ROWS
DETERMINISTIC = ("gt",) + BASELINE_ROWS
METRICS = ("mpjpe", "ave", "fid", "accuracy", "diversity", "multimodality", "contact", "penetration_p95_mm",
           "skating_ratio", "jitter", "drift_cm", "semantic_ok_frac")
UNITS = {"mpjpe": "mm", "ave": "m^2", "fid": "feature units^2", "accuracy": "fraction", "diversity": "feature units",
         "multimodality": "feature units", "contact": "fraction of held frames", "penetration_p95_mm": "mm",
         "skating_ratio": "fraction of low foot-frames", "jitter": "m/s^2", "drift_cm": "cm",
         "semantic_ok_frac": "fraction of motions"}
PHYSICAL = ("contact", "penetration_p95_mm", "skating_ratio", "jitter", "drift_cm", "semantic_ok_frac")
FEET = ["sole_heel_l", "sole_toe_l", "sole_heel_r", "sole_toe_r"]
SETS = ("test_subject", "heldout_pairs")


@dataclass
class EvalConfig:
    data: Path
    split: str = "test"
    repeats: int = 20
    physical_repeats: int = 3
    frame_step: int = 3
    seed: int = 0
    limit: int | None = None
    fps: float | None = None  # full-rate output (default: the dataset's full_fps, else 30)
    diversity_pairs: int = 200
    multimodality_pairs: int = 20
    rows: tuple[str, ...] = ROW_ORDER

    def key(self) -> dict:
        d = asdict(self)
        d["data"] = str(self.data)
        d.pop("rows")
        d.pop("limit")
        return d


# ---- bundles -------------------------------------------------------------------------------------


def base_row(row: str) -> str:
    """'no-attention@seed1' -> 'no-attention': a row of one seed of a run, named by its run."""
    return row.split("@", 1)[0]


def bundle_ablation(folder: Path) -> str | None:
    try:
        m = json.loads((Path(folder) / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return str((m.get("training") or {}).get("ablation") or "none")


def find_bundles(model: Path, extra: list[str] | None = None) -> dict[str, Path]:
    """Row name -> bundle folder. `model` is this model's bundle (its sibling folders holding a
    bundle of an ablation are taken for that ablation), or a folder of bundles (each labelled by its
    manifest's training.ablation); `extra` items NAME=DIR override."""
    model = Path(model)
    rows: dict[str, Path] = {}
    if (model / "manifest.json").is_file():
        rows["ours"] = model
        parent = model.parent
        siblings = [p for p in sorted(parent.iterdir()) if p.is_dir() and p != model] if parent.is_dir() else []
    else:
        siblings = sorted(p for p in model.iterdir() if p.is_dir()) if model.is_dir() else []
    for p in siblings:
        if not (p / "manifest.json").is_file():
            continue
        ab = bundle_ablation(p)
        if ab in ABLATION_ROWS and ab not in rows:
            rows[ab] = p
        elif ab == "none" and "ours" not in rows:
            rows["ours"] = p
    for item in extra or []:
        name, _, path = item.partition("=")
        if base_row(name) not in ("ours",) + ABLATION_ROWS or not path:
            raise SystemExit(f"--ablation {item!r}: expected NAME=DIR with NAME one of ours, "
                             f"{', '.join(ABLATION_ROWS)}, optionally NAME@seedS for one seed of several")
        rows[name] = Path(path)
    if "ours" not in rows:
        raise SystemExit(f"no model bundle at {model} (a folder with manifest.json, or a folder of bundles)")
    return rows


def bundle_digest(folder: Path) -> str:
    m = json.loads((Path(folder) / "manifest.json").read_text())
    return str(m.get("manifest_sha256") or hashlib.sha256(json.dumps(m, sort_keys=True).encode()).hexdigest())


# ---- the per-process context ---------------------------------------------------------------------


class MemoGrasp:
    """The grasp initialiser with its result kept per request conditions: the same sequence's
    grasp is computed once for all its requests and models (it is deterministic; same numbers)."""

    def __init__(self, grasp, size: int = 8) -> None:
        self.grasp, self.size, self._memo = grasp, size, {}

    def __call__(self, rest, obj, placement=None, hands=("right",), yaw=None):
        pos = None if placement is None else (tuple(round(float(v), 7) for v in placement.position.tolist()),
                                              float(placement.yaw))
        key = (tuple(round(float(v), 6) for v in rest.shape[0].tolist()), obj.name, pos, tuple(hands), yaw)
        if key not in self._memo:
            if len(self._memo) >= self.size:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = self.grasp(rest, obj, placement, hands=hands, yaw=yaw)
        return self._memo[key]

    def __getattr__(self, name):
        return getattr(self.grasp, name)


class Context:
    """What one process needs: body, measurer, data, baselines, synthesisers."""

    def __init__(self, cfg: EvalConfig, bundles: dict[str, str]) -> None:
        from model_export.dataset import load_meta, load_split
        from model_export.synth.check import SequenceMeasurer
        from service.body import load_body_model
        from service.body.landmarks import compute_landmarks
        from service.grasp import GraspInitialiser

        torch.set_num_threads(1)
        self.cfg = cfg
        self.meta = load_meta(cfg.data)
        self.body = load_body_model(self.meta.get("body_model"), progress=False)  # the data's body
        self.landmarks = compute_landmarks(self.body)
        self.measurer = SequenceMeasurer(self.body, self.landmarks)
        self.key = load_split(cfg.data, cfg.split)
        self.full = load_split(cfg.data, cfg.split, full=True)
        self.fps = float(cfg.fps or self.meta.get("full_fps", 30.0))
        self.baselines = None
        if any(r in cfg.rows for r in BASELINE_ROWS):
            self.baselines = Baselines(self.body, load_split(cfg.data, "train"),
                                       load_split(cfg.data, "train", full=True))
        self.synths = {}
        if bundles:
            from service.runtime import Synthesizer

            grasp = MemoGrasp(GraspInitialiser(self.body, self.landmarks))
            for row, path in bundles.items():
                s = Synthesizer(Path(path), self.body, self.landmarks)
                s.grasp = grasp
                self.synths[row] = s


_CTX: Context | None = None
_CTX_INIT_CPU = 0.0


def _init_worker(cfg: EvalConfig, bundles: dict[str, str]) -> None:
    global _CTX, _CTX_INIT_CPU
    c0 = time.process_time()
    _CTX = Context(cfg, bundles)
    _CTX_INIT_CPU = time.process_time() - c0


def _run_one(job: tuple[int, list[str]]) -> dict:
    assert _CTX is not None
    r = evaluate_sequence(_CTX, job[0], set(job[1]))
    r["worker"] = {"pid": os.getpid(), "init_cpu_s": _CTX_INIT_CPU}
    return r


# ---- one sequence --------------------------------------------------------------------------------


def request_seed(seed: int, index: int, chunk: int) -> int:
    """A request seed in the service's range [0, SEED_MAX] for (run seed, sequence, chunk)."""
    return int(np.random.SeedSequence([seed, index, chunk]).generate_state(1, np.uint32)[0]) & SEED_MAX


def motion_take(m) -> dict[str, np.ndarray]:
    """A service Motion -> take arrays (rot6d, root, object translation and 6D rotation, contact)."""
    from service.body.rotations import matrix_to_rot6d, quat_to_matrix

    rot = quat_to_matrix(torch.as_tensor(m.rotations, dtype=torch.float32))
    orot = quat_to_matrix(torch.as_tensor(m.object_rotation, dtype=torch.float32))
    code = np.asarray(m.holding)
    return {"rot6d": matrix_to_rot6d(rot).numpy(), "root_transl": np.asarray(m.root_translation, np.float32),
            "obj_transl": np.asarray(m.object_translation, np.float32), "obj_rot6d": matrix_to_rot6d(orot).numpy(),
            "contact": np.stack([(code & 1) > 0, (code & 2) > 0], -1).astype(np.float32)}


def request_fields(ctx: Context, i: int) -> dict:
    k, meta = ctx.key, ctx.meta
    # The hands holding at the grasp frame: an offhand take uses both hands over the take but
    # starts in one (the service refuses `both` for offhand).
    hands = np.asarray(k["contact"][i, 0]) > 0.5
    if not hands.any():
        hands = np.asarray(k["hands"][i]) > 0.5
    hand = "both" if hands.all() else ("left" if hands[0] else "right")
    names = meta.get("shape_params") or ["gender", "age", "muscle", "weight", "height", "proportions"]
    return {"intent": meta["intents"][int(k["intent"][i])], "object": meta["objects"][int(k["object"][i])],
            "shape": {n: float(v) for n, v in zip(names, k["shape"][i])},
            "object_position": tuple(float(v) for v in k["obj_transl"][i, 0]), "hands": hand,
            "keyframes": int(k["rot6d"].shape[1]), "fps": ctx.fps}


def placements(position: tuple[float, float, float], step: float = 0.025, steps: int = 8):
    """The data's grasp placement, then the same moved toward the character in `step`s (the data
    generator keeps grasps that miss by a few cm; the service refuses those), then the service's
    default placement (None)."""
    yield position
    x, y, z = position
    for k in range(1, steps + 1):
        yield (x, y, z - k * step)
    yield None


def generate(ctx: Context, synth, i: int) -> tuple[list[dict], list[dict], list[str]]:
    """The repeats' samples for sequence i: keyframe takes, full-rate takes, flags. Raises the
    runtime's RequestError when no placement is served."""
    from service.runtime import MotionRequest, UnreachableError

    fields = request_fields(ctx, i)
    flags: list[str] = []
    keys, fulls = [], []
    n, chunk = ctx.cfg.repeats, 0
    tries = placements(fields["object_position"])
    fields["object_position"] = next(tries)
    while len(keys) < n:
        b = min(SAMPLES_MAX, n - len(keys))
        seed = request_seed(ctx.cfg.seed, i, chunk)
        while True:
            try:
                res = synth.generate(MotionRequest(**fields, seed=seed, num_samples=b))
                break
            except UnreachableError:
                nxt = next(tries, "end")
                if nxt == "end":
                    raise
                fields["object_position"] = nxt
                flag = "placement_default" if nxt is None else "placement_moved"
                flags = [f for f in flags if not f.startswith("placement_")] + [flag]
        keys += [motion_take(m) for m in res.keyframes]
        fulls += [motion_take(m) for m in res.motions]
        for m in res.motions:
            flags += [f for f in m.flags if f not in flags]
        chunk += 1
    return keys, fulls, flags


def measure_take(ctx: Context, take: dict, shape, obj, intent: str) -> dict:
    """Physical and semantic measures of one full-rate take (the data check's measurer plus
    skating, jitter, drift and the hand-to-mouth distance)."""
    r = ctx.measurer.measure(take["rot6d"], take["root_transl"], take["obj_transl"], take["obj_rot6d"],
                             take["contact"], shape, obj, intent, ctx.cfg.frame_step)
    with torch.no_grad():
        rest = ctx.body.rest(torch.as_tensor(np.asarray(shape), dtype=torch.float32))
        world = ctx.body.forward_kinematics(rest, torch.as_tensor(take["rot6d"])[None],
                                            torch.as_tensor(take["root_transl"])[None])
        pts = ctx.landmarks.skin_points(ctx.body, rest, world, FEET + ["mouth", "palm_l", "palm_r"])[0].numpy()
        world = world[0]
    f = len(pts)
    feet = pts[:, :4].reshape(f, 2, 2, 3)
    skate, low = M.skating(feet, ctx.fps)
    drift = M.hand_object_drift(pts[:, 5:7], pose_matrix(take["obj_transl"], take["obj_rot6d"]), take["contact"] > 0.5)
    hand_mouth = np.linalg.norm(pts[:, 5:7] - pts[:, 4:5], axis=-1).min(-1)
    return {"contact_frames": int(r["contact_frames"]), "contact_ok": int(r["contact_ok"]),
            "penetration_mm": np.asarray(r["penetration_mm"], np.float32), "skate": skate, "low": low,
            "jitter": M.jitter(world[..., :3, 3].numpy(), ctx.fps), "drift_m": drift,
            "semantic_ok": bool(r["semantic_ok"]), "foot_slide_cm": float(r["foot_slide_cm"]),
            "joint_limit_violations": int(r["joint_limit_violations"]),
            "hand_mouth": hand_mouth.astype(np.float32)}


def evaluate_sequence(ctx: Context, i: int, rows: set[str] | None = None) -> dict:
    """The rows (default: all of the context's) for test sequence i: keyframe joints
    (repeats, T, 23, 3), physical measures per measured sample, flags, seconds."""
    from service.objects import get_object

    cfg, k, f = ctx.cfg, ctx.key, ctx.full
    intent, obj_name = ctx.meta["intents"][int(k["intent"][i])], ctx.meta["objects"][int(k["object"][i])]
    obj = get_object(obj_name)
    shape = k["shape"][i]
    length = int(f["length"][i]) if "length" in f else f["rot6d"].shape[1]
    out: dict = {"index": int(i), "intent": int(k["intent"][i]), "object": int(k["object"][i]), "rows": {}}
    rows = set(cfg.rows) if rows is None else set(rows)

    def record(row: str, keys: list[dict], fulls: list[dict], flags: list[str], t0: float, c0: float) -> None:
        rot = np.stack([t["rot6d"] for t in keys])
        root = np.stack([t["root_transl"] for t in keys])
        joints = joint_positions(ctx.body, rot, root, np.repeat(shape[None], len(keys), 0))
        phys = [measure_take(ctx, t, shape, obj, intent) for t in fulls]
        out["rows"][row] = {"joints": joints.astype(np.float32), "phys": phys, "flags": flags,
                            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}

    if "gt" in rows:
        t0, c0 = time.perf_counter(), time.process_time()
        record("gt", [{a: k[a][i] for a in TAKE_ARRAYS}], [{a: f[a][i, :length] for a in TAKE_ARRAYS}], [], t0, c0)
    if ctx.baselines is not None and rows & set(BASELINE_ROWS):
        nbr = ctx.baselines.neighbours(int(k["intent"][i]), int(k["object"][i]), k["obj_transl"][i, 0], shape,
                                       k["hands"][i])[0]
        if "nn-retrieval" in rows:
            t0, c0 = time.perf_counter(), time.process_time()
            record("nn-retrieval", [ctx.baselines.retrieve(nbr, shape)],
                   [ctx.baselines.retrieve(nbr, shape, full=True)], [f"neighbour:{nbr}"], t0, c0)
        if "intent-mean" in rows:
            t0, c0 = time.perf_counter(), time.process_time()
            ii, hands = int(k["intent"][i]), k["hands"][i]
            record("intent-mean", [ctx.baselines.intent_mean(ii, hands, shape, nbr)],
                   [ctx.baselines.intent_mean(ii, hands, shape, nbr, full=True)], [], t0, c0)
    from service.runtime import RequestError

    for row, synth in ctx.synths.items():
        if row not in rows:
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            keys, fulls, flags = generate(ctx, synth, i)
        except RequestError as e:  # the service refuses every placement of this sequence: excluded, counted
            out["rows"][row] = {"error": str(e), "flags": ["unservable"], "wall_s": time.perf_counter() - t0,
                                "cpu_s": time.process_time() - c0}
            continue
        record(row, keys, fulls[:cfg.physical_repeats], flags, t0, c0)
    return out


# ---- running -------------------------------------------------------------------------------------


def cache_folder(cache: Path, cfg: EvalConfig, data_id: str) -> Path:
    key = {"cfg": cfg.key(), "data": data_id, "version": 5}  # 5: offhand takes requested with their starting hand
    return Path(cache) / hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


# The code a generated row runs besides the bundle (the service less its HTTP, deploy and file
# export layers): a change to it (the two-hand grip, the optimizer) must not reuse cached rows.
SERVING_CODE_SKIPS = ("api", "deploy", "export", "static")


@functools.lru_cache(maxsize=4)
def serving_code_digest(root: Path | None = None) -> str:
    """sha256 over the serving code's Python sources (root: service/, less SERVING_CODE_SKIPS)."""
    root = Path(__file__).resolve().parents[1] / "service" if root is None else Path(root)
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] in SERVING_CODE_SKIPS:
            continue
        h.update(str(rel).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def row_key(row: str, bundles: dict[str, str]) -> str:
    """A row's cache name: generated rows also by their bundle's manifest digest and the serving
    code's (`serving_code_digest`)."""
    if row not in bundles:
        return row
    return f"{row}-{bundle_digest(Path(bundles[row]))[:12]}-{serving_code_digest()[:8]}"


def run_sequences(cfg: EvalConfig, bundles: dict[str, str], indices: list[int], workers: int = 1,
                  cache: Path | None = None, progress: bool = False) -> list[dict]:
    """Per-sequence results (in `indices` order). With `cache`, each (row, sequence) result is kept
    in its own file, so that only missing rows are computed (a new ablation bundle, an interrupted run)."""
    rows = [r for r in cfg.rows if r in DETERMINISTIC or r in bundles]
    keys = {r: row_key(r, bundles) for r in rows}
    results: dict[int, dict] = {}
    todo: list[tuple[int, list[str]]] = []
    for i in indices:
        have: dict = {}
        for row in rows:
            path = cache / keys[row] / f"{i}.pkl" if cache else None
            if path is not None and path.is_file():
                with open(path, "rb") as fh:
                    have[row] = pickle.load(fh)
        if have:
            first = next(iter(have.values()))
            results[i] = {"index": i, "intent": first["intent"], "object": first["object"],
                          "rows": {r: v["row"] for r, v in have.items()}}
        missing = [r for r in rows if r not in have]
        if missing:
            todo.append((i, missing))

    def done(r: dict) -> None:
        i = r["index"]
        merged = results.setdefault(i, {"index": i, "intent": r["intent"], "object": r["object"], "rows": {}})
        merged["rows"].update(r["rows"])
        if "worker" in r:
            merged["worker"] = r["worker"]
        if cache:
            for row, v in r["rows"].items():
                folder = cache / keys[row]
                folder.mkdir(parents=True, exist_ok=True)
                tmp = folder / f"{i}.pkl.tmp"
                with open(tmp, "wb") as fh:
                    pickle.dump({"intent": r["intent"], "object": r["object"], "row": v}, fh)
                tmp.replace(folder / f"{i}.pkl")
        if progress:
            print(json.dumps({"sequence": i, "done": len(results), "of": len(indices),
                              "seconds": {k: round(v["wall_s"], 2) for k, v in r["rows"].items()}}), flush=True)

    need = {r for _, miss in todo for r in miss}
    run_cfg = replace(cfg, rows=tuple(r for r in cfg.rows if r in need))
    run_bundles = {r: p for r, p in bundles.items() if r in need}
    if todo and workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                                 initializer=_init_worker, initargs=(run_cfg, run_bundles)) as pool:
            for r in pool.map(_run_one, todo):
                done(r)
    elif todo:
        c0 = time.process_time()
        ctx = Context(run_cfg, run_bundles)
        init = {"pid": os.getpid(), "init_cpu_s": time.process_time() - c0}
        for i, miss in todo:
            r = evaluate_sequence(ctx, i, set(miss))
            r["worker"] = init
            done(r)
    return [results[i] for i in indices]


# ---- aggregation ---------------------------------------------------------------------------------


def pool_physical(phys: list[dict]) -> dict[str, float]:
    """Set-level physical measures from per-take measures (pooled over frames where it applies)."""
    frames = sum(p["contact_frames"] for p in phys)
    pen = np.concatenate([p["penetration_mm"] for p in phys]) if phys else np.zeros(0)
    low = sum(p["low"] for p in phys)
    return {"contact": sum(p["contact_ok"] for p in phys) / frames if frames else float("nan"),
            "penetration_p95_mm": float(np.percentile(pen, 95)) if len(pen) else 0.0,
            "skating_ratio": sum(p["skate"] for p in phys) / low if low else 0.0,
            "jitter": float(np.mean([p["jitter"] for p in phys])),
            "drift_cm": 100 * float(np.mean([p["drift_m"] for p in phys])),
            "semantic_ok_frac": float(np.mean([p["semantic_ok"] for p in phys]))}


def aggregate(results: list[dict], recognizer: Recognizer, cfg: EvalConfig, intents: list[str],
              rows: list[str]) -> dict:
    """One evaluation set's table: rows -> metric -> {mean, ci95, n}, plus per-intent accuracy and
    semantic checks, flags and a few hand-to-mouth trajectories."""
    errors = {r["index"]: next((r["rows"][row]["error"] for row in rows if "error" in r["rows"].get(row, {})), None)
              for r in results}
    excluded = [i for i, e in errors.items() if e is not None]
    reasons = {str(i): errors[i] for i in excluded}
    results = [r for r in results if errors[r["index"]] is None]
    n = len(results)
    if n == 0:
        return {"n_sequences": 0, "excluded_unservable": excluded, "excluded_reasons": reasons, "rows": {}, "per_intent_accuracy": {},
                "semantic_per_intent": {}, "flags": {}, "seconds_per_sequence": {}, "hand_mouth": []}
    labels = np.array([r["intent"] for r in results])
    label_names = [intents[c] for c in labels]
    rec_labels = np.array([recognizer.intents.index(w) for w in label_names])
    gt = np.stack([r["rows"]["gt"]["joints"][0] for r in results])
    gt_feat, _ = recognizer(gt)
    boots = M.bootstrap_indices(n, cfg.repeats, cfg.seed)
    table: dict = {"n_sequences": n, "excluded_unservable": excluded, "excluded_reasons": reasons, "rows": {}, "per_intent_accuracy": {},
                   "semantic_per_intent": {}, "flags": {}, "seconds_per_sequence": {}}
    for row in rows:
        if any(row not in r["rows"] for r in results):
            continue
        per = {m: [] for m in METRICS + ("mpjpe_frame1",)}
        joints = np.stack([r["rows"][row]["joints"] for r in results], 1)  # (R', N, T, J, 3)
        reps = joints.shape[0]
        feats, preds = recognizer(joints.reshape(-1, *joints.shape[2:]))
        feats, preds = feats.reshape(reps, n, -1), preds.reshape(reps, n)
        err = np.stack([M.mpjpe(joints[s], gt) for s in range(reps)])  # (R', N)
        var = np.stack([M.ave(joints[s], gt) for s in range(reps)])
        phys = [r["rows"][row]["phys"] for r in results]  # N lists over the measured samples
        for rep in range(cfg.repeats):
            det = row in DETERMINISTIC
            s = 0 if det else rep
            if s >= reps:
                break
            idx = boots[rep] if det else np.arange(n)
            per["mpjpe"].append(1000 * float(err[s, idx].mean()))  # mm
            per["mpjpe_frame1"].append(1000 * float(np.linalg.norm(joints[s][idx, 1] - gt[idx, 1], axis=-1).mean()))
            per["ave"].append(float(var[s, idx].mean()))
            per["fid"].append(M.fid(feats[s, idx], gt_feat) if n >= 2 else float("nan"))
            per["accuracy"].append(M.accuracy(preds[s, idx], rec_labels[idx]))
            per["diversity"].append(M.diversity(feats[s], cfg.diversity_pairs, np.random.default_rng([cfg.seed, rep])))
            per["multimodality"].append(M.multimodality(feats[s], rec_labels, cfg.multimodality_pairs,
                                                        np.random.default_rng([cfg.seed, rep, 1])))
            p = 0 if det else rep
            if all(len(ph) > p for ph in phys):
                pooled = pool_physical([phys[x][p] for x in idx])
                for m_, v in pooled.items():
                    per[m_].append(v)
        table["rows"][row] = {m: M.mean_ci(v) for m, v in per.items()}
        if reps > 1:  # how far apart the samples of one request are (the latent's use)
            spread = np.linalg.norm(joints[1:] - joints[:1], axis=-1).mean((0, 2, 3))  # (N,)
            table["rows"][row]["sample_spread_mm"] = {"mean": 1000 * float(spread.mean()), "n": int(n)}
        acc = M.per_class_accuracy(preds.reshape(-1), np.tile(rec_labels, reps), len(recognizer.intents))
        table["per_intent_accuracy"][row] = {w: float(acc[c]) for c, w in enumerate(recognizer.intents)
                                             if np.isfinite(acc[c])}
        sem: dict[str, list] = {}
        for x, ph in enumerate(phys):
            sem.setdefault(label_names[x], []).extend(q["semantic_ok"] for q in ph)
        table["semantic_per_intent"][row] = {w: float(np.mean(v)) for w, v in sorted(sem.items()) if v}
        # Each figure a target names, readable from the row itself.
        table["rows"][row]["semantic_by_intent"] = table["semantic_per_intent"][row]
        if "offhand" in sem:  # offhand's semantic check is the change of hands
            table["rows"][row]["offhand_switch"] = {"mean": float(np.mean(sem["offhand"])), "n": len(sem["offhand"])}
        flags: dict[str, int] = {}
        for r in results:
            for fl in set(r["rows"][row]["flags"]):
                if not fl.startswith("neighbour:"):
                    flags[fl] = flags.get(fl, 0) + 1
        table["flags"][row] = flags
        table["seconds_per_sequence"][row] = {
            "wall": float(np.mean([r["rows"][row]["wall_s"] for r in results])),
            "cpu": float(np.mean([r["rows"][row]["cpu_s"] for r in results]))}
    # A few hand-to-mouth trajectories (mouth intents), for the plot.
    traj = []
    for x, r in enumerate(results):
        if label_names[x] in ("drink", "eat", "brush") and len(traj) < 4:
            traj.append({"intent": label_names[x], "object": r["object"], "index": r["index"],
                         "rows": {row: [q["hand_mouth"].tolist() for q in r["rows"][row]["phys"][:3]]
                                  for row in rows if row in r["rows"]}})
    table["hand_mouth"] = traj
    return table


SEED_METRICS = ("mpjpe", "mpjpe_frame1", "fid", "accuracy", "diversity", "multimodality", "semantic_ok_frac")


def add_seed_means(rows: dict, own_seed: dict[str, str] | None = None) -> None:
    """A run trained with several seeds (rows RUN@seedS) gets the row RUN-seeds (RUN itself for an
    ablation, which has no committed seed): each metric's mean and sd over the seeds, and the seeds.
    `own_seed` names the seed of a plain row that is one of them ({'ours': 'seed1'}: the committed
    model is its run's seed 1, so it is not generated twice)."""
    runs: dict[str, list[str]] = {}
    for row in rows:
        if "@" in row:
            runs.setdefault(base_row(row), []).append(row)
    for run, seeds in runs.items():
        label = {r: r.split("@", 1)[1] for r in seeds}
        if run in rows and (own_seed or {}).get(run):
            seeds = seeds + [run]
            label[run] = own_seed[run]
        name = f"{run}-seeds" if run == "ours" or run in rows else run
        out: dict = {"seeds": sorted(label.values())}
        for m in SEED_METRICS:
            vals = [rows[r][m]["mean"] for r in seeds if (rows[r].get(m) or {}).get("mean") is not None]
            if vals:
                out[m] = {"mean": float(np.mean(vals)), "sd": float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0,
                          "n": len(vals), "per_seed": vals}
        rows[name] = out


def split_sets(results: list[dict], meta: dict) -> dict[str, list[dict]]:
    held = {tuple(p) for p in meta.get("heldout_pairs") or []}
    pair = lambda r: (meta["intents"][r["intent"]], meta["objects"][r["object"]])  # noqa: E731
    return {"test_subject": [r for r in results if pair(r) not in held],
            "heldout_pairs": [r for r in results if pair(r) in held]}


# ---- the command ---------------------------------------------------------------------------------


def load_or_train_classifier(path: Path | None, data: Path, cache: Path | None,
                             epochs: int = 80) -> tuple[Recognizer, Path]:
    from model_export.classifier import train_classifier
    from model_export.train import data_id

    did = data_id(data)
    if path is None:
        path = (cache or Path("runs")) / f"classifier-{did.split(':')[-1]}.pt"
    path = Path(path)
    if not path.is_file():
        print(json.dumps({"training_classifier": str(path)}), flush=True)
        train_classifier(data, path, epochs=epochs)
    rec = Recognizer.load(path)
    if rec.info.get("data_id") not in (None, did):
        print(json.dumps({"warning": f"classifier {path} was trained on {rec.info.get('data_id')}, data is {did}"}))
    return rec, path


def evaluate(cfg: EvalConfig, bundles: dict[str, str], out: Path, *, classifier: Path | None = None,
             workers: int = 1, cache: Path | None = None, progress: bool = False, classifier_epochs: int = 80) -> dict:
    from model_export.dataset import grasp_start_takes, load_meta, load_split
    from model_export.report import write_report
    from model_export.train import data_id

    t_start, c_start = time.perf_counter(), time.process_time()
    if "gt" not in cfg.rows:
        cfg = replace(cfg, rows=("gt",) + tuple(cfg.rows))  # the reference of every metric
    meta = load_meta(cfg.data)
    split_key = load_split(cfg.data, cfg.split)
    n_all = len(split_key["intent"])
    served = grasp_start_takes(split_key).tolist()  # chains have `imos evaluate-chains`
    indices = served if cfg.limit is None else served[:cfg.limit]
    bundles = {r: str(p) for r, p in bundles.items()}
    bundles = {r: p for r, p in bundles.items() if base_row(r) in cfg.rows}
    rows = [r for r in ROW_ORDER if r in cfg.rows and (r in DETERMINISTIC or r in bundles)]
    rows += sorted(r for r in bundles if r not in rows)  # the seeds of runs with several
    cfg = replace(cfg, rows=tuple(dict.fromkeys(tuple(cfg.rows) + tuple(rows))))
    t0, c0 = time.perf_counter(), time.process_time()
    recognizer, clf_path = load_or_train_classifier(classifier, cfg.data, cache, classifier_epochs)
    t_clf, c_clf = time.perf_counter() - t0, time.process_time() - c0
    folder = cache_folder(cache, cfg, data_id(cfg.data)) if cache else None
    t0 = time.perf_counter()
    results = run_sequences(cfg, bundles, indices, workers=workers, cache=folder, progress=progress)
    t_seq = time.perf_counter() - t0
    t0 = time.perf_counter()
    seeds = {r: (json.loads((Path(p) / "manifest.json").read_text()).get("training") or {}).get("seed")
             for r, p in bundles.items()}
    seeds = {r: v for r, v in seeds.items() if v is not None}
    sets = {}
    for name, subset in split_sets(results, meta).items():
        if subset:
            sets[name] = aggregate(subset, recognizer, cfg, meta["intents"], rows)
            add_seed_means(sets[name]["rows"], own_seed={"ours": f"seed{seeds['ours']}"} if "ours" in seeds else None)
    t_agg = time.perf_counter() - t0
    manifests = {r: json.loads((Path(p) / "manifest.json").read_text()) for r, p in bundles.items()}
    report = {
        "rows": sets.get("test_subject", next(iter(sets.values()), {})).get("rows", {}),
        "sets": sets,
        "units": UNITS,
        "config": {**cfg.key(), "limit": cfg.limit, "rows": rows, "workers": workers, "sequences": len(indices),
                   "split_sequences": n_all, "chained_left_out": n_all - len(served), "fps": float(cfg.fps or meta.get("full_fps", 30.0))},
        "data": {"path": str(cfg.data), "id": data_id(cfg.data), "counts": meta.get("counts"),
                 "heldout_pairs": meta.get("heldout_pairs"), "source": meta.get("source"),
                 "generator_version": meta.get("generator_version")},
        "bundles": {r: {"path": p, "name": manifests[r].get("name"), "version": manifests[r].get("version"),
                        "description": manifests[r].get("description", ""),
                        "ablation": (manifests[r].get("training") or {}).get("ablation"),
                        "data_id": (manifests[r].get("training") or {}).get("data_id")} for r, p in bundles.items()},
        "classifier": {"path": str(clf_path), **{k: v for k, v in recognizer.info.items() if k != "log"}},
        "timings": {"total_wall_s": None, "classifier_s": t_clf, "sequences_s": t_seq, "aggregate_s": t_agg,
                    "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}},
    }
    per_row = {}
    for r in results:
        for row, v in r["rows"].items():
            per_row.setdefault(row, []).append((v["wall_s"], v["cpu_s"]))
    report["timings"]["per_sequence"] = {
        row: {"wall_s": float(np.mean([a for a, _ in v])), "cpu_s": float(np.mean([b for _, b in v]))}
        for row, v in per_row.items()}
    seq_cpu = sum(v["cpu_s"] for v in report["timings"]["per_sequence"].values())
    inits = {r["worker"]["pid"]: r["worker"]["init_cpu_s"] for r in results if "worker" in r}
    init_cpu = float(np.mean(list(inits.values()))) if inits else 0.0
    fixed = c_clf + t_agg + init_cpu
    report["timings"]["worker_init_cpu_s"] = init_cpu
    report["timings"]["estimate_full_split"] = {
        "sequences": n_all, "cpu_s_per_sequence": seq_cpu,
        "cpu_s": seq_cpu * n_all + fixed + init_cpu * (max(1, workers) - 1),
        "wall_s_idle": seq_cpu * n_all / max(1, workers) + fixed,
        "note": "CPU seconds measured in this run, scaled to the whole split; wall on idle cores with the "
                "same workers (classifier training included only when this run trained it)"}
    report["timings"]["classifier_cpu_s"] = c_clf
    report["timings"]["total_wall_s"] = time.perf_counter() - t_start
    report["timings"]["total_cpu_s_main"] = time.process_time() - c_start
    write_report(report, Path(out))
    return report


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, type=Path,
                        help="this model's bundle (sibling bundles of ablations are found by their manifest), "
                             "or a folder of bundles")
    parser.add_argument("--data", required=True, type=Path, help="dataset folder (meta.json, splits, *_full.npz)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", required=True, type=Path, help="report folder (README.md, results.json, PNGs)")
    parser.add_argument("--ablation", action="append", default=[], metavar="NAME=DIR",
                        help="an ablation's bundle: random-text, no-attention or no-decoupling (repeatable)")
    parser.add_argument("--classifier", type=Path, default=None,
                        help="recognition classifier (imos train-classifier); trained into --cache when missing")
    parser.add_argument("--physical-repeats", type=int, default=3,
                        help="generated samples per sequence that get the physical measures (the costly part)")
    parser.add_argument("--frame-step", type=int, default=3,
                        help="contact and penetration every n-th full-rate frame (3: 10 of 30 fps)")
    parser.add_argument("--rows", default=",".join(ROW_ORDER), help="comma-separated rows to evaluate")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes")
    parser.add_argument("--cache", default="runs/eval-cache",  # a str: Path('') would be '.', a cache here
                        help="per-sequence results and the default classifier ('' for none)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N sequences of the split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=float, default=None, help="full-rate output (default: the dataset's)")
    parser.add_argument("--classifier-epochs", type=int, default=80)
    parser.add_argument("--progress", action="store_true", help="a JSON line per sequence")


def run_evaluate(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    rows = tuple(r.strip() for r in args.rows.split(",") if r.strip())
    unknown = set(rows) - set(ROW_ORDER)
    if unknown:
        raise SystemExit(f"--rows: unknown {sorted(unknown)}; accepted: {', '.join(ROW_ORDER)}")
    if "gt" not in rows:
        rows = ("gt",) + rows  # the reference of every metric
    cfg = EvalConfig(data=args.data, split=args.split, repeats=args.repeats, physical_repeats=args.physical_repeats,
                     frame_step=args.frame_step, seed=args.seed, limit=args.limit, fps=args.fps, rows=rows)
    bundles = find_bundles(args.model, args.ablation)
    cache = Path(args.cache) if args.cache else None
    report = evaluate(cfg, bundles, args.out, classifier=args.classifier, workers=args.workers, cache=cache,
                      progress=args.progress, classifier_epochs=args.classifier_epochs)
    summary = {row: {m: round(v["mean"], 4) for m, v in vals.items() if m in ("mpjpe", "fid", "accuracy", "contact")}
               for row, vals in report["rows"].items()}
    print(json.dumps({"out": str(args.out), "rows": summary, "seconds": round(report["timings"]["total_wall_s"], 1)}))
    return 0
