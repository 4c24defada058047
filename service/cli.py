"""The runtime's commands: `body info`, `serve`, `generate`, `openapi` (what a deployment needs).
The `imos` command line (imos_cli.py) adds those of model_export and benchmarks to these;
`python -m service.cli` runs these alone."""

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


def add_commands(sub) -> None:
    """Register the runtime's subcommands on `sub` (an argparse subparsers object)."""
    from service.api import commands

    body = sub.add_parser("body", help="the body model").add_subparsers(dest="body_cmd", required=True)
    info = body.add_parser("info", help="joints, groups, vertices, shape parameters")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_body_info)

    generate = sub.add_parser("generate", help="synthesise a motion into a .glb, .gltf, .fbx, .bvh or .json file "
                              "(the API's code path)")
    commands.add_generate_arguments(generate)
    generate.set_defaults(func=commands.run_generate)
    openapi = sub.add_parser("openapi", help="write openapi.yaml from the app (--check: compare)")
    commands.add_openapi_arguments(openapi)
    openapi.set_defaults(func=commands.run_openapi)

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m service.cli", description="IMoS service: the runtime's commands")
    add_commands(parser.add_subparsers(dest="command", required=True))
    return parser


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run a command of `parser` (default: these alone), torch's threads pinned first."""
    from service.config import apply_thread_settings

    apply_thread_settings()
    args = (parser or build_parser()).parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
