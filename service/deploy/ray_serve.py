"""The service on Ray Serve: the same FastAPI app (service.api.app.create_app), many replicas.

    imos serve --ray --replicas 2                  # a local Ray, 2 replicas, http://127.0.0.1:8000
    imos serve --ray --autoscale 1:4               # replicas follow the ongoing requests
    serve run docker/ray/serve.yaml                # a cluster (ray start --head / --address)

Each replica is one Ray actor process holding one model runtime (one generation worker in the
replica's own process, IMOS_WORKER_MODE=thread, one intra-op thread, 1 CPU of the cluster). Its
constructor loads and warms the model before it returns, so Serve routes to it only once it is
ready; `check_health` keeps asking the model's state. Every response names the replica that
answered in X-Replica-Id.

What every replica shares: the motion store (IMOS_STORE_BACKEND=shared on IMOS_STORE_DIR,
service/api/shared_store.py: a folder on one host, a shared volume across hosts) and through it
the metrics (service/deploy/cluster_metrics.py). Motion ids and bytes depend only on the request
and the model, so any replica serves any id with the same bytes.

Probes behind the Serve proxy: /healthz (the replica that answers is alive), /readyz (it has its
model; Serve sends nothing to a replica before that), /metrics (every replica's series, labelled
`replica`). Admission: a replica takes MAX_ONGOING_REQUESTS requests at once (one generates, the
rest wait in its queue, IMOS_DEADLINE_S applies); the proxy holds up to IMOS_QUEUE_SIZE more and
refuses beyond that with 503 + Retry-After, as one server does.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re

from ray import serve
from ray.serve.config import AutoscalingConfig, BackpressureConfig

from service.api.gateway import Gateway
from service.config import Settings, apply_thread_settings, get_settings
from service.deploy.cluster_metrics import ClusterMetrics, metrics_folder

log = logging.getLogger("service.api")

APP_NAME = "imos"
DEPLOYMENT_NAME = "imos"
REPLICA_HEADER = "X-Replica-Id"
# At once in a replica: one request generates, the others wait in its admission queue. Small, so
# that the proxy keeps the rest and hands each to whichever replica frees first; above 1 so that
# probes and store hits are not held behind a generation.
MAX_ONGOING_REQUESTS = 4
TARGET_ONGOING_REQUESTS = 2  # autoscaling: a replica busy with one generation and one waiting
RETRY_AFTER_S = 1
_AUTOSCALE = re.compile(r"^(\d+):(\d+)$")


def replica_settings(settings: Settings) -> Settings:
    """One model runtime per replica, in the replica's process, with one intra-op thread."""
    return settings.replace(workers=1, worker_mode="thread", torch_threads=1, ort_threads=1)


def parse_autoscale(text: str) -> tuple[int, int]:
    """'MIN:MAX' -> (min, max), 1 <= MIN <= MAX."""
    m = _AUTOSCALE.match(str(text).strip())
    if not m or not 1 <= int(m[1]) <= int(m[2]):
        raise ValueError(f"--autoscale {text!r}: expected MIN:MAX with 1 <= MIN <= MAX, e.g. 1:4")
    return int(m[1]), int(m[2])


class ReplicaIdMiddleware:
    """Pure ASGI: X-Replica-Id on every HTTP response."""

    def __init__(self, app, replica_id: str) -> None:
        self.app, self.header = app, (REPLICA_HEADER.lower().encode(), replica_id.encode())

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def _send(message):
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), self.header]}
            await send(message)

        await self.app(scope, receive, _send)


class ReplicaGateway(Gateway):
    """The gateway of one replica: its metrics file goes when it stops."""

    def stop(self) -> None:
        super().stop()
        self.metrics.stop()


@serve.deployment(name=DEPLOYMENT_NAME, ray_actor_options={"num_cpus": 1}, max_ongoing_requests=MAX_ONGOING_REQUESTS,
                  health_check_period_s=10, health_check_timeout_s=30, graceful_shutdown_timeout_s=20)
@serve.ingress()
class ImosReplica:
    async def __init__(self, env: dict[str, str] | None = None) -> None:
        os.environ.update(env or {})  # the IMOS_* settings of whoever deployed it
        self.settings = replica_settings(get_settings())
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            os.environ[var] = "1"
        apply_thread_settings(self.settings)
        context = serve.get_replica_context()
        self.replica_id = context.replica_id.unique_id
        metrics = ClusterMetrics(metrics_folder(self.settings.store_dir, context.app_name), self.replica_id)
        self.gateway = ReplicaGateway(self.settings, metrics=metrics)
        await asyncio.to_thread(self.gateway.load)  # the model loaded and warmed before Serve routes here
        if not self.gateway.ready:
            raise RuntimeError(f"replica {self.replica_id}: the model did not load: {self.gateway.error}")
        metrics.start()
        log.info("replica %s ready in %.1f s (store %s at %s)", self.replica_id, self.gateway.load_s,
                 self.settings.store_backend, self.settings.store_dir)

    def __serve_build_asgi_app__(self):
        from service.api.app import create_app

        app = create_app(self.settings, engine=self.gateway, load="sync")  # already loaded: no second load
        app.add_middleware(ReplicaIdMiddleware, replica_id=self.replica_id)
        return app

    def check_health(self) -> None:
        if not self.gateway.ready:
            raise RuntimeError(f"the model is {self.gateway.state}: {self.gateway.error or ''}")


def deployment_options(replicas: int | None = None, autoscale: str | None = None,
                       queue_size: int | None = None) -> dict:
    """serve.deployment options: a fixed count, or autoscaling between MIN and MAX."""
    if replicas is not None and autoscale is not None:
        raise ValueError("give --replicas or --autoscale, not both")
    queue = get_settings().queue_size if queue_size is None else queue_size
    options: dict = {"max_queued_requests": queue,
                     "backpressure_config": BackpressureConfig(status_code=503, retry_after_s=RETRY_AFTER_S)}
    if autoscale is not None:
        lo, hi = parse_autoscale(autoscale)
        options["autoscaling_config"] = AutoscalingConfig(min_replicas=lo, max_replicas=hi,
                                                          target_ongoing_requests=TARGET_ONGOING_REQUESTS)
    else:
        n = 1 if replicas is None else int(replicas)
        if n < 1:
            raise ValueError(f"--replicas {n}: at least 1")
        options["num_replicas"] = n
    return options


def replica_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The IMOS_* settings here, for the replicas; the store shared unless set otherwise."""
    env = {k: v for k, v in os.environ.items() if k.startswith("IMOS_")}
    env.setdefault("IMOS_STORE_BACKEND", "shared")
    env.update(extra or {})
    return env


def build_app(args: dict | None = None):
    """The Serve application. `args` (a Serve config's `args:`): replicas, autoscale ('MIN:MAX'),
    env (IMOS_* settings for the replicas, over those of the process that builds it)."""
    args = dict(args or {})
    unknown = sorted(set(args) - {"replicas", "autoscale", "env"})
    if unknown:
        raise ValueError(f"unknown args {unknown}; accepted: replicas, autoscale ('MIN:MAX'), env")
    options = deployment_options(args.get("replicas"), args.get("autoscale"))
    return ImosReplica.options(**options).bind(replica_env(args.get("env")))


def serve_ray(host: str = "127.0.0.1", port: int = 8000, *, replicas: int | None = None,
              autoscale: str | None = None, stop=None) -> None:
    """`imos serve --ray`: Ray (RAY_ADDRESS's cluster, else a local one), Serve's proxy on
    host:port, the app deployed; runs until SIGINT/SIGTERM (or `stop`, an Event), then shuts down."""
    import signal
    import threading

    import ray

    stop = stop or threading.Event()
    ray.init(address=os.environ.get("RAY_ADDRESS"), include_dashboard=False, log_to_driver=True)
    for sig in (signal.SIGINT, signal.SIGTERM):  # after ray.init, which installs handlers of its own
        signal.signal(sig, lambda *_: stop.set())
    try:
        serve.start(http_options={"host": host, "port": port})
        serve.run(build_app({"replicas": replicas, "autoscale": autoscale}), name=APP_NAME, route_prefix="/")
        log.warning("imos on Ray Serve: http://%s:%d (%s)", host, port,
                    f"autoscale {autoscale}" if autoscale else f"{replicas or 1} replicas")
        stop.wait()
    finally:
        serve.shutdown()
        ray.shutdown()
