"""Export a trained model to a service bundle: `imos export --checkpoint CKPT --out DIR`.

Writes single-file ONNX graphs (no external data files; dynamic batch) of the per-frame steps of
`model_export.model` -- the condition encoder, the arm step and the body step (the root and contact
heads are outputs of the body step's decoder: root (B,3), contact_logits (B,2)), or the whole step
for the no-decoupling ablation -- plus `weights.npz` (the torch state dict as plain arrays, for the
torch-vs-onnxruntime benchmark and re-export; the service never loads it) and `manifest.json`
(docs/ARCHITECTURE.md, "Model bundle"; see `service.runtime.bundle`).

The noise z is a graph input (unit noise, scaled by the prior inside the graph), so the service
draws it from a seeded generator. Parity: the torch model (`unroll`) and the ONNX graphs (through
the service's own numpy rollout, `service.runtime.networks.Networks`) roll out the same
conditions, seed frames, object trajectory and noise over a whole sequence; if the largest absolute
difference of any output exceeds `tolerance` (1e-4) the export fails and leaves no bundle behind.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import hashlib
import math
import io
import json
import platform
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

import model_export.model as M
from model_export.model import IMoS, ModelConfig, unroll
from service.body.skeleton import ARM_JOINTS, BODY_JOINTS, FINGER_JOINTS, JOINT_NAMES, ROOT_JOINT
from service.runtime.bundle import FORMAT, FORMAT_VERSION, file_sha256, load_bundle, write_manifest

OPSET = 17
PARITY_TOLERANCE = 1e-4
WEIGHTS_FILE = "weights.npz"


class ExportError(RuntimeError):
    pass


# ---- graphs ------------------------------------------------------------------------------------


def graph_specs(cfg: ModelConfig) -> dict[str, dict]:
    """Per graph: its file, inputs and outputs with their shapes ('B' = the dynamic batch)."""
    k, p, o = cfg.k, cfg.phi_dim, 9
    specs = {"condition_encoder": {
        "inputs": {"object_onehot": ["B", cfg.n_objects], "text_emb": ["B", cfg.text_dim],
                   "shape": ["B", cfg.shape_dim], **({"hands": ["B", 2]} if cfg.hands_input else {})},
        "outputs": {"phi": ["B", p]}}}
    if cfg.decoupled:
        specs["arm_step"] = {
            "inputs": {"phi": ["B", p], "past_arm": ["B", k, 6, 6], "past_obj": ["B", k, o],
                       "z": ["B", cfg.arm_latent]},
            "outputs": {"arm": ["B", 6, 6]}}
        specs["body_step"] = {
            "inputs": {"phi": ["B", p], "past_body": ["B", k, 16, 6], "arm": ["B", 6, 6], "past_obj": ["B", k, o],
                       "past_root": ["B", k, 3], "z": ["B", cfg.body_latent]},
            "outputs": {"body": ["B", 16, 6], "root": ["B", 3], "contact_logits": ["B", 2]}}
    else:
        specs["whole_step"] = {
            "inputs": {"phi": ["B", p], "past_pose": ["B", k, 22, 6], "past_obj": ["B", k, o],
                       "past_root": ["B", k, 3], "z": ["B", cfg.body_latent]},
            "outputs": {"pose": ["B", 22, 6], "root": ["B", 3], "contact_logits": ["B", 2]}}
    for name, spec in specs.items():
        if name != "condition_encoder" and cfg.phase_input:
            spec["inputs"]["progress"] = ["B", 1]
        spec["file"] = f"{name}.onnx"
    return specs


def _flat(x: torch.Tensor) -> torch.Tensor:  # (B, ...) -> (B, prod): one Flatten node
    return torch.flatten(x, 1)


def _gram_schmidt_6d(x: torch.Tensor) -> torch.Tensor:
    """model.gram_schmidt_6d for (B, J, 6), written with constant-shape ops only."""
    j = x.shape[1] if isinstance(x.shape[1], int) else int(x.shape[1])
    m = x.reshape(-1, j, 3, 2)
    a, b = m[..., 0], m[..., 1]
    a = _normalize(a)
    b = _normalize(b - (a * b).sum(-1, keepdim=True) * a)
    return torch.stack([a, b], -1).reshape(-1, j, 6)


def _normalize(v: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:  # F.normalize without its Expand
    return v / torch.linalg.vector_norm(v, dim=-1, keepdim=True).clamp_min(eps)


def _attention_forward(self, past: torch.Tensor) -> torch.Tensor:
    """JointAttention.forward with constant reshapes (the batch as -1), same arithmetic."""
    d = self.qkv.in_features
    j, k6 = self.n_joints, self.embed.in_features
    joints = past.permute(0, 2, 1, 3).reshape(-1, j, k6)
    x = self.embed(joints) + self.pos  # (B, J, d)
    dh = d // self.heads
    q, kk, v = (t.reshape(-1, j, self.heads, dh).transpose(1, 2) for t in self.qkv(x).split(d, -1))
    att = torch.softmax(q @ kk.transpose(-1, -2) / math.sqrt(dh), -1)
    y = (att @ v).transpose(1, 2).reshape(-1, j, d)
    return self.read_out(self.norm(x + self.proj(y)), joints)  # M.flat is _flat here


def fold_batchnorm(model: IMoS) -> IMoS:
    """A copy of the model (eval) with each Linear -> BatchNorm pair folded into the Linear (the
    BatchNorm becomes an Identity): the same function on the running statistics, fewer nodes."""
    model = copy.deepcopy(model).eval()
    for block in model.modules():
        if isinstance(block, M.Block):
            lin, bn = block[0], block[1]
            if not isinstance(bn, torch.nn.BatchNorm1d):
                continue
            with torch.no_grad():
                scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
                lin.weight.mul_(scale[:, None])
                lin.bias.copy_((lin.bias - bn.running_mean) * scale + bn.bias)
            block[1] = torch.nn.Identity()
    return model


@contextlib.contextmanager
def export_friendly():
    """While exporting: the model's reshapes of the batch dimension by its traced size become
    constant-shape reshapes (-1 for the batch), so each graph has a few dozen nodes fewer and
    no Shape/Gather/Concat chains; the arithmetic is the same (parity checks it)."""
    saved = (M.flat, M.gram_schmidt_6d, M.JointAttention.forward)
    M.flat, M.gram_schmidt_6d, M.JointAttention.forward = _flat, _gram_schmidt_6d, _attention_forward
    try:
        yield
    finally:
        M.flat, M.gram_schmidt_6d, M.JointAttention.forward = saved


def _example(shape: list, batch: int, gen: torch.Generator) -> torch.Tensor:
    return torch.randn(*[batch if d == "B" else d for d in shape], generator=gen)


def export_graphs(model: IMoS, out: Path, opset: int = OPSET) -> dict[str, dict]:
    """Write each step graph as one self-contained .onnx file; returns the specs."""
    import onnx

    specs = graph_specs(model.cfg)
    steps = fold_batchnorm(model).steps()  # eval mode: BatchNorm on its running statistics, folded
    gen = torch.Generator().manual_seed(0)
    for name, spec in specs.items():
        args = tuple(_example(s, 2, gen) for s in spec["inputs"].values())
        names = list(spec["inputs"]) + list(spec["outputs"])
        buf = io.BytesIO()
        with warnings.catch_warnings(), torch.no_grad(), export_friendly():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(steps[name], args, buf, dynamo=False, opset_version=opset, do_constant_folding=True,
                              input_names=list(spec["inputs"]), output_names=list(spec["outputs"]),
                              dynamic_axes={n: {0: "B"} for n in names})
        proto = onnx.load_from_string(buf.getvalue())
        proto.doc_string = f"IMoS {name}"
        onnx.checker.check_model(proto)
        # One file, weights inside: never external data (the graphs are a few MB at most).
        onnx.save_model(proto, str(out / spec["file"]), save_as_external_data=False)
    return specs


def save_weights(model: IMoS, path: Path) -> None:
    arrays = {name: t.detach().cpu().numpy() for name, t in model.state_dict().items()}
    np.savez(path, **arrays)


def load_weights(path: Path, cfg: dict) -> IMoS:
    """The torch model back from a bundle's weights.npz and manifest['model_config']."""
    model = IMoS(ModelConfig.from_dict(cfg))
    with np.load(path) as data:
        state = {name: torch.from_numpy(data[name].copy()) for name in data.files}
    model.load_state_dict(state)
    return model.eval()


# ---- parity ------------------------------------------------------------------------------------


def parity_inputs(cfg: ModelConfig, table: np.ndarray, n_frames: int, batch: int = 8, seed: int = 0) -> dict:
    """Conditions, seed frames, a smooth object trajectory and unit noise, as numpy float32."""
    rng = np.random.default_rng(seed)
    import roma

    obj = rng.integers(0, cfg.n_objects, batch)
    intent = rng.integers(0, len(table), batch)
    shape = rng.uniform(0.0, 1.0, (batch, cfg.shape_dim)).astype(np.float32)
    rv = torch.as_tensor(rng.normal(0, 0.25, (batch, 22, 3)), dtype=torch.float32)
    pose0 = roma.rotvec_to_rotmat(rv)[..., :, :2].reshape(batch, 22, 6).numpy()
    root0 = np.stack([np.zeros(batch), rng.uniform(0.85, 0.95, batch), np.zeros(batch)], -1).astype(np.float32)
    s = np.linspace(0, 1, n_frames)[None, :, None]
    start = np.stack([rng.uniform(-0.2, 0.2, batch), rng.uniform(0.75, 0.9, batch), rng.uniform(0.3, 0.4, batch)], -1)
    transl = start[:, None] + s * rng.normal(0, 0.2, (batch, 1, 3))
    orv = torch.as_tensor(s * rng.normal(0, 0.6, (batch, 1, 3)), dtype=torch.float32)
    orot = roma.rotvec_to_rotmat(orv)[..., :, :2].reshape(batch, n_frames, 6).numpy()
    lat = (cfg.arm_latent if cfg.decoupled else 0) + cfg.body_latent
    hands = np.eye(3, 2, dtype=np.float32)[rng.integers(0, 3, batch)]
    hands[(hands.sum(-1) == 0)] = 1.0  # left, right or both
    return {
        "onehot": np.eye(cfg.n_objects, dtype=np.float32)[obj], "text": table[intent].astype(np.float32),
        "hands": hands,
        "shape": shape, "pose0": pose0.astype(np.float32), "root0": root0,
        "obj": np.concatenate([transl, orot], -1).astype(np.float32),
        "noise": rng.standard_normal((batch, n_frames - 1, lat)).astype(np.float32),
    }


@torch.no_grad()
def torch_rollout(model: IMoS, x: dict) -> dict[str, np.ndarray]:
    """The torch model's rollout of `parity_inputs` (frames 1..T-1)."""
    model.eval()
    n_frames = x["obj"].shape[1]
    t = {k: torch.from_numpy(v) for k, v in x.items()}
    phi = model.encoder(t["onehot"], t["text"], t["shape"], t["hands"])
    pose = t["pose0"][:, None].expand(-1, n_frames, -1, -1).contiguous()
    root = t["root0"][:, None].expand(-1, n_frames, -1).contiguous()
    out = unroll(model, phi, pose, root, t["obj"], noise=t["noise"])
    return {"phi": phi.numpy(), "pose": out["pose"].numpy(), "root": out["root"].numpy(),
            "contact": out["contact"].numpy()}


def onnx_rollout(networks, x: dict) -> dict[str, np.ndarray]:
    """The service's numpy + onnxruntime rollout of the same inputs (frames 1..T-1)."""
    phi = networks.encode(x["onehot"], x["text"], x["shape"], x["hands"])
    out = networks.rollout(phi, x["pose0"], x["root0"], x["obj"][:, 0], x["noise"], x["obj"].shape[1],
                           obj_traj=x["obj"])
    return {"phi": phi, "pose": out["pose"][:, 1:], "root": out["root"][:, 1:], "contact": out["contact"][:, 1:]}


def parity(model: IMoS, bundle_dir: Path, n_frames: int, batch: int = 8, seed: int = 0) -> dict[str, float]:
    """Largest absolute difference per output between torch and the exported graphs, at batch
    `batch` and batch 1; 'max_abs' is the largest of all."""
    from service.runtime.networks import Networks

    bundle = load_bundle(bundle_dir, ort_threads=1)
    networks = Networks(bundle)
    table = bundle.intent_table
    x = parity_inputs(model.cfg, table, n_frames, batch, seed)
    ref = torch_rollout(model, {**x, "noise": networks.scaled_noise(x["noise"])})  # the noise the graphs get
    got = onnx_rollout(networks, x)
    diffs = {name: float(np.abs(ref[name] - got[name]).max()) for name in ref}
    one = {k: v[:1] for k, v in x.items()}
    got1 = onnx_rollout(networks, one)
    diffs["batch1"] = max(float(np.abs(ref[name][:1] - got1[name]).max()) for name in ref)
    diffs["max_abs"] = max(diffs.values())
    return diffs


# ---- the bundle --------------------------------------------------------------------------------


def _run_info(checkpoint: Path) -> tuple[dict, dict]:
    """run.json beside the checkpoint and the training dataset's meta.json, where they exist."""
    run, data_meta = {}, {}
    run_path = Path(checkpoint).parent / "run.json"
    if run_path.is_file():
        run = json.loads(run_path.read_text())
        meta_path = Path(run.get("data", "")) / "meta.json"
        if run.get("data") and meta_path.is_file():
            data_meta = json.loads(meta_path.read_text())
    return run, data_meta


def build_manifest(model: IMoS, meta: dict, specs: dict, *, name: str, keyframe_fps: float,
                   run: dict | None = None, data_meta: dict | None = None, description: str = "") -> dict:
    cfg = model.cfg
    run, data_meta = run or {}, data_meta or {}
    training = {
        "data_id": meta.get("train_data"),
        "data_source": {k: data_meta[k] for k in ("source", "generator_version", "seed", "limit", "counts",
                                                   "heldout_pairs", "takes_per_pair", "chained_fraction", "chained")
                        if k in data_meta},
        "seed": meta.get("seed"), "ablation": meta.get("ablation", "none"),
        "settings": run.get("config", {}),
        "parameters": meta.get("parameters"), "flops_per_frame": meta.get("flops_per_frame"),
        **{k: meta[k] for k in ("train_seconds", "best_seconds", "epochs_done", "best_epoch", "best_val",
                                "seconds_per_epoch") if k in meta},
        "n_train": run.get("n_train"), "n_val": run.get("n_val"),
    }
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "name": name,
        "description": description,
        # The body the networks were trained on (older checkpoints: Anny); a bundle refuses the other.
        "body_model": {**meta.get("body_model", {"name": "anny", "rig": "game_engine"}),
                       "frame": "public: +Y up, facing +Z, metres"},
        "joint_names": list(JOINT_NAMES),
        "joint_groups": {"arms": list(ARM_JOINTS), "body": list(BODY_JOINTS), "fingers": list(FINGER_JOINTS),
                         "root": ROOT_JOINT},
        "pose_order": meta.get("pose_order", "arm joints then body joints (22), 6D, local, relative to rest"),
        "rotation_6d": "first two columns of the rotation matrix, row-major: R[:, :2].reshape(6)",
        "canonical_frame": meta.get("canonical_frame"),
        "T": int(meta["T"]), "k": int(cfg.k), "keyframe_fps": float(keyframe_fps),
        "dims": {"n_objects": cfg.n_objects, "text_dim": cfg.text_dim, "shape_dim": cfg.shape_dim,
                 "phi_dim": cfg.phi_dim, "obj_dim": 9, "n_arm": 6, "n_body": 16, "rot": 6},
        "latent": {"arm": cfg.arm_latent if cfg.decoupled else 0, "body": cfg.body_latent},
        "model_config": cfg.to_dict(),
        "graphs": specs,
        "heads": {"root": "body_step output `root` (canonical frame, absolute)",
                  "contact": "body_step output `contact_logits` [left, right]; sigmoid = holding probability"}
        if cfg.decoupled else {"root": "whole_step output `root`", "contact": "whole_step output `contact_logits`"},
        "noise": "z is a graph input: unit normal noise (B, latent), scaled by the prior's mean and std inside",
        "intents": list(meta["intents"]), "objects": list(meta["objects"]),
        "text_encoder": meta["text_encoder"],
        "intent_embeddings": [[float(v) for v in row] for row in np.asarray(meta["intent_embeddings"], np.float32)],
        "training": training,
        "metrics": dict(meta.get("metrics") or {}),
        "exporter": {"opset": OPSET, "torch": torch.__version__, "python": platform.python_version()},
        "files": {},
    }


def export_bundle(model: IMoS, meta: dict, out: Path, *, name: str | None = None, keyframe_fps: float = 8.0,
                  run: dict | None = None, data_meta: dict | None = None, tolerance: float = PARITY_TOLERANCE,
                  version: str | None = None, description: str = "", guidance: float = 1.0,
                  noise_scale: float = 1.0) -> dict:
    """Export graphs + weights + manifest into `out` (replaced atomically); returns the manifest.
    Raises ExportError (and leaves `out` untouched) if parity fails. guidance != 1: the bundle is
    served with classifier-free guidance of that scale (service/runtime/networks.py); parity is
    checked on the graphs themselves, before it. noise_scale != 1: the runtime feeds that multiple of
    the unit noise (service/runtime/networks.py); parity is checked on unit noise."""
    import onnx

    out = Path(out)
    model = model.eval()
    n_frames = int(meta["T"])
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        t0 = time.perf_counter()
        specs = export_graphs(model, tmp)
        save_weights(model, tmp / WEIGHTS_FILE)
        manifest = build_manifest(model, meta, specs, name=name or out.name, keyframe_fps=keyframe_fps, run=run,
                                  data_meta=data_meta, description=description)
        files = [s["file"] for s in specs.values()] + [WEIGHTS_FILE]
        manifest["files"] = {f: {} for f in files}
        checksums = "".join(file_sha256(tmp / f) for f in files)
        data = str(meta.get("train_data") or "data").split(":")[-1][:8]
        manifest["version"] = version or f"{data}-{hashlib.sha256(checksums.encode()).hexdigest()[:8]}"
        write_manifest(tmp, manifest)  # parity loads the bundle exactly as the service would
        diffs = parity(model, tmp, n_frames)
        if not diffs["max_abs"] <= tolerance:
            raise ExportError(f"parity failed: torch and ONNX rollouts differ by up to {diffs['max_abs']:.3g} "
                              f"(> {tolerance:g}); per output: {diffs}")
        manifest["metrics"]["parity_max_abs"] = diffs["max_abs"]
        manifest["metrics"]["parity"] = {k: v for k, v in diffs.items() if k != "max_abs"}
        if guidance != 1.0:
            manifest["guidance"] = {"scale": float(guidance), "unconditional": "the zero intent embedding",
                                    "trained_text_dropout": (run or {}).get("config", {}).get("text_dropout")}
        if noise_scale != 1.0:
            manifest["noise_scale"] = {"scale": float(noise_scale),
                                       "meaning": "the steps get scale x the unit noise (the truncation trick)"}
        manifest["exporter"]["onnx"] = onnx.__version__
        manifest["exporter"]["export_seconds"] = round(time.perf_counter() - t0, 2)
        manifest = write_manifest(tmp, manifest)
        tmp.chmod(0o755)  # mkdtemp makes it private
        if out.exists():
            shutil.rmtree(out)
        tmp.replace(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return manifest


def export_checkpoint(checkpoint: Path, out: Path, *, name: str | None = None, keyframe_fps: float | None = None,
                      tolerance: float = PARITY_TOLERANCE, description: str = "", guidance: float = 1.0,
                      noise_scale: float = 1.0) -> dict:
    from model_export.train import load_trained

    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise ExportError(f"checkpoint not found: {checkpoint}")
    model, meta = load_trained(checkpoint)
    run, data_meta = _run_info(checkpoint)
    if keyframe_fps is None:
        keyframe_fps = float(data_meta.get("keyframe_fps") or _default_fps())
    return export_bundle(model, meta, out, name=name, keyframe_fps=keyframe_fps, run=run, data_meta=data_meta,
                         tolerance=tolerance, description=description, guidance=guidance, noise_scale=noise_scale)


def _default_fps() -> float:
    from model_export.synth.sequence import KEY_FPS

    return float(KEY_FPS)


# ---- command line ------------------------------------------------------------------------------


def add_export_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, type=Path, help="a training run's best.pt (or last.pt)")
    parser.add_argument("--out", required=True, type=Path, help="bundle folder to write (replaced)")
    parser.add_argument("--name", default=None, help="bundle name (default: the folder's name)")
    parser.add_argument("--keyframe-fps", type=float, default=None,
                        help="keyframe rate of the training data (default: from the run's dataset, else 8)")
    parser.add_argument("--description", default="", help="a line about this model, kept in the manifest")
    parser.add_argument("--tolerance", type=float, default=PARITY_TOLERANCE,
                        help="largest torch-vs-ONNX difference allowed over a whole rollout")
    parser.add_argument("--guidance", type=float, default=1.0,
                        help="classifier-free guidance scale to serve with (1: none; for models trained "
                             "with --text-dropout; choose it on validation, `imos validate --guidance`)")
    parser.add_argument("--noise-scale", type=float, default=1.0,
                        help="serve with this multiple of the unit noise (1: as drawn; < 1 keeps samples nearer "
                             "the prior's mean; choose it on validation)")


def run_export(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    try:
        manifest = export_checkpoint(args.checkpoint, args.out, name=args.name, keyframe_fps=args.keyframe_fps,
                                     tolerance=args.tolerance, description=args.description,
                                     guidance=args.guidance, noise_scale=args.noise_scale)
    except ExportError as e:
        print(f"imos export: {e}", file=sys.stderr)
        return 1
    sizes = {n: f["bytes"] for n, f in manifest["files"].items()}
    print(json.dumps({"out": str(args.out), "name": manifest["name"], "version": manifest["version"],
                      "parity_max_abs": manifest["metrics"]["parity_max_abs"], "bytes": sizes}))
    return 0
