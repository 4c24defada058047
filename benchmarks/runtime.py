"""`imos bench [--json]`: the runtime's benchmark, one JSON object.

Networks (onnxruntime, `--threads` intra-op threads, default 1):
  step_ms_p50            one frame, arm step + body step, batch 1
  rollout_ms_p50         condition encoder + the whole autoregressive rollout of T keyframes (15),
                         networks only, 1 sample
  rollout8_ms_p50        the same for 8 samples in one batch
  torch_rollout_ms_p50   the same rollout as rollout_ms_p50 in torch eager (the bundle's weights.npz,
                         needs model_export), one thread, timed in the same run, interleaved
  ort_vs_torch_speedup   torch_rollout_ms_p50 / rollout_ms_p50
  parity_max_abs         largest torch-vs-ONNX difference over a whole rollout (8 samples), measured now
  *_cpu_ms_p50           the same timings as this thread's CPU time (what they cost on a shared machine)
End to end (`Synthesizer.generate`, grasp + networks + forward kinematics + object optimizer +
interpolation to 30 fps; skipped with --no-generate):
  generate_ms_p50, generate8_ms_p50 and the per-stage medians of the 1-sample request
plus the object optimizer's keys (benchmarks/optimizer.py; skipped with --no-optimizer),
the HTTP benchmark's (benchmarks/http_api.py, needs httpx; skipped with --no-http).
Output formats (benchmarks/formats.py; skipped with --no-formats, alone with --formats-only):
  format_<fmt>[_mixamo][_rig]_export_ms_p50 and _bytes_p50 for json, glb, gltf, bvh, fbx.
Medians over `--repeats` runs; these machines are noisy, so compare numbers from one run only.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

TARGETS = {"rollout_ms_p50": 10.0, "parity_max_abs": 1e-4, "ort_vs_torch_speedup": 1.0}


def _median_ms(times: list[float]) -> float:
    return round(1000 * statistics.median(times), 4)


def _inputs(manifest: dict, batch: int, n_frames: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = manifest["dims"]
    table = np.asarray(manifest["intent_embeddings"], np.float32)
    onehot = np.zeros((batch, d["n_objects"]), np.float32)
    onehot[np.arange(batch), rng.integers(0, d["n_objects"], batch)] = 1.0
    ident = np.array([1, 0, 0, 1, 0, 0], np.float32)
    pose0 = np.broadcast_to(ident, (batch, 22, 6)) + rng.normal(0, 0.05, (batch, 22, 6)).astype(np.float32)
    obj = np.concatenate([np.broadcast_to([0.0, 0.8, 0.35], (batch, n_frames, 3)),
                          np.broadcast_to(ident, (batch, n_frames, 6))], -1).astype(np.float32)
    lat = manifest["latent"]["arm"] + manifest["latent"]["body"]
    x = {"onehot": onehot, "text": table[rng.integers(0, len(table), batch)],
         "shape": np.full((batch, 6), 0.5, np.float32),
         "pose0": np.ascontiguousarray(pose0, np.float32),
         "root0": np.broadcast_to(np.array([0.0, 0.9, 0.0], np.float32), (batch, 3)).copy(), "obj": obj,
         "noise": rng.standard_normal((batch, n_frames - 1, lat)).astype(np.float32)}
    # the holding hands at the grasp [left, right]: left, right or both (as model_export.export.parity_inputs)
    hands = np.eye(3, 2, dtype=np.float32)[rng.integers(0, 3, batch)]
    hands[hands.sum(-1) == 0] = 1.0
    return {**x, "hands": hands}


def bench_networks(bundle_dir: Path, repeats: int = 50, threads: int = 1) -> dict:
    import torch

    from service.runtime.bundle import load_bundle
    from service.runtime.synthesizer import Networks

    torch.set_num_threads(threads)
    bundle = load_bundle(bundle_dir, ort_threads=threads)
    net = Networks(bundle)
    n = int(bundle.manifest["T"])
    x1, x8 = _inputs(bundle.manifest, 1, n), _inputs(bundle.manifest, 8, n, seed=1)

    def ort_rollout(x):
        phi = net.encode(x["onehot"], x["text"], x["shape"], x["hands"])
        return net.rollout(phi, x["pose0"], x["root0"], x["obj"][:, 0], x["noise"], n, obj_traj=x["obj"])

    k = net.k
    phi1 = net.encode(x1["onehot"], x1["text"], x1["shape"], x1["hands"])
    past_pose = np.repeat(x1["pose0"][:, None], k, 1)
    past_obj, past_root = x1["obj"][:, :k].copy(), x1["root0"][:, None].repeat(k, 1)

    def step():
        net.step(phi1, past_pose, past_obj, past_root, x1["noise"][:, 0], 1)

    torch_fn, model = None, None
    try:
        from model_export.export import WEIGHTS_FILE, load_weights, onnx_rollout, torch_rollout

        model = load_weights(bundle.folder / WEIGHTS_FILE, bundle.manifest["model_config"])
        torch_fn = lambda: torch_rollout(model, x1)  # noqa: E731
    except ImportError:  # a runtime-only install: no torch baseline
        pass
    fns = {"step": step, "rollout": lambda: ort_rollout(x1), "rollout8": lambda: ort_rollout(x8)}
    if torch_fn is not None:
        fns["torch_rollout"] = torch_fn
    for fn in fns.values():  # warm up
        for _ in range(3):
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):  # interleaved, so that load changes on the machine hit all alike
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            fn()
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.thread_time() - c0)
    out = {f"{name}_ms_p50": _median_ms(v) for name, v in times.items()}
    # This thread's CPU time: what the work costs when the machine is shared (wall time also counts
    # the time other processes hold the cores).
    out.update({f"{name}_cpu_ms_p50": _median_ms(v) for name, v in cpu.items()})
    if model is not None:
        out["ort_vs_torch_speedup"] = round(out["torch_rollout_ms_p50"] / out["rollout_ms_p50"], 3)
        ref = torch_rollout(model, {**x8, "noise": net.scaled_noise(x8["noise"])})  # the noise the graphs get
        got = onnx_rollout(net, x8)
        out["parity_max_abs"] = max(float(np.abs(ref[key] - got[key]).max()) for key in ref)
    out["recorded_parity_max_abs"] = bundle.manifest.get("metrics", {}).get("parity_max_abs")
    out.update(bundle=bundle.name, bundle_version=bundle.version, keyframes=n, ort_threads=threads,
               torch_threads=torch.get_num_threads(), repeats=repeats)
    return out


def bench_generate(bundle_dir: Path, repeats: int = 10, threads: int = 1) -> dict:
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks
    from service.runtime.synthesizer import MotionRequest, Synthesizer

    body = load_body_model(progress=False)
    synth = Synthesizer(bundle_dir, body, compute_landmarks(body), ort_threads=threads)
    req1 = MotionRequest(intent="drink", object="mug", seed=0)
    req8 = MotionRequest(intent="drink", object="mug", seed=0, num_samples=8)
    synth.generate(req1)
    synth.generate(req8)
    t1, t8, stages = [], [], {}
    for i in range(repeats):
        t0 = time.perf_counter()
        res = synth.generate(req1)
        t1.append(time.perf_counter() - t0)
        for name, v in res.timings.items():
            stages.setdefault(name, []).append(v)
        t0 = time.perf_counter()
        synth.generate(req8)
        t8.append(time.perf_counter() - t0)
    out = {"generate_ms_p50": _median_ms(t1), "generate8_ms_p50": _median_ms(t8)}
    out.update({f"generate_{name.removesuffix('_ms')}_ms_p50": round(statistics.median(v), 4)
                for name, v in stages.items() if name != "total_ms"})
    return out


def run_all(bundle_dir: Path, repeats: int = 50, threads: int = 1, generate: bool = True,
            optimizer: bool = True, http: bool = True) -> dict:
    out = bench_networks(bundle_dir, repeats, threads)
    if generate:
        out.update(bench_generate(bundle_dir, max(3, repeats // 5), threads))
    if optimizer:
        from benchmarks.optimizer import run_benchmark

        opt = run_benchmark()
        clash = set(opt) & set(out)
        out.update({(f"optimizer_{k}" if k in clash else k): v for k, v in opt.items()})
    if http:  # POST /v1/motions over loopback to a real server
        from benchmarks.http_api import run_http_benchmark

        out.update(run_http_benchmark())
    out["runtime_targets_met"] = bool(
        out["rollout_ms_p50"] <= TARGETS["rollout_ms_p50"]
        and out.get("parity_max_abs", float("inf")) <= TARGETS["parity_max_abs"]
        and out.get("ort_vs_torch_speedup", 0.0) >= TARGETS["ort_vs_torch_speedup"])
    out["machine"] = platform.processor() or platform.machine()
    return out


def add_bench_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--bundle", type=Path, default=None, help="model bundle (default: IMOS_MODEL_DIR)")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--threads", type=int, default=None, help="intra-op threads (default: IMOS_ORT_THREADS, 1)")
    parser.add_argument("--no-generate", action="store_true", help="skip the end-to-end request timing")
    parser.add_argument("--no-optimizer", action="store_true", help="skip the object optimizer's benchmark")
    parser.add_argument("--no-http", action="store_true", help="skip the HTTP benchmark (starts a local server)")
    parser.add_argument("--no-formats", action="store_true", help="skip the output formats' export benchmark")
    parser.add_argument("--formats-only", action="store_true", help="only the output formats' export benchmark "
                        "(what glb, gltf, fbx, bvh and the mixamo skeleton add to a request, and file sizes)")
    parser.add_argument("--format-repeats", type=int, default=7, help="motions for the formats' benchmark")


def run_bench(args: argparse.Namespace) -> int:
    from service.config import get_settings

    if not (args.formats_only or args.no_http):
        from benchmarks.http_api import require_httpx

        require_httpx("imos bench (its HTTP part; --no-http skips it)")
    settings = get_settings()
    bundle = args.bundle or settings.model_dir
    threads = args.threads or settings.ort_threads
    if args.formats_only:
        from benchmarks.formats import bench_formats

        out = bench_formats(args.format_repeats)
        print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
        return 0
    out = run_all(bundle, repeats=args.repeats, threads=threads, generate=not args.no_generate,
                  optimizer=not args.no_optimizer, http=not args.no_http)
    if not args.no_formats:
        from benchmarks.formats import bench_formats

        out.update(bench_formats(args.format_repeats))
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0
