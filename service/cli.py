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
        "groups": {k: list(v) for k, v in GROUPS.items()} if body.name == "anny" else {},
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
    import uvicorn

    uvicorn.run("service.api.app:create_app", factory=True, host=args.host, port=args.port,
                workers=args.workers)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imos", description="IMoS intent-driven motion synthesis")
    sub = parser.add_subparsers(dest="command", required=True)

    body = sub.add_parser("body", help="the body model").add_subparsers(dest="body_cmd", required=True)
    info = body.add_parser("info", help="joints, groups, vertices, shape parameters")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_body_info)

    serve = sub.add_parser("serve", help="run the REST service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=1)
    serve.set_defaults(func=_serve)
    return parser


def main(argv: list[str] | None = None) -> int:
    from service.config import apply_thread_settings

    apply_thread_settings()
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
