"""HTTP benchmark of the API: POST /v1/motions over loopback HTTP to a running server.

    run_http_benchmark(url=None, repeats=21) -> dict

With `url` None it starts a server (`imos serve`: uvicorn, one server process with its
generation workers, the service's connection bounds; an in-memory motion store) on a free
loopback port, waits for /readyz, measures, and stops it.
Each timed request has a fresh seed, so every one is generated (no store hits), 15 keyframes at
30 fps, 1 sample: JSON (no mesh), glb with the skinned mesh, glb skeleton only. Medians in ms,
client-side wall time (connection kept alive), plus the server's own stage medians from
`timings_ms` of the JSON responses and the store-hit latencies. `imos bench --json` merges this.
Targets: http_json_ms_p50 <= 50, http_glb_ms_p50 <= 90. `imos loadtest` measures concurrency.

Streams (POST /v1/motions/stream, the same request, fresh seeds, the grasp cached by the warm-up):
  stream_first_frame_ms_p50/p95   the server's own: from the request's arrival to the first frame's
                                  bytes handed to the socket (the closing line's timings_ms.first_frame)
  stream_first_frame_client_ms_p50  the client's: from sending the request to reading the first frame
  stream_frame_gap_ms_p50/p95/max the client's time between consecutive frame lines (frames come in
                                  bursts: those between two keyframes arrive together)
  stream_keyframe_gap_ms_p50      between consecutive bursts (one per keyframe)
  stream_total_ms_p50             the client's time to the closing line
Target: stream_first_frame_ms_p50 <= 5.
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGETS_MS = {"http_json_ms_p50": 50.0, "http_glb_ms_p50": 90.0, "stream_first_frame_ms_p50": 5.0}
BURST_MS = 1.0  # frame lines closer than this arrived in one burst (one keyframe's frames)
REQUEST = {"intent": "drink", "object": "mug", "keyframes": 15, "fps": 30, "num_samples": 1}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


HTTPX_MISSING = ("needs httpx (an HTTP client the runtime does not install); install the test extra: "
                 "pip install -c requirements.lock -e '.[test]'")


def require_httpx(what: str) -> None:
    """Stop with the install command before any work when httpx is missing (a runtime-only install)."""
    try:
        import httpx  # noqa: F401
    except ImportError:
        raise SystemExit(f"{what} {HTTPX_MISSING}") from None


def wait_ready(url: str, timeout: float = 600.0, proc: subprocess.Popen | None = None) -> dict:
    import httpx

    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"the server exited with status {proc.returncode} before it was ready")
        try:
            r = httpx.get(f"{url}/readyz", timeout=5.0)
            last = r.json()
            if r.status_code == 200:
                return last
            if last.get("state") == "failed":
                raise RuntimeError(f"the server's model failed to load: {last.get('error')}")
        except (httpx.TransportError, ValueError):
            pass
        time.sleep(0.25)
    raise TimeoutError(f"the server at {url} was not ready after {timeout:.0f} s (last /readyz: {last})")


def start_server(port: int, env: dict[str, str] | None = None, log_path: Path | None = None) -> subprocess.Popen:
    """`imos serve` (uvicorn with the service's bounds) on 127.0.0.1:port, one server process."""
    full_env = {**os.environ, "IMOS_STORE_BACKEND": "memory", **(env or {})}
    full_env.setdefault("IMOS_TORCH_THREADS", "1")
    full_env.setdefault("OMP_NUM_THREADS", "1")
    out = open(log_path, "wb") if log_path else subprocess.DEVNULL
    return subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
         "--log-level", "warning", "--no-access-log"],
        env=full_env, stdout=out, stderr=subprocess.STDOUT, cwd=str(Path(__file__).resolve().parents[1]))


def stop_server(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """SIGTERM (uvicorn's graceful shutdown), SIGKILL after `timeout` s."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _p50(xs: list[float]) -> float:
    return round(statistics.median(xs), 2) if xs else float("nan")


def _pct(xs: list[float], q: float) -> float:
    return round(float(sorted(xs)[min(len(xs) - 1, int(q * len(xs)))]), 2) if xs else float("nan")


def _timed_stream(client, body: dict) -> tuple[list[float], dict]:
    """One stream: the client's ms (from sending) at each frame line, and the closing message."""
    import orjson

    t = time.perf_counter()
    arrivals, end = [], None
    with client.stream("POST", "/v1/motions/stream", json=body) as r:
        if r.status_code != 200:
            raise RuntimeError(f"POST /v1/motions/stream {body} -> {r.status_code}: {r.read()[:300]!r}")
        for text in r.iter_lines():
            if text.startswith('{"type":"frame"'):
                arrivals.append((time.perf_counter() - t) * 1000.0)
            elif text:
                message = orjson.loads(text)
                end = message if message["type"] in ("end", "error") else end
    if end is None or end["type"] != "end":
        raise RuntimeError(f"stream {body} ended without its closing line: {end}")
    return arrivals, end


def measure_streams(client, repeats: int, seed0: int) -> dict:
    first, first_client, gaps, bursts, totals = [], [], [], [], []
    _timed_stream(client, {**REQUEST, "seed": seed0 - 1})  # untimed: first-call paths
    for i in range(repeats):
        arrivals, end = _timed_stream(client, {**REQUEST, "seed": seed0 + i})
        first.append(end["timings_ms"]["first_frame"])
        first_client.append(arrivals[0])
        steps = [b - a for a, b in zip(arrivals, arrivals[1:])]
        gaps += steps
        bursts += [g for g in steps if g >= BURST_MS]
        totals.append(end["timings_ms"]["total"])
    return {"stream_first_frame_ms_p50": _p50(first), "stream_first_frame_ms_p95": _pct(first, 0.95),
            "stream_first_frame_client_ms_p50": _p50(first_client), "stream_frame_gap_ms_p50": _p50(gaps),
            "stream_frame_gap_ms_p95": _pct(gaps, 0.95), "stream_frame_gap_ms_max": round(max(gaps), 2),
            "stream_keyframe_gap_ms_p50": _p50(bursts), "stream_total_ms_p50": _p50(totals),
            "stream_frames": len(arrivals), "stream_repeats": repeats}


def measure(url: str, repeats: int = 21, seed0: int = 1_000_000) -> dict:
    import httpx

    out: dict = {}
    server_stages: dict[str, list[float]] = {}
    with httpx.Client(base_url=url, timeout=120.0) as client:
        def post(body: dict, expect: str) -> tuple[float, httpx.Response]:
            t = time.perf_counter()
            r = client.post("/v1/motions", json=body)
            ms = (time.perf_counter() - t) * 1000.0
            if r.status_code != 200 or not r.headers.get("content-type", "").startswith(expect):
                raise RuntimeError(f"POST /v1/motions {body} -> {r.status_code}: {r.text[:300]}")
            return ms, r

        # one untimed request per kind: connection, first-call paths
        post({**REQUEST, "seed": seed0 - 1, "format": "json"}, "application/json")
        post({**REQUEST, "seed": seed0 - 2, "format": "glb"}, "model/gltf-binary")
        kinds = {"json": ({"format": "json"}, "application/json"),
                 "glb": ({"format": "glb", "include_mesh": True}, "model/gltf-binary"),
                 "glb_skeleton": ({"format": "glb", "include_mesh": False}, "model/gltf-binary")}
        times: dict[str, list[float]] = {k: [] for k in kinds}
        cached: dict[str, list[float]] = {k: [] for k in kinds}
        sizes: dict[str, int] = {}
        for i in range(repeats):
            for j, (kind, (extra, media)) in enumerate(kinds.items()):
                body = {**REQUEST, **extra, "seed": seed0 + 10 * i + j}
                ms, r = post(body, media)
                times[kind].append(ms)
                sizes[kind] = len(r.content)
                if kind == "json":
                    for k, v in r.json()["timings_ms"].items():
                        server_stages.setdefault(k, []).append(float(v))
                ms, _ = post(body, media)  # the same request again: a store hit
                cached[kind].append(ms)
        out.update(measure_streams(client, repeats, seed0 + 10 * repeats + 100))
    out["http_json_ms_p50"] = _p50(times["json"])
    out["http_glb_ms_p50"] = _p50(times["glb"])
    out["http_glb_skeleton_ms_p50"] = _p50(times["glb_skeleton"])
    out["http_json_cached_ms_p50"] = _p50(cached["json"])
    out["http_glb_cached_ms_p50"] = _p50(cached["glb"])
    out["http_glb_skeleton_cached_ms_p50"] = _p50(cached["glb_skeleton"])
    out["http_bytes"] = sizes
    out["http_server_stages_ms_p50"] = {k: _p50(v) for k, v in server_stages.items()}
    out["http_repeats"] = repeats
    out["http_request"] = dict(REQUEST)
    out["http_targets_ms"] = dict(TARGETS_MS)
    out["http_meets_targets"] = {k: out[k] <= v for k, v in TARGETS_MS.items()}
    return out


def run_http_benchmark(url: str | None = None, repeats: int = 21, env: dict[str, str] | None = None) -> dict:
    """Benchmark a running server at `url`, or start one on a free loopback port for the run."""
    if url is not None:
        ready = wait_ready(url, timeout=60.0)
        return {**measure(url, repeats), "http_server": url, "http_model": ready.get("model")}
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    t = time.perf_counter()
    proc = start_server(port, env)
    try:
        ready = wait_ready(url, proc=proc)
        start_s = round(time.perf_counter() - t, 2)
        result = measure(url, repeats)
    finally:
        stop_server(proc, timeout=20.0)
    return {**result, "http_server": "imos serve (uvicorn, 1 server process), loopback", "http_server_start_s": start_s,
            "http_model": ready.get("model")}


if __name__ == "__main__":
    import json

    require_httpx("python -m benchmarks.http_api")

    print(json.dumps(run_http_benchmark(sys.argv[1] if len(sys.argv) > 1 else None)))
