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

How requests reach a replica (IMOS_RAY_INGRESS, `ingress_env`): `haproxy` (the default) is Ray
Serve's HAProxy ingress: HAProxy (C) on the HTTP port, load-balancing (least connections) onto
an HTTP server inside each replica (Serve's direct ingress). `proxy` is Serve's Python proxy
actor, which hands every request to a replica as a Ray actor call: on the 2-core VM it cost
about as much CPU per request as the model (README "Scale out" has the figures).

Probes behind the ingress: /healthz (the replica that answers is alive), /readyz (it has its
model; Serve sends nothing to a replica before that), /metrics (every replica's series, labelled
`replica`). Admission: a replica takes MAX_ONGOING_REQUESTS requests at once (one generates, the
rest wait in its queue, IMOS_DEADLINE_S applies); IMOS_QUEUE_SIZE more wait (in each replica
under `haproxy`, in the proxy under `proxy`) and beyond that the answer is 503 + Retry-After, as
one server's.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
import socket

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
INGRESSES = ("haproxy", "proxy")
# Serve's own access log (a line per request in every process it passes) off: the app logs.
LOGGING = {"enable_access_log": False}


def replica_settings(settings: Settings) -> Settings:
    """One model runtime per replica, in the replica's process, with one intra-op thread."""
    return settings.replace(workers=1, worker_mode="thread", torch_threads=1, ort_threads=1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ingress_env(ingress: str | None = None, *, local: bool = True) -> dict[str, str]:
    """Ray settings for the Serve processes, to be in the environment of whoever starts Ray (the
    raylet passes it to every worker): `ray start` on a cluster, `ray.init` for a local one.

    `haproxy`: Serve's HAProxy ingress with its throughput settings (direct ingress into each
    replica, no request-path logging to stderr, HAProxy's per-request metrics log off: /metrics
    is the app's). `proxy`: Serve's Python proxy. Both: Ray's workers at the scheduling priority
    of a plain `imos serve` (Ray starts them at nice 15, so any other program on the machine
    comes first). `local`: one machine, possibly beside other local Rays (tests, benchmarks):
    HAProxy's fallback proxy on a free port instead of 8500, and a short drain on shutdown (no
    load balancer elsewhere has to learn that a replica goes)."""
    ingress = ingress or os.environ.get("IMOS_RAY_INGRESS", "haproxy")
    if ingress not in INGRESSES:
        raise ValueError(f"IMOS_RAY_INGRESS={ingress!r}: expected one of {', '.join(INGRESSES)}")
    env = {"RAY_worker_niceness": "0"}
    if ingress == "haproxy":
        env.update(RAY_SERVE_ENABLE_HA_PROXY="1", RAY_SERVE_THROUGHPUT_OPTIMIZED="1",
                   RAY_SERVE_HAPROXY_METRICS_ENABLED="0")
        if local:
            env.update(RAY_SERVE_FALLBACK_PROXY_HTTP_PORT=str(_free_port()),
                       RAY_SERVE_DIRECT_INGRESS_MIN_DRAINING_PERIOD_S="1")
    else:
        env.update(RAY_SERVE_ENABLE_HA_PROXY="0", RAY_SERVE_THROUGHPUT_OPTIMIZED="0")
    return env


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
                  health_check_period_s=10, health_check_timeout_s=30, graceful_shutdown_timeout_s=20,
                  logging_config=LOGGING)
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
    """`imos serve --ray`: Ray (RAY_ADDRESS's cluster, else a local one), Serve's ingress on
    host:port, the app deployed; runs until SIGINT/SIGTERM (or `stop`, an Event), then shuts down.
    A local Ray gets `ingress_env()` (RAY_* variables already set win); a cluster has whatever
    its `ray start` had."""
    import signal
    import threading

    import ray

    stop = stop or threading.Event()
    address = os.environ.get("RAY_ADDRESS")
    if not address:
        for k, v in ingress_env().items():
            os.environ.setdefault(k, v)
    ray.init(address=address, include_dashboard=False, log_to_driver=True)
    for sig in (signal.SIGINT, signal.SIGTERM):  # after ray.init, which installs handlers of its own
        signal.signal(sig, lambda *_: stop.set())
    try:
        serve.start(http_options={"host": host, "port": port}, logging_config=LOGGING)
        serve.run(build_app({"replicas": replicas, "autoscale": autoscale}), name=APP_NAME, route_prefix="/")
        log.warning("imos on Ray Serve: http://%s:%d (%s)", host, port,
                    f"autoscale {autoscale}" if autoscale else f"{replicas or 1} replicas")
        stop.wait()
    finally:
        serve.shutdown()
        ray.shutdown()
