"""The `imos` command line: the runtime's commands (service/cli.py) and those of the two packages
beside it: model_export (dataset, training, export, evaluation) and benchmarks (bench, loadtest,
objects). `service/` imports neither (tests/test_layers.py). Each of their modules is imported
on its own when the parser is built, so an install without one still runs the rest, and the
missing command says what to install: the Docker image has no model_export, and a runtime-only
install has none of the train extra's packages."""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from service import cli as service_cli

TRAIN_EXTRA = "pip install -c requirements.lock -e '.[train]'"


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
    """A subcommand whose arguments and runner come from `module`, imported now if it can be."""
    parser = sub.add_parser(name, help=help)
    try:
        mod = importlib.import_module(module)
    except ImportError as e:  # said when the command is used, so the other commands still run
        hint = TRAIN_EXTRA if module.startswith("model_export") else "pip install -c requirements.lock -e . in a clone"
        parser.set_defaults(func=lambda args, e=e: sys.exit(f"imos {name} is not in this install ({e}); it needs "
                                                            f"{module.split('.')[0]}: {hint}"))
        return
    getattr(mod, add_fn)(parser)
    parser.set_defaults(func=getattr(mod, run_fn))


def _add_model_export(sub) -> None:
    """The commands that make a model bundle (model_export, the `train` extra)."""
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

    _add_lazy(sub, "train", "train the IMoS networks", "model_export.train", "add_train_arguments", "run_train")
    _add_lazy(sub, "validate", "serve the validation takes through the runtime (closed loop): MPJPE, semantic "
              "check, score, per classifier-free guidance scale", "model_export.validate", "add_validate_arguments",
              "run_validate")
    _add_lazy(sub, "export", "export a checkpoint to a model bundle (ONNX graphs + manifest)",
              "model_export.export", "add_export_arguments", "run_export")
    _add_lazy(sub, "export-text-encoder", "export the sentence encoder to ONNX (int8) for free-text intents",
              "model_export.text_encoder_export", "add_text_encoder_arguments", "run_export_text_encoder")
    _add_lazy(sub, "train-classifier", "train the recognition classifier of the evaluation (FID, accuracy)",
              "model_export.classifier", "add_classifier_arguments", "run_train_classifier")
    _add_lazy(sub, "evaluate", "the paper's metrics, physical measures, ablations and baselines as a report",
              "model_export.evaluate", "add_evaluate_arguments", "run_evaluate")
    _add_lazy(sub, "evaluate-chains", "chained intents on the test subject's conditions: each segment's semantic "
              "check and the joins' joint steps (docs/eval/README.md, Chains)", "model_export.evaluate_chains",
              "add_arguments", "run")


def _add_benchmarks(sub) -> None:
    """The measurements (benchmarks/; the HTTP ones need httpx, from the test extra)."""
    _add_lazy(sub, "bench", "benchmarks (networks, rollout, optimizer, HTTP) as one JSON object",
              "benchmarks.runtime", "add_bench_arguments", "run_bench")
    _add_lazy(sub, "loadtest", "load test over loopback HTTP: throughput, latency, shedding, /healthz, RSS (JSON)",
              "benchmarks.loadtest", "add_loadtest_arguments", "run_loadtest")
    _add_lazy(sub, "objects", "uploaded objects: bench (upload + first motion, 1M-face decimation) and check "
              "(contact, penetration, semantic check on non-library meshes), JSON",
              "benchmarks.objects", "add_objects_arguments", "run_objects")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imos", description="IMoS intent-driven motion synthesis")
    sub = parser.add_subparsers(dest="command", required=True)
    service_cli.add_commands(sub)
    _add_model_export(sub)
    _add_benchmarks(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return service_cli.main(argv, build_parser())


if __name__ == "__main__":
    sys.exit(main())
