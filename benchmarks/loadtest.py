"""`imos loadtest`: closed-loop load over loopback HTTP, one JSON object on stdout.

    imos loadtest --concurrency 1,4,16,64 --seconds 20            # starts its own server
    imos loadtest --url http://127.0.0.1:8000 --pid 1234 ...       # a running one (loopback only)

Per concurrency level, `c` clients each POST /v1/motions in a loop for `--seconds`, every request
with a fresh seed (so every one is generated: no store hits), while a probe GETs /healthz every
`--health-interval` s on its own connection. A client that gets 503 waits its Retry-After (at
most `--max-backoff` s) before the next request, as a well-behaved client does. Reported per
level: accepted (200) requests/s, their p50/p95/p99 latency, 503s (and any without Retry-After),
other 5xx, other statuses, transport errors, /healthz p50/p99, and requests/s per quarter of the
level (does throughput hold as the store fills?). Around the levels: the server's RSS (its
process and its children, the generation workers) after the warm-up and at the end, and the
machine's load average. `--abandon N` adds N clients that give up after 0.5 s during the last
level, and reads from /metrics how many of those requests were dropped unstarted.

Everything is bounded: the levels' durations, `--max-requests` per level, and timeouts on every
request. Only loopback URLs are accepted.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")
REQUEST = {"intent": "drink", "object": "mug", "keyframes": 15, "fps": 30, "num_samples": 1}


# ---- numbers ------------------------------------------------------------------------------------
def percentile(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    k = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return round(s[k], 2)


def summary_ms(xs: list[float]) -> dict:
    return {"n": len(xs), "p50": percentile(xs, 50), "p95": percentile(xs, 95), "p99": percentile(xs, 99),
            "max": round(max(xs), 2) if xs else None}


# ---- the server's memory ------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            out += [int(x) for x in task.read_text().split()]
        except OSError:
            pass
    return out


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _tree(pid: int) -> list[int]:
    pids, todo = [], [pid]
    while todo:
        p = todo.pop()
        pids.append(p)
        todo += _children(p)
    return pids


def tree_cpu_s(pid: int | None) -> float | None:
    """CPU seconds (user + system) a process and its live descendants have used."""
    if pid is None or not Path(f"/proc/{pid}").exists():
        return None
    total = 0
    for p in _tree(pid):
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total / os.sysconf("SC_CLK_TCK")


def tree_rss_mb(pid: int | None) -> dict | None:
    """RSS of a process and its descendants (Linux /proc), MiB."""
    if pid is None or not Path(f"/proc/{pid}").exists():
        return None
    pids = _tree(pid)
    per = {p: round(_rss_kib(p) / 1024.0, 1) for p in pids}
    return {"total": round(sum(per.values()), 1), "server": per[pid], "processes": len(pids)}


def machine() -> dict:
    load = os.getloadavg()
    return {"loadavg_1_5_15": [round(x, 2) for x in load], "cpus": os.cpu_count()}


# ---- a lean HTTP/1.1 client (keep-alive; the load generator shares the machine's CPUs) -----------
class Conn:
    """One keep-alive connection; `request` returns (status, headers, body)."""

    def __init__(self, host: str, port: int, timeout: float = 60.0) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self.reader = self.writer = None

    async def _open(self) -> None:
        self.reader, self.writer = await asyncio.wait_for(asyncio.open_connection(self.host, self.port), 10.0)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    async def request(self, method: str, path: str, body: bytes | None = None) -> tuple[int, dict, bytes]:
        try:
            return await asyncio.wait_for(self._request(method, path, body), self.timeout)
        except BaseException:
            self.close()
            raise

    async def _request(self, method: str, path: str, body: bytes | None) -> tuple[int, dict, bytes]:
        if self.writer is None:
            await self._open()
        head = f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n"
        if body is not None:
            head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
        self.writer.write(head.encode() + b"\r\n" + (body or b""))
        raw = await self.reader.readuntil(b"\r\n\r\n")
        lines = raw.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        headers = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:] if ln)}
        if headers.get("transfer-encoding") == "chunked":
            data = await self._chunked()
        else:
            data = await self.reader.readexactly(int(headers.get("content-length", 0))) if method != "HEAD" else b""
        if headers.get("connection", "").lower() == "close":
            self.close()
        return status, headers, data

    async def _chunked(self) -> bytes:
        parts = []
        while True:
            size = int((await self.reader.readuntil(b"\r\n")).split(b";")[0], 16)
            parts.append(await self.reader.readexactly(size + 2))
            if size == 0:
                return b"".join(p[:-2] for p in parts)


def _host_port(url: str) -> tuple[str, int]:
    u = urlparse(url)
    return (u.hostname or "127.0.0.1"), (u.port or 80)


# ---- one level ----------------------------------------------------------------------------------
@dataclass
class Level:
    concurrency: int
    seconds: float
    ok_ms: list[float] = field(default_factory=list)
    ok_at: list[float] = field(default_factory=list)  # completion times, s since the level began
    statuses: dict[int, int] = field(default_factory=dict)
    shed_without_retry_after: int = 0
    errors: dict[str, int] = field(default_factory=dict)
    health_ms: list[float] = field(default_factory=list)
    health_failures: int = 0

    def report(self, elapsed: float) -> dict:
        s = self.statuses
        other_5xx = sum(n for code, n in s.items() if code >= 500 and code != 503)
        quarters = [0, 0, 0, 0]
        for t in self.ok_at:
            quarters[min(3, int(4 * t / max(elapsed, 1e-9)))] += 1
        return {
            "concurrency": self.concurrency, "seconds": round(elapsed, 2), "requests": sum(s.values()),
            "ok": s.get(200, 0), "requests_per_s": round(s.get(200, 0) / elapsed, 2),
            "latency_ms": summary_ms(self.ok_ms), "shed_503": s.get(503, 0),
            "shed_503_without_retry_after": self.shed_without_retry_after, "other_5xx": other_5xx,
            "other_status": {str(k): v for k, v in sorted(s.items()) if k not in (200, 503) and k < 500},
            "transport_errors": dict(self.errors),
            "requests_per_s_by_quarter": [round(4 * q / elapsed, 2) for q in quarters],
            "healthz_ms": {**summary_ms(self.health_ms), "failures": self.health_failures},
        }


async def _client(url: str, level: Level, seeds, end: float, cap: list[int], body: dict, max_backoff: float,
                  t0: float) -> None:
    conn = Conn(*_host_port(url))
    try:
        while time.monotonic() < end and cap[0] > 0:
            cap[0] -= 1
            payload = json.dumps({**body, "seed": next(seeds)}).encode()
            t = time.perf_counter()
            try:
                status, headers, _ = await conn.request("POST", "/v1/motions", payload)
            except (OSError, asyncio.TimeoutError, asyncio.IncompleteReadError, ValueError) as e:
                level.errors[type(e).__name__] = level.errors.get(type(e).__name__, 0) + 1
                await asyncio.sleep(0.05)
                continue
            level.statuses[status] = level.statuses.get(status, 0) + 1
            if status == 200:
                level.ok_ms.append((time.perf_counter() - t) * 1000.0)
                level.ok_at.append(time.monotonic() - t0)
            elif status == 503:
                retry = headers.get("retry-after")
                if retry is None:
                    level.shed_without_retry_after += 1
                await asyncio.sleep(min(float(retry or 1), max_backoff))
    finally:
        conn.close()


async def _probe(url: str, level: Level, end: float, interval: float) -> None:
    conn = Conn(*_host_port(url), timeout=30.0)
    try:
        while time.monotonic() < end:
            t = time.perf_counter()
            try:
                status, _, _ = await conn.request("GET", "/healthz")
                ok = status == 200
            except (OSError, asyncio.TimeoutError, asyncio.IncompleteReadError, ValueError):
                ok = False
            if ok:
                level.health_ms.append((time.perf_counter() - t) * 1000.0)
            else:
                level.health_failures += 1
            await asyncio.sleep(interval)
    finally:
        conn.close()


async def _abandoners(url: str, n: int, body: dict, seeds) -> dict:
    """n clients that each send one request and give up (close the connection) after 0.5 s."""
    gave_up = 0

    async def one() -> None:
        nonlocal gave_up
        conn = Conn(*_host_port(url), timeout=0.5)
        try:
            await conn.request("POST", "/v1/motions", json.dumps({**body, "seed": next(seeds)}).encode())
        except asyncio.TimeoutError:
            gave_up += 1
        except (OSError, asyncio.IncompleteReadError, ValueError):
            pass
        finally:
            conn.close()

    await asyncio.gather(*(one() for _ in range(n)))
    return {"sent": n, "gave_up_after_0_5_s": gave_up}


async def run_level(url: str, concurrency: int, seconds: float, *, seeds, body: dict, max_requests: int,
                    health_interval: float, max_backoff: float, abandon: int = 0) -> dict:
    level = Level(concurrency, seconds)
    t0 = time.monotonic()
    end = t0 + seconds
    cap = [max_requests]
    probe = asyncio.ensure_future(_probe(url, level, end, health_interval))
    tasks = [_client(url, level, seeds, end, cap, body, max_backoff, t0) for _ in range(concurrency)]
    if abandon:
        async def later():
            await asyncio.sleep(seconds / 2)
            return await _abandoners(url, abandon, body, seeds)
        tasks.append(later())
    results = await asyncio.gather(*tasks)
    elapsed = time.monotonic() - t0
    probe.cancel()
    out = level.report(elapsed)
    if abandon:
        out["abandoned"] = results[-1]
    return out


# ---- the server -----------------------------------------------------------------------------------
def check_loopback(url: str) -> str:
    host = urlparse(url).hostname or ""
    if host not in {h.strip("[]") for h in LOOPBACK}:
        raise SystemExit(f"imos loadtest sends traffic to loopback addresses only (127.0.0.1, localhost, ::1); "
                         f"got {url}")
    return url.rstrip("/")


async def _metric(url: str, name: str) -> float:
    conn = Conn(*_host_port(url), timeout=10.0)
    try:
        text = (await conn.request("GET", "/metrics"))[2].decode()
    finally:
        conn.close()
    return sum(float(line.rsplit(" ", 1)[1]) for line in text.splitlines() if line.startswith(name))


async def measure(url: str, args, pid: int | None) -> dict:
    body = {**REQUEST, "format": args.format}
    seeds = itertools.count(args.seed0)
    out: dict = {"url": url, "request": body, "machine_before": machine()}
    if args.warmup_requests:
        await run_level(url, 2, 3600.0, seeds=seeds, body=body, max_requests=args.warmup_requests,
                        health_interval=1.0, max_backoff=args.max_backoff)
    out["rss_mb_after_warmup"] = tree_rss_mb(pid)
    levels = []
    shed_before = await _metric(url, 'imos_requests_shed_total{reason="disconnected"}')
    for i, c in enumerate(args.concurrency):
        last = i == len(args.concurrency) - 1
        cpu0, mine0, t0 = tree_cpu_s(pid), time.process_time(), time.monotonic()
        lv = await run_level(url, c, args.seconds, seeds=seeds, body=body, max_requests=args.max_requests,
                             health_interval=args.health_interval, max_backoff=args.max_backoff,
                             abandon=args.abandon if last else 0)
        lv["machine_loadavg_1"] = round(os.getloadavg()[0], 2)
        lv["client_cpu_ms_per_request"] = round(1000 * (time.process_time() - mine0) / max(lv["requests"], 1), 2)
        cpu1 = tree_cpu_s(pid)
        if cpu0 is not None and cpu1 is not None:  # what the server used, whatever else runs on the machine
            lv["server_cpu_ms_per_ok_request"] = round(1000 * (cpu1 - cpu0) / max(lv["ok"], 1), 2)
            lv["server_cpu_cores_used"] = round((cpu1 - cpu0) / (time.monotonic() - t0), 2)
        levels.append(lv)
    if args.abandon:
        await asyncio.sleep(2.0)
        dropped = await _metric(url, 'imos_requests_shed_total{reason="disconnected"}') - shed_before
        levels[-1]["abandoned"]["dropped_unstarted_per_metrics"] = int(dropped)
    out["levels"] = levels
    out["rss_mb_end"] = tree_rss_mb(pid)
    a, b = out["rss_mb_after_warmup"], out["rss_mb_end"]
    out["rss_growth_pct"] = round(100.0 * (b["total"] - a["total"]) / a["total"], 2) if a and b else None
    out["total_requests"] = sum(lv["requests"] for lv in levels)
    best = max((lv["requests_per_s"] for lv in levels), default=0.0)
    out["best_requests_per_s"] = best
    out["machine_after"] = machine()
    return out


def run(args) -> dict:
    from benchmarks.http_api import free_port, start_server, stop_server, wait_ready

    if args.url:
        url = check_loopback(args.url)
        ready = wait_ready(url, timeout=60.0)
        result = asyncio.run(measure(url, args, args.pid))
        return {**result, "server": {"started_by_loadtest": False, "model": ready.get("model")}}
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    tmp = Path(tempfile.mkdtemp(prefix="imos-loadtest-"))
    env = {"IMOS_STORE_BACKEND": args.store, "IMOS_STORE_DIR": str(tmp / "store")}
    for name in ("workers", "worker_mode", "queue_size", "deadline_s"):
        value = getattr(args, name)
        if value is not None:
            env[f"IMOS_{name.upper()}"] = str(value)
    proc = start_server(port, env, tmp / "server.log")
    try:
        t = time.perf_counter()
        ready = wait_ready(url, proc=proc)
        start_s = round(time.perf_counter() - t, 2)
        result = asyncio.run(measure(url, args, proc.pid))
    finally:
        stop_server(proc)
        log = (tmp / "server.log").read_text(errors="replace")[-2000:]
        shutil.rmtree(tmp, ignore_errors=True)
    from service.config import get_settings

    s = get_settings()
    server = {"started_by_loadtest": True, "command": "imos serve (uvicorn, 1 process)", "start_s": start_s,
              "model": ready.get("model"), "store": args.store,
              "workers": int(env.get("IMOS_WORKERS", s.workers)), "worker_mode": env.get("IMOS_WORKER_MODE", s.worker_mode),
              "queue_size": int(env.get("IMOS_QUEUE_SIZE", s.queue_size)),
              "deadline_s": float(env.get("IMOS_DEADLINE_S", s.deadline_s))}
    if "Traceback" in log:
        server["log_tail"] = log
    return {**result, "server": server}


def _levels(text: str) -> list[int]:
    try:
        levels = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--concurrency wants integers like 1,4,16,64; got {text!r}") from None
    if not levels or any(c < 1 or c > 512 for c in levels):
        raise argparse.ArgumentTypeError("--concurrency levels must be in [1, 512]")
    return levels


def add_loadtest_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--concurrency", type=_levels, default=[1, 4, 16, 64], help="levels, e.g. 1,4,16,64")
    p.add_argument("--seconds", type=float, default=20.0, help="duration of each level (at most 3600)")
    p.add_argument("--url", default=None, help="a running server on loopback (default: start one)")
    p.add_argument("--pid", type=int, default=None, help="with --url: the server's pid, for its RSS")
    p.add_argument("--format", choices=["json", "glb"], default="json")
    p.add_argument("--warmup-requests", type=int, default=40, help="requests before the RSS baseline")
    p.add_argument("--max-requests", type=int, default=100_000, help="cap per level")
    p.add_argument("--health-interval", type=float, default=0.05, help="s between /healthz probes")
    p.add_argument("--max-backoff", type=float, default=2.0, help="most s a client waits on a 503's Retry-After")
    p.add_argument("--abandon", type=int, default=0, help="clients that give up after 0.5 s, in the last level")
    p.add_argument("--seed0", type=int, default=1_000_000, help="first seed (each request takes the next)")
    p.add_argument("--store", choices=["disk", "memory"], default="disk", help="the started server's store "
                   "(disk: a fresh temporary folder)")
    p.add_argument("--workers", type=int, default=None, help="the started server's IMOS_WORKERS")
    p.add_argument("--worker-mode", choices=["process", "thread"], default=None, dest="worker_mode")
    p.add_argument("--queue-size", type=int, default=None, dest="queue_size")
    p.add_argument("--deadline", type=float, default=None, dest="deadline_s")


def run_loadtest(args: argparse.Namespace) -> int:
    from benchmarks.http_api import require_httpx

    if not 0 < args.seconds <= 3600:
        raise SystemExit("--seconds must be in (0, 3600]")
    require_httpx("imos loadtest")
    print(json.dumps(run(args)))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="imos loadtest", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_loadtest_arguments(p)
    return run_loadtest(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
