"""Serving under load, over real HTTP (uvicorn with the service's protocol and bounds):

  * admission with a gated pool (a stand-in for the workers whose jobs finish when the test says
    so): a full queue sheds at once with 503 + Retry-After; a request that cannot start before
    its deadline is refused unstarted; a client that disconnects while queued is never generated;
    /healthz, /readyz and /metrics answer while every worker is busy and the queue is full;
  * connections: half-sent headers, an idle connection, an idle keep-alive connection and a
    stalled body are closed (408) after their timeouts;
  * the real thing: `imos serve` with its generation worker processes, concurrent requests, and
    `imos loadtest --url` against it (its JSON).

No assertion is on speed: every wait is bounded and only outcomes are checked.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from functools import partial
from pathlib import Path

import httpx
import pytest

from service.api.app import create_app
from service.api.gateway import Gateway
from service.api.server import GuardedHttpToolsProtocol, uvicorn_options
from service.api.store import StoredMotion
from service.api.workers import JobResult
from service.config import get_settings
from benchmarks.http_api import free_port
from tests.helpers_http import imos_serve, metric, wait_until

REPO = Path(__file__).resolve().parents[1]
IDENTITY = {"name": "gated", "version": "0", "fingerprint": "0" * 16, "body_model": "anny", "rig": "game_engine",
            "keyframe_fps": 8.0}
BODY = {"intent": "drink", "object": "mug", "keyframes": 4}
WAIT_S = 15.0  # the most any condition below is waited for
until = partial(wait_until, wait_s=WAIT_S)
MEDIA = {"json": (b'{"gated": true}', "application/json"), "glb": (b"glTF-gated", "model/gltf-binary"),
         "gltf": (b'{"asset": {}}', "model/gltf+json")}


class GatedPool:
    """Jobs run until `gate` opens; counts what was submitted (i.e. started)."""

    def __init__(self, settings) -> None:
        self.gate = threading.Event()
        self.jobs: list = []
        self._threads = ThreadPoolExecutor(8)

    def start(self) -> dict:
        return dict(IDENTITY)

    def submit(self, job) -> Future:
        self.jobs.append(job)
        return self._threads.submit(self._run, job)

    def _run(self, job) -> JobResult:
        self.gate.wait(WAIT_S * 2)
        item = job.item or StoredMotion(id=job.motion_id, spec=job.spec, seed=job.spec["seed"], model=IDENTITY,
                                        motions=[])
        content, media = MEDIA[job.fmt]
        return JobResult(content, media, {"export": 0.1}, item, generated=job.item is None)

    def stop(self) -> None:
        self.gate.set()


@contextmanager
def gated_server(**overrides):
    """uvicorn (the service's protocol: header timeout 0.5 s, keep-alive 1 s, body timeout 1 s)
    in a thread, serving the app on a GatedPool; yields (url, pool)."""
    import uvicorn

    options = {"store_backend": "memory", "workers": 1, "queue_size": 2, "deadline_s": 10.0, "keep_alive_s": 1.0,
               "body_timeout_s": 1.0, "header_timeout_s": 0.5, **overrides}
    settings = get_settings().replace(**options)
    pools: list[GatedPool] = []

    def factory(s):
        pools.append(GatedPool(s))
        return pools[-1]

    app = create_app(settings, engine=Gateway(settings, pool_factory=factory), load="sync")
    protocol = type("TestProtocol", (GuardedHttpToolsProtocol,), {"header_timeout_s": settings.header_timeout_s})
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False,
                                           **{**uvicorn_options(settings), "http": protocol}))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    until(lambda: server.started, "uvicorn to start")
    try:
        yield f"http://127.0.0.1:{port}", pools[0]
    finally:
        pools[0].gate.set()
        server.should_exit = True
        thread.join(WAIT_S)


def post_async(url: str, body: dict, pool: ThreadPoolExecutor) -> Future:
    return pool.submit(httpx.post, f"{url}/v1/motions", json=body, timeout=WAIT_S * 2)


# ---- admission ------------------------------------------------------------------------------------
def test_a_full_queue_sheds_at_once_with_retry_after():
    with gated_server(queue_size=1) as (url, pool), ThreadPoolExecutor(4) as ex:
        running = post_async(url, {**BODY, "seed": 1}, ex)
        until(lambda: len(pool.jobs) == 1, "the first request to start")
        queued = post_async(url, {**BODY, "seed": 2}, ex)
        until(lambda: metric(url, "imos_queue_depth") == 1, "the second request to queue")
        r = httpx.post(f"{url}/v1/motions", json={**BODY, "seed": 3}, timeout=WAIT_S)  # answered while all wait
        assert r.status_code == 503 and r.json()["error"] == "overloaded"
        assert int(r.headers["Retry-After"]) >= 1 and r.json()["accepted"]["reason"] == "queue_full"
        for probe in ("/healthz", "/readyz", "/metrics"):  # never behind generation
            assert httpx.get(url + probe, timeout=WAIT_S).status_code == 200, probe
        pool.gate.set()
        assert running.result().status_code == 200 and queued.result().status_code == 200
        assert len(pool.jobs) == 2  # the shed request never reached a worker
        assert metric(url, 'imos_requests_shed_total{reason="queue_full"}') == 1


def test_a_request_that_cannot_start_before_its_deadline_is_not_started():
    with gated_server(queue_size=4, deadline_s=1.0) as (url, pool), ThreadPoolExecutor(4) as ex:
        running = post_async(url, {**BODY, "seed": 1}, ex)
        until(lambda: len(pool.jobs) == 1, "the first request to start")
        r = httpx.post(f"{url}/v1/motions", json={**BODY, "seed": 2}, timeout=WAIT_S)  # waits, then is refused
        assert r.status_code == 503 and r.json()["error"] == "deadline" and int(r.headers["Retry-After"]) >= 1
        assert len(pool.jobs) == 1
        assert metric(url, "imos_deadline_misses_total") == 1
        assert metric(url, 'imos_requests_shed_total{reason="deadline"}') == 1
        pool.gate.set()
        assert running.result().status_code == 200


def test_a_client_that_disconnects_while_queued_is_never_generated():
    with gated_server() as (url, pool), ThreadPoolExecutor(2) as ex:
        running = post_async(url, {**BODY, "seed": 1}, ex)
        until(lambda: len(pool.jobs) == 1, "the first request to start")
        payload = json.dumps({**BODY, "seed": 2}).encode()
        with socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])), timeout=WAIT_S) as s:
            s.sendall(b"POST /v1/motions HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                      b"Content-Length: " + str(len(payload)).encode() + b"\r\n\r\n" + payload)
            until(lambda: metric(url, "imos_queue_depth") == 1, "the second request to queue")
        until(lambda: metric(url, 'imos_requests_shed_total{reason="disconnected"}') == 1, "the server to notice")
        assert metric(url, "imos_queue_depth") == 0
        pool.gate.set()
        assert running.result().status_code == 200
        assert [j.spec["seed"] for j in pool.jobs] == [1]


def test_the_queue_serves_in_order_and_frees_its_slots():
    with gated_server(queue_size=3) as (url, pool), ThreadPoolExecutor(4) as ex:
        first = post_async(url, {**BODY, "seed": 1}, ex)
        until(lambda: len(pool.jobs) == 1, "the first request to start")
        rest = []
        for seed in (2, 3, 4):
            rest.append(post_async(url, {**BODY, "seed": seed}, ex))
            until(lambda: metric(url, "imos_queue_depth") == seed - 1, f"request {seed} to queue")
        pool.gate.set()
        assert all(f.result().status_code == 200 for f in [first, *rest])
        assert [j.spec["seed"] for j in pool.jobs] == [1, 2, 3, 4]
        assert metric(url, "imos_workers_busy") == 0 and metric(url, "imos_queue_depth") == 0


def test_a_rendered_gltf_is_sent_again_without_a_worker():
    with gated_server() as (url, pool):
        pool.gate.set()
        first = httpx.post(f"{url}/v1/motions", json={**BODY, "seed": 5, "format": "glb"}, timeout=WAIT_S)
        assert first.status_code == 200 and first.headers["X-Cache"] == "miss" and len(pool.jobs) == 1
        again = httpx.post(f"{url}/v1/motions", json={**BODY, "seed": 5, "format": "glb"}, timeout=WAIT_S)
        by_id = httpx.get(f"{url}/v1/motions/{first.headers['X-Motion-Id']}.glb", timeout=WAIT_S)
        for r in (again, by_id):
            assert r.status_code == 200 and r.headers["X-Cache"] == "hit" and r.content == first.content
        assert len(pool.jobs) == 1
        skeleton = httpx.post(f"{url}/v1/motions", json={**BODY, "seed": 5, "format": "glb", "include_mesh": False},
                              timeout=WAIT_S)
        assert skeleton.status_code == 200 and len(pool.jobs) == 2  # other options: rendered afresh


# ---- connections --------------------------------------------------------------------------------------
def _connect(url: str) -> socket.socket:
    return socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])), timeout=WAIT_S)


def _read_to_eof(s: socket.socket) -> bytes:
    data = b""
    while chunk := s.recv(65536):
        data += chunk
    return data


def test_half_sent_headers_and_idle_connections_are_closed():
    with gated_server() as (url, _):
        with _connect(url) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: t\r\nX-Slow: ")  # never finishes its headers
            got = _read_to_eof(s)
        assert got.startswith(b"HTTP/1.1 408") and b"request_timeout" in got
        with _connect(url) as s:  # connects and sends nothing
            assert _read_to_eof(s).startswith(b"HTTP/1.1 408")


def test_an_idle_keep_alive_connection_is_closed():
    with gated_server() as (url, _):
        with _connect(url) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n")
            got = _read_to_eof(s)  # the answer, then (keep-alive 1 s) the close
        assert got.startswith(b"HTTP/1.1 200") and got.count(b"HTTP/1.1") == 1


def test_a_stalled_body_gets_408():
    with gated_server() as (url, pool):
        with _connect(url) as s:
            s.sendall(b"POST /v1/motions HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 100\r\n\r\n{\"intent\": ")
            got = _read_to_eof(s)
        assert got.startswith(b"HTTP/1.1 408") and b"request_timeout" in got
        assert pool.jobs == []


# ---- the real server: imos serve with its worker processes ---------------------------------------------
@pytest.fixture(scope="module")
def real_server():
    settings = get_settings()
    if not (settings.model_dir / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {settings.model_dir}")
    with imos_serve({"IMOS_STORE_BACKEND": "memory", "IMOS_WORKERS": "2", "IMOS_WORKER_MODE": "process"}) as served:
        yield served


def test_generation_runs_in_worker_processes(real_server):
    from benchmarks.loadtest import _tree

    url, proc = real_server
    workers = [p for p in _tree(proc.pid) if p != proc.pid and "spawn_main" in _cmdline(p)]  # spawned workers
    assert len(workers) == 2, _tree(proc.pid)
    with ThreadPoolExecutor(6) as ex:
        results = list(ex.map(lambda seed: httpx.post(f"{url}/v1/motions", json={**BODY, "seed": seed}, timeout=120),
                              range(100, 106)))
    assert [r.status_code for r in results] == [200] * 6
    assert len({r.headers["X-Motion-Id"] for r in results}) == 6


def test_a_dead_worker_is_replaced(real_server):
    from benchmarks.loadtest import _tree

    url, proc = real_server
    victim = next(p for p in _tree(proc.pid) if "spawn_main" in _cmdline(p))
    os.kill(victim, 9)
    until(lambda: not Path(f"/proc/{victim}").exists() or "Z" in Path(f"/proc/{victim}/stat").read_text().split()[2],
          "the worker to die")
    with ThreadPoolExecutor(4) as ex:  # both workers get jobs: the dead one is replaced first
        results = list(ex.map(lambda seed: httpx.post(f"{url}/v1/motions", json={**BODY, "seed": seed}, timeout=300),
                              range(200, 208)))
    assert [r.status_code for r in results] == [200] * 8
    workers = [p for p in _tree(proc.pid) if "spawn_main" in _cmdline(p)]
    assert len(workers) == 2 and victim not in workers


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def test_the_loadtest_command_reports_one_json_object(real_server):
    url, proc = real_server
    out = subprocess.run([sys.executable, "-m", "imos_cli", "loadtest", "--url", url, "--pid", str(proc.pid),
                          "--concurrency", "1,3", "--seconds", "2", "--warmup-requests", "2",
                          "--health-interval", "0.1"], capture_output=True, text=True, timeout=180, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    (line,) = out.stdout.strip().splitlines()
    d = json.loads(line)
    assert [lv["concurrency"] for lv in d["levels"]] == [1, 3]
    for lv in d["levels"]:
        assert lv["ok"] > 0 and lv["other_5xx"] == 0 and lv["transport_errors"] == {}
        assert lv["latency_ms"]["p50"] is not None and lv["healthz_ms"]["p99"] is not None
        assert lv["shed_503_without_retry_after"] == 0
    assert d["rss_mb_after_warmup"]["processes"] >= 3 and d["rss_mb_end"]["total"] > 0


def test_loadtest_refuses_other_hosts():
    out = subprocess.run([sys.executable, "-m", "imos_cli", "loadtest", "--url", "http://10.1.2.3:8000",
                          "--seconds", "1"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode != 0 and "loopback" in out.stderr
