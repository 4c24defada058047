"""Helpers for tests over a real HTTP server: `imos serve` in its own process, waiting for a
condition, reading one /metrics sample."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import httpx

from benchmarks.http_api import free_port, wait_ready

REPO = Path(__file__).resolve().parents[1]


@contextmanager
def imos_serve(env: dict[str, str] | None = None, timeout: float = 600):
    """`imos serve` on a free port with os.environ plus `env`; yields (url, process), stops it after."""
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--port", str(port), "--log-level",
                             "warning", "--no-access-log"], env={**os.environ, **(env or {})}, cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, timeout=timeout, proc=proc)
        yield url, proc
    finally:
        proc.terminate()
        proc.wait(30)


def wait_until(condition, what: str, wait_s: float) -> None:
    deadline = time.monotonic() + wait_s
    while not condition():
        assert time.monotonic() < deadline, f"waited {wait_s:.0f} s for {what}"
        time.sleep(0.02)


def metric(url: str, line: str) -> float:
    """The value of the /metrics sample `line` (name and labels), 0 when absent."""
    for text in httpx.get(f"{url}/metrics", timeout=5).text.splitlines():
        if text.startswith(line + " "):
            return float(text.rsplit(" ", 1)[1])
    return 0.0
