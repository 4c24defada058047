"""`imos bench --formats-only` (also part of `imos bench`): what each output format adds to a request.

The request is the HTTP benchmark's (benchmarks/http_api.py: drink a mug, 15 keyframes at 30 fps, one
sample); each repeat generates a fresh motion (a new seed) in an in-process Engine, then renders
it in every format and skeleton through `Engine.render` (the workers' code path, its render
cache missed since every motion is new). The request is the same up to the export, so the
export's time is what a format adds:
    format_<fmt>[_<skeleton>][_rig]_export_ms_p50   median export time (rig: include_mesh=false)
    format_<...>_bytes_p50                         median file size
FBX counts the Blender worker's round trip (GLB written, imported, FBX exported and read back
into the service); its first call (the worker's start, ~2 s) and the Mixamo rig's first load
are left out of the timings (a warm-up motion), and reported as format_fbx_first_ms and
format_mixamo_first_ms.
"""

from __future__ import annotations

import statistics
import time

# (format, skeleton, include_mesh)
COMBOS = [("json", "game_engine", True), ("glb", "game_engine", True), ("glb", "game_engine", False),
          ("gltf", "game_engine", True), ("bvh", "game_engine", True), ("fbx", "game_engine", True),
          ("fbx", "game_engine", False), ("glb", "mixamo", True), ("bvh", "mixamo", True),
          ("fbx", "mixamo", True)]


def _key(fmt: str, skeleton: str, mesh: bool) -> str:
    return f"format_{fmt}" + ("" if skeleton == "game_engine" else f"_{skeleton}") + ("" if mesh else "_rig")


def bench_formats(repeats: int = 7, seed0: int = 2_000_000) -> dict:
    from service.api.engine import Engine
    from service.api.schemas import MotionCreate
    from service.config import get_settings
    from service.export import fbx
    from benchmarks.http_api import REQUEST

    engine = Engine(get_settings().replace(store_backend="memory", warmup=False))
    engine.load()
    if not engine.ready:
        raise RuntimeError(f"the model failed to load: {engine.error}")
    combos = [c for c in COMBOS if c[0] != "fbx" or fbx.available()]
    out: dict = {"format_request": dict(REQUEST), "format_repeats": repeats,
                 "format_fbx_available": fbx.available()}
    times: dict[str, list[float]] = {}
    sizes: dict[str, list[int]] = {}
    for i in range(repeats + 1):  # repeat 0 warms up: the Blender worker's start, the Mixamo rig's load
        spec = engine.spec_for(MotionCreate.model_validate({**REQUEST, "seed": seed0 + i}))
        item, _, _ = engine.obtain(spec)
        for fmt, skeleton, mesh in combos:
            t = time.perf_counter()
            content = engine.render(item, fmt, include_mesh=mesh, skeleton=skeleton).content
            ms = (time.perf_counter() - t) * 1000.0
            key = _key(fmt, skeleton, mesh)
            if i == 0:
                if key in ("format_fbx", "format_glb_mixamo"):
                    out[f"{'format_fbx' if fmt == 'fbx' else 'format_mixamo'}_first_ms"] = round(ms, 1)
                continue
            times.setdefault(key, []).append(ms)
            sizes.setdefault(key, []).append(len(content))
    for key in times:
        out[f"{key}_export_ms_p50"] = round(statistics.median(times[key]), 2)
        out[f"{key}_bytes_p50"] = int(statistics.median(sizes[key]))
    return out
