"""Prometheus metrics: requests, errors, latency per route and per stage. One registry per app
(per process: run one uvicorn process per container, as the Dockerfile does)."""

from __future__ import annotations

import time

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client import CONTENT_TYPE_LATEST  # noqa: F401  (re-exported for the router)

_LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
_STAGE_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("imos_http_requests", "HTTP requests", ["method", "route", "status"], registry=r)
        self.errors = Counter("imos_http_errors", "HTTP responses with status >= 400",
                              ["route", "status", "code"], registry=r)
        self.latency = Histogram("imos_http_request_duration_seconds", "HTTP request latency",
                                 ["method", "route"], buckets=_LATENCY_BUCKETS, registry=r)
        self.stages = Histogram("imos_stage_duration_seconds", "server time per stage (generation stages, "
                                "export, store)", ["stage"], buckets=_STAGE_BUCKETS, registry=r)
        self.generations = Counter("imos_generations", "motions generated", ["outcome"], registry=r)
        self.samples = Counter("imos_samples_generated", "samples generated", registry=r)
        self.store = Counter("imos_store_lookups", "motion store lookups", ["result"], registry=r)
        self.ready = Gauge("imos_ready", "1 when the model is loaded and warmed", registry=r)
        self.model_info = Gauge("imos_model_info", "the served model", ["name", "version", "fingerprint"],
                                registry=r)
        # Admission (service.api.admission) and the generation workers.
        self.queue_depth = Gauge("imos_queue_depth", "requests waiting for a generation worker", registry=r)
        self.busy_workers = Gauge("imos_workers_busy", "generation workers running a job", registry=r)
        self.workers = Gauge("imos_workers", "generation workers started", registry=r)
        self.shed = Counter("imos_requests_shed", "requests refused or dropped before any work: queue_full and "
                            "deadline (503 + Retry-After), disconnected (the client left)", ["reason"], registry=r)
        self.deadline_misses = Counter("imos_deadline_misses", "requests that could not start before their "
                                       "deadline (503 + Retry-After)", registry=r)
        for reason in ("queue_full", "deadline", "disconnected"):
            self.shed.labels(reason)

    def stage(self, name: str, ms: float) -> None:
        self.stages.labels(stage=name).observe(max(float(ms), 0.0) / 1000.0)

    def exposition(self) -> bytes:
        return generate_latest(self.registry)


class MetricsMiddleware:
    """Pure ASGI: counts and times every HTTP request by its route template (not the raw path)."""

    def __init__(self, app, metrics: Metrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        scope.setdefault("state", {})["started"] = start  # the handlers' timings_ms.total starts here
        status = {"code": 500}

        async def _send(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, _send)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or ("unmatched" if status["code"] == 404 else "other")
            m = self.metrics
            m.requests.labels(scope["method"], path, str(status["code"])).inc()
            m.latency.labels(scope["method"], path).observe(time.perf_counter() - start)
            if status["code"] >= 400:
                code = (scope.get("state") or {}).get("error_code", "")
                m.errors.labels(path, str(status["code"]), str(code)).inc()
