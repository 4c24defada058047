"""The `imos` command line. Subcommands import their modules lazily so that a runtime-only
install (no `model_export`) still serves."""

from __future__ import annotations

import argparse
import json
import sys


def _body_info(args: argparse.Namespace) -> int:
    from service.body import load_body_model
    from service.body.skeleton import GROUPS

    body = load_body_model()
    info = {
        "model": body.name,
        "rig": body.rig,
        "joints": list(body.joint_names),
        "parents": list(body.parents),
        "groups": {k: list(v) for k, v in GROUPS.items()},  # every backend is in the rig's layout
        **({"export_joint_names": list(body.export_joint_names)} if hasattr(body, "export_joint_names") else {}),
        "vertices": body.num_vertices,
        "shape_params": body.shape_params,
    }
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{info['model']} ({info['rig']}): {len(info['joints'])} joints, {info['vertices']} vertices")
        for k, v in info["groups"].items():
            print(f"  {k}: {len(v)} joints")
    return 0


def _serve(args: argparse.Namespace) -> int:
    if args.ray or args.replicas is not None or args.autoscale is not None:
        return _serve_ray(args)
    from service.api.server import serve

    serve(args.host, args.port, workers=args.workers, log_level=args.log_level, access_log=not args.no_access_log)
    return 0


def _serve_ray(args: argparse.Namespace) -> int:
    """`imos serve --ray`: the app on Ray Serve (service/deploy/ray_serve.py)."""
    if not args.ray:
        sys.exit("--replicas and --autoscale go with --ray")
    if args.workers != 1:
        sys.exit("--workers is for one uvicorn server; with --ray give --replicas N or --autoscale MIN:MAX")
    try:
        from service.deploy.ray_serve import deployment_options, serve_ray
    except ImportError as e:
        sys.exit(f"imos serve --ray needs Ray Serve ({e}); install it with: "
                 "pip install -c requirements.lock -e '.[ray]'")
    try:
        deployment_options(args.replicas, args.autoscale)
    except ValueError as e:
        sys.exit(str(e))
    serve_ray(args.host, args.port, replicas=args.replicas, autoscale=args.autoscale)
    return 0


def _data_synth(args: argparse.Namespace) -> int:
    from pathlib import Path

    from model_export.synth.generator import synth

    meta = synth(Path(args.out), seed=args.seed, limit=args.limit, workers=args.workers,
                 chained_fraction=args.chained_fraction)
    print(json.dumps({"counts": meta["counts"], "generation_seconds": meta["generation_seconds"]}))
    return 0


def _data_check(args: argparse.Namespace) -> int:
    from model_export.synth.check import check_dataset

    report = check_dataset(args.dir, frame_step=args.frame_step, workers=args.workers)
    if args.json:
        print(json.dumps(report))
    else:
        for k, v in report.items():
            if k != "per_intent":
                print(f"{k}: {v}")
    return 0


def _data_render(args: argparse.Namespace) -> int:
    from pathlib import Path

    from model_export.synth.sheets import render_dataset

    paths = render_dataset(Path(args.dir), Path(args.out), per_intent=args.per_intent, limit=args.limit,
                           split=args.split)
    print("\n".join(str(p) for p in paths))
    return 0


def _add_lazy(sub, name: str, help: str, module: str, add_fn: str, run_fn: str) -> None:
    """A subcommand whose arguments and runner come from a module imported only when present."""
    import importlib

    parser = sub.add_parser(name, help=help)
    try:
        mod = importlib.import_module(module)
    except ImportError as e:  # a runtime-only install: say what is missing when used
        parser.set_defaults(func=lambda args, e=e: sys.exit(f"imos {name} needs the train extra: {e}"))
        return
    getattr(mod, add_fn)(parser)
    parser.set_defaults(func=getattr(mod, run_fn))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imos", description="IMoS intent-driven motion synthesis")
    sub = parser.add_subparsers(dest="command", required=True)

    body = sub.add_parser("body", help="the body model").add_subparsers(dest="body_cmd", required=True)
    info = body.add_parser("info", help="joints, groups, vertices, shape parameters")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_body_info)

    data = sub.add_parser("data", help="the open synthetic dataset").add_subparsers(dest="data_cmd", required=True)
    synth = data.add_parser("synth", help="generate the dataset")
    synth.add_argument("--out", required=True)
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--limit", type=int, default=None, help="the first N sequences of the full order")
    synth.add_argument("--workers", type=int, default=None, help="processes (default: 2)")
    synth.add_argument("--chained-fraction", type=float, default=0.0, help="the fraction of takes, 0-1, that start "
                       "where a lead intent of the same object left the body instead of at the grasp (chained "
                       "intents; array `lead`)")
    synth.set_defaults(func=_data_synth)
    check = data.add_parser("check", help="physical and semantic checks")
    check.add_argument("dir")
    check.add_argument("--json", action="store_true")
    check.add_argument("--frame-step", type=int, default=2, help="check every n-th full-rate frame")
    check.add_argument("--workers", type=int, default=2, help="processes (default: 2)")
    check.set_defaults(func=_data_check)
    render = data.add_parser("render", help="contact-sheet PNGs")
    render.add_argument("dir")
    render.add_argument("--out", required=True)
    render.add_argument("--split", default="train")
    render.add_argument("--per-intent", type=int, default=1, help="sheets per intent")
    render.add_argument("--limit", type=int, default=None, help="at most this many sheets")
    render.set_defaults(func=_data_render)
    _add_lazy(data, "grab", "GRAB (your own copy) -> the keyframe dataset on your SMPL-X body",
              "model_export.grab", "add_arguments", "run")

    # Commands that produce a model bundle live in model_export (the `train` extra).
    _add_lazy(sub, "train", "train the IMoS networks", "model_export.train", "add_train_arguments", "run_train")
    _add_lazy(sub, "export", "export a checkpoint to a model bundle (ONNX graphs + manifest)",
              "model_export.export", "add_export_arguments", "run_export")
    _add_lazy(sub, "export-text-encoder", "export the sentence encoder to ONNX (int8) for free-text intents",
              "model_export.text_encoder_export", "add_text_encoder_arguments", "run_export_text_encoder")
    _add_lazy(sub, "bench", "benchmarks (networks, rollout, optimizer, HTTP) as one JSON object",
              "service.bench", "add_bench_arguments", "run_bench")
    _add_lazy(sub, "objects", "uploaded objects: bench (upload + first motion, 1M-face decimation) and check "
              "(contact, penetration, semantic check on non-library meshes), JSON",
              "service.objects.commands", "add_objects_arguments", "run_objects")
    _add_lazy(sub, "train-classifier", "train the recognition classifier of the evaluation (FID, accuracy)",
              "model_export.classifier", "add_classifier_arguments", "run_train_classifier")
    _add_lazy(sub, "evaluate", "the paper's metrics, physical measures, ablations and baselines as a report",
              "model_export.evaluate", "add_evaluate_arguments", "run_evaluate")
    _add_lazy(sub, "evaluate-chains", "chained intents on the test subject's conditions: each segment's semantic "
              "check and the joins' joint steps (docs/eval/README.md, Chains)", "model_export.evaluate_chains",
              "add_arguments", "run")
    _add_lazy(sub, "generate", "synthesise a motion into a .glb, .gltf, .fbx, .bvh or .json file (the API's code path)",
              "service.api.commands", "add_generate_arguments", "run_generate")
    _add_lazy(sub, "openapi", "write openapi.yaml from the app (--check: compare)",
              "service.api.commands", "add_openapi_arguments", "run_openapi")
    _add_lazy(sub, "loadtest", "load test over loopback HTTP: throughput, latency, shedding, /healthz, RSS (JSON)",
              "service.loadtest", "add_loadtest_arguments", "run_loadtest")

    serve = sub.add_parser("serve", help="run the REST service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=1, help="server processes (each with its own IMOS_WORKERS "
                       "generation workers and motion store index: keep 1, and give generation IMOS_WORKERS)")
    serve.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])
    serve.add_argument("--no-access-log", action="store_true")
    serve.add_argument("--ray", action="store_true", help="serve on Ray Serve: replicas that share the motion "
                       "store (needs the ray extra; RAY_ADDRESS: a running cluster, else a local one)")
    serve.add_argument("--replicas", type=int, default=None, help="with --ray: this many replicas (default 1)")
    serve.add_argument("--autoscale", default=None, metavar="MIN:MAX",
                       help="with --ray: between MIN and MAX replicas, following the ongoing requests")
    serve.set_defaults(func=_serve)
    return parser


def main(argv: list[str] | None = None) -> int:
    from service.config import apply_thread_settings

    apply_thread_settings()
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
