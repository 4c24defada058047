"""The `imos generate` and `imos openapi` commands, on the API's own code path (the same request
schema, engine, store and exporters as POST /v1/motions). Import-light: `service.cli` may import
this module while it builds its parser; the heavy imports happen when a command runs."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from service.limits import HANDS

FORMAT_BY_SUFFIX = {".glb": "glb", ".gltf": "gltf", ".fbx": "fbx", ".bvh": "bvh", ".json": "json", ".ndjson": "ndjson"}


def parse_shape(text: str) -> dict[str, float]:
    """`gender=0.3,height=0.8` (or a JSON object) -> {name: value}."""
    text = (text or "").strip()
    if not text:
        return {}
    if text.startswith("{"):
        return {str(k): float(v) for k, v in json.loads(text).items()}
    out = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"--shape wants name=value pairs (e.g. height=0.8,gender=0.2); got {part!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--shape {name.strip()}={value!r}: not a number") from None
    return out


def parse_position(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--object-position wants x,y,z in metres; got {text!r}") from None


def parse_segments(text: str) -> list[dict]:
    """`lift,drink,pass:20` -> [{"intent": "lift"}, {"intent": "drink"}, {"intent": "pass", "keyframes": 20}]."""
    out = []
    for part in (text or "").split(","):
        intent, sep, keyframes = part.strip().partition(":")
        if not intent:
            raise argparse.ArgumentTypeError(f"--segments wants intent[:keyframes] items, comma-separated (e.g. "
                                             f"lift,drink,pass:20); got {text!r}")
        try:
            out.append({"intent": intent, **({"keyframes": int(keyframes)} if sep else {})})
        except ValueError:
            raise argparse.ArgumentTypeError(f"--segments {part.strip()!r}: keyframes must be an integer") from None
    return out


def add_generate_arguments(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--intent", help="an intent word (GET /v1/vocabulary), or free text such as "
                      "'take a sip' (resolved to the nearest intent, as the API does)")
    what.add_argument("--segments", type=parse_segments, help="chained intents, intent[:keyframes] comma-separated "
                      "(e.g. lift,drink,pass:20): one motion, each segment continuing from the one before; a "
                      "segment's keyframes default to --keyframes")
    p.add_argument("--object", required=True, help="an object name")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: one is picked and printed)")
    p.add_argument("--samples", type=int, default=1, help="independent samples, 1-16")
    p.add_argument("--fps", type=float, default=30.0, help="output frame rate, 1-120")
    p.add_argument("--keyframes", type=int, default=15, help="keyframes to synthesise, 2-60")
    p.add_argument("--shape", type=parse_shape, default={}, help="body shape: name=value pairs in [0, 1], e.g. "
                   "height=0.8,gender=0.2 (gender, age, muscle, weight, height, proportions)")
    p.add_argument("--hands", default="auto", choices=HANDS)
    p.add_argument("--object-position", type=parse_position, default=None, help="x,y,z metres, character frame")
    p.add_argument("--in-place", action="store_true", help="remove the root's horizontal translation")
    p.add_argument("--no-mesh", action="store_true", help="glb, gltf, fbx: the rig and the object, no body mesh")
    p.add_argument("--skeleton", default="game_engine", choices=["game_engine", "mixamo"],
                   help="glb, gltf, fbx, bvh: the rig the file is written on")
    p.add_argument("--sample", type=int, default=0, help="bvh: which sample the file holds (a BVH has one take)")
    p.add_argument("--positions", action="store_true", help="JSON: world joint positions")
    p.add_argument("--stream", action="store_true", help="write the stream's NDJSON lines (as POST "
                   "/v1/motions/stream sends them) as they are made; -o - for standard output")
    p.add_argument("-o", "--out", required=True, help="output file: .glb, .gltf, .fbx, .bvh, .json or (with --stream) "
                   ".ndjson")


def generate_to_file(args: argparse.Namespace) -> dict:
    """Generate as POST /v1/motions would and write the file; returns a summary (id, seed, ...).
    Raises ApiError (with the API's status and JSON body) for a request the service rejects."""
    import time

    from service.api.documents import chain_fields, intent_fields
    from service.api.engine import Engine
    from service.api.errors import ApiError, request_validation_error
    from service.api.schemas import MotionCreate
    from service.config import get_settings
    from pydantic import ValidationError

    out = Path(args.out)
    fmt = "ndjson" if getattr(args, "stream", False) else FORMAT_BY_SUFFIX.get(out.suffix.lower())
    if fmt is None or fmt == "ndjson" and not getattr(args, "stream", False):
        raise ApiError(422, "invalid_request", f"-o {out}: the suffix picks the format; accepted: .glb, .gltf, .fbx, "
                       ".bvh, .json (.ndjson with --stream)")
    data = {"intent": args.intent, "segments": getattr(args, "segments", None), "object": args.object, "seed": args.seed, "num_samples": args.samples,
            "fps": args.fps, "keyframes": args.keyframes, "shape": args.shape, "hands": args.hands,
            "object_position": args.object_position, "in_place": args.in_place,
            "format": "json" if fmt == "ndjson" else fmt,
            "include_mesh": not args.no_mesh, "include_positions": args.positions,
            "skeleton": getattr(args, "skeleton", "game_engine"), "sample": getattr(args, "sample", 0)}
    try:
        req = MotionCreate.model_validate({k: v for k, v in data.items() if v is not None})
    except ValidationError as e:
        raise request_validation_error(e, prefix=("args",)) from None
    started = time.perf_counter()
    engine = Engine(get_settings().replace(store_backend="memory", warmup=False))
    engine.load()
    if not engine.ready:
        raise ApiError(503, "not_ready", f"the model failed to load: {engine.error}")
    spec = engine.spec_for(req)
    if fmt == "ndjson":
        item, size, timings = stream_to_file(engine, spec, out, include_positions=req.include_positions,
                                             started=started)
    else:
        item, _, _ = engine.obtain(spec)
        rendered = engine.render(item, fmt, include_mesh=req.include_mesh, include_positions=req.include_positions,
                                 started=started, skeleton=req.skeleton, sample=req.sample)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(rendered.content)
        size, timings = len(rendered.content), rendered.timings_ms
    return {"id": item.id, "seed": item.seed, **intent_fields(item.spec), "out": str(out), "format": fmt,
            "bytes": size, "samples": len(item.motions), "frames": item.motions[0].num_frames,
            "fps": float(item.spec["fps"]), "model": item.model, "timings_ms": timings, **chain_fields(item)}


def stream_to_file(engine, spec, out: Path, *, include_positions: bool, started: float):
    """The stream's lines (header, frames as they are made, the closing line) into `out` ("-":
    standard output), flushed line by line; returns (motion, bytes written, timings)."""
    from service.api.documents import links, now_ms
    from service.export.stream_json import line

    sink = sys.stdout.buffer if str(out) == "-" else None
    if sink is None:
        out.parent.mkdir(parents=True, exist_ok=True)
    written = [0]
    with open(out, "wb") if sink is None else contextlib.nullcontext(sink) as f:
        def emit(chunk: bytes) -> None:
            f.write(chunk)
            f.flush()
            written[0] += len(chunk)

        motion_id = engine.motion_id(spec)
        item = engine.stream(spec, motion_id, emit, include_positions=include_positions)
        timings = {**item.timings_ms, "total": now_ms(started)}
        emit(line({"type": "end", "id": item.id, "links": links("", item.id),
                   "flags": [list(m.flags) for m in item.motions], "cached": False, "timings_ms": timings}))
    return item, written[0], timings



def run_generate(args: argparse.Namespace) -> int:
    from service.api.errors import ApiError

    try:
        summary = generate_to_file(args)
    except ApiError as e:
        print(json.dumps({"error": e.code, "message": e.message, "details": e.details}), file=sys.stderr)
        return 2
    print(json.dumps(summary), file=sys.stderr if args.out == "-" else sys.stdout)  # -o -: stdout has the lines
    return 0


# ---- openapi.yaml -----------------------------------------------------------------------------
OPENAPI_PATH = Path(__file__).resolve().parents[2] / "openapi.yaml"


def openapi_yaml() -> str:
    """The OpenAPI document of the app, as YAML (what openapi.yaml must equal)."""
    import yaml

    from service.api.app import create_app
    from service.config import Settings

    doc = create_app(Settings(), load="none").openapi()
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=100)


def add_openapi_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=str(OPENAPI_PATH), help="where to write (default: openapi.yaml at the top)")
    p.add_argument("--check", action="store_true", help="exit 1 if the file differs from the app")


def run_openapi(args: argparse.Namespace) -> int:
    text = openapi_yaml()
    path = Path(args.out)
    if args.check:
        same = path.is_file() and path.read_text(encoding="utf-8") == text
        print(f"{path}: {'up to date' if same else 'differs from the app (run scripts/export_openapi.py)'}")
        return 0 if same else 1
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    return 0
