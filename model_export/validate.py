"""Validation as the service runs: closed loop, through the runtime's own code.

Each validation exports the model to a bundle (`model_export.export`, parity-checked) and serves the
validation takes with `service.runtime.Synthesizer`: grasp initialiser, the networks in
onnxruntime, the object optimizer, interpolation. Each take is requested on its own conditions
(shape, intent, object, grasp hands and placement, as `imos evaluate` requests them) with one
sampled motion, and scored on what comes back:

    mpjpe_mm          keyframe joint error against the take (23 non-finger joints)
    mpjpe_frame1_mm   the same at keyframe 1 (the first generated frame)
    semantic_ok       the fraction of takes that do their intent (`imos data check`'s semantic check)
    score             mpjpe_mm + 100 * (1 - semantic_ok): lower is better; training keeps its best
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from model_export.classifier import joint_positions
from model_export.evaluate import EvalConfig, MemoGrasp, generate
from model_export.synth.check import semantic_ok
from service.body.rotations import rot6d_to_matrix

FACE = ["mouth", "eye_l", "eye_r", "ear_l", "ear_r", "chest"]  # semantic_ok's face points, in its order
SEMANTIC_WEIGHT_MM = 100.0  # a take that misses its intent costs as much as 100 mm / takes


def take_semantic_ok(body, landmarks, take: dict, shape, obj, intent: str, frame_step: int = 2) -> bool:
    """The data check's semantic test on one full-rate take (arrays over frames)."""
    with torch.no_grad():
        rot = rot6d_to_matrix(torch.as_tensor(take["rot6d"]))[::frame_step]
        root = torch.as_tensor(take["root_transl"])[::frame_step]
        rest = body.rest(torch.as_tensor(np.asarray(shape), dtype=torch.float32))
        world = body.forward_kinematics(rest, rot[None], root[None])
        face = landmarks.skin_points(body, rest, world, FACE)[0]
        obj_t = torch.as_tensor(take["obj_transl"])[::frame_step]
        obj_rot = rot6d_to_matrix(torch.as_tensor(take["obj_rot6d"]))[::frame_step]
        held = torch.as_tensor(take["contact"])[::frame_step] > 0.5
        return bool(semantic_ok(intent, obj, face, world[0], obj_t, obj_rot, held))


class RuntimeValidator:
    """Serves the validation split's takes (at most `limit`, evenly spread) through the runtime.
    Chained takes (`lead` >= 0: they start where another intent left the body, not at a grasp a
    request can ask for) are left out."""

    def __init__(self, data_dir: Path, body, landmarks, *, split: str = "val", limit: int | None = 240,
                 seed: int = 0, fps: float | None = None) -> None:
        from model_export.dataset import grasp_start_takes, load_meta, load_split
        from service.grasp import GraspInitialiser

        self.body, self.landmarks = body, landmarks
        self.meta = load_meta(data_dir)
        key = load_split(data_dir, split)
        served = grasp_start_takes(key)
        n = len(served)
        idx = served if limit is None or limit >= n else served[np.unique(np.linspace(0, n - 1, limit).round().astype(int))]
        self.key = {name: v[idx] for name, v in key.items()}
        self.fps = float(fps or self.meta.get("full_fps", 30.0))
        self.cfg = EvalConfig(data=Path(data_dir), split=split, repeats=1, seed=seed)  # what `generate` reads
        self.grasp = MemoGrasp(GraspInitialiser(body, landmarks), size=len(idx) + 8)  # kept across validations
        self.gt = joint_positions(body, self.key["rot6d"], self.key["root_transl"], self.key["shape"])

    def __len__(self) -> int:
        return len(self.key["intent"])

    def __call__(self, model, meta: dict, workdir: Path | None = None, guidance: float = 1.0) -> dict:
        from model_export.export import export_bundle
        from service.objects import get_object
        from service.runtime import RequestError, Synthesizer

        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(dir=workdir) as tmp:
            export_bundle(model, meta, Path(tmp) / "bundle", keyframe_fps=float(self.meta.get("keyframe_fps", 8.0)))
            synth = Synthesizer(Path(tmp) / "bundle", self.body, self.landmarks)
        synth.grasp = self.grasp
        synth.networks.guidance = guidance
        errors, first, ok, by_intent, unserved = [], [], [], {}, 0
        for i in range(len(self)):
            intent = self.meta["intents"][int(self.key["intent"][i])]
            obj = get_object(self.meta["objects"][int(self.key["object"][i])])
            try:
                keys, fulls, _ = generate(self, synth, i)
            except RequestError:
                unserved += 1
                continue
            pred = joint_positions(self.body, keys[0]["rot6d"][None], keys[0]["root_transl"][None],
                                   self.key["shape"][i][None])[0]
            err = np.linalg.norm(pred - self.gt[i], axis=-1).mean(-1)  # (T,)
            errors.append(err[1:].mean())
            first.append(err[1])
            hit = take_semantic_ok(self.body, self.landmarks, fulls[0], self.key["shape"][i], obj, intent)
            ok.append(hit)
            by_intent.setdefault(intent, []).append(hit)
        mpjpe_mm = 1000 * float(np.mean(errors))
        semantic = float(np.mean(ok))
        return {"mpjpe_mm": mpjpe_mm, "mpjpe_frame1_mm": 1000 * float(np.mean(first)), "semantic_ok": semantic,
                "semantic_by_intent": {k: float(np.mean(v)) for k, v in sorted(by_intent.items())},
                "score": mpjpe_mm + SEMANTIC_WEIGHT_MM * (1.0 - semantic), "takes": len(ok), "unserved": unserved,
                "seconds": round(time.perf_counter() - t0, 2)}


# ---- command line ------------------------------------------------------------------------------


def add_validate_arguments(parser) -> None:
    parser.add_argument("--checkpoint", required=True, type=Path, help="a training run's best.pt")
    parser.add_argument("--data", required=True, type=Path, help="the keyframe dataset it was trained on")
    parser.add_argument("--split", default="val", help="the split to serve (default: val; never choose on test)")
    parser.add_argument("--limit", type=int, default=240, help="takes served, evenly spread (0: all)")
    parser.add_argument("--guidance", default="1", help="classifier-free guidance scales, comma-separated")
    parser.add_argument("--seed", type=int, default=0)


def run_validate(args) -> int:
    """One JSON line per guidance scale: the validation measures, as training selects on them."""
    import json

    from model_export.train import load_trained
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks

    torch.set_num_threads(1)
    model, meta = load_trained(args.checkpoint)
    body = load_body_model(meta.get("body_model", {}).get("name", "anny"))
    validator = RuntimeValidator(args.data, body, compute_landmarks(body), split=args.split,
                                 limit=args.limit or None, seed=args.seed)
    for scale in (float(s) for s in args.guidance.split(",")):
        print(json.dumps({"guidance": scale, **validator(model, meta, guidance=scale)}), flush=True)
    return 0
