"""The app on Ray Serve (service/deploy/ray_serve.py): one local Ray (2 CPUs), 2 replicas for the
whole module, behind the ingress that `imos serve --ray` uses (IMOS_RAY_INGRESS: HAProxy by
default; `proxy` runs the same tests behind Serve's Python proxy). Both answer (X-Replica-Id); a
motion made through one is fetched through the other (the shared store); the same request gives
the same bytes on each; /metrics through the ingress has every replica; the service shuts down
cleanly. Skipped where the `ray` extra is not installed (CI installs it: .ci/run)."""

from __future__ import annotations

import importlib.util
import os
import socket
import sys
import time
from pathlib import Path

import httpx
import pytest

from service.api.metrics import Metrics
from service.deploy.cluster_metrics import merge_expositions

HAS_RAY = importlib.util.find_spec("ray") is not None and importlib.util.find_spec("ray.serve") is not None
needs_ray = pytest.mark.skipif(not HAS_RAY, reason="ray[serve] is not installed (pip install -c requirements.lock "
                               "-e '.[ray]'); CI installs it")
BODY = {"intent": "drink", "object": "mug", "keyframes": 10, "fps": 30}
GLB = {"accept": "model/gltf-binary"}
TRIES = 60  # requests before both replicas must have answered (the router picks at random)


# ---- without Ray ---------------------------------------------------------------------------------
def test_metrics_of_many_replicas_are_one_exposition_labelled_by_replica():
    a, b = Metrics(), Metrics()
    a.generations.labels("ok").inc(3)
    b.generations.labels("ok").inc(5)
    text = merge_expositions({"r1": a.exposition().decode(), "r2": b.exposition().decode()}).decode()
    assert 'imos_generations_total{outcome="ok",replica="r1"} 3.0' in text
    assert 'imos_generations_total{outcome="ok",replica="r2"} 5.0' in text
    assert text.count("# TYPE imos_generations_total counter") == 1  # one family, contiguous


def test_serve_ray_without_ray_says_how_to_install_it(monkeypatch, capsys):
    from service.cli import build_parser

    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: `import ray` raises ImportError
    monkeypatch.delitem(sys.modules, "service.deploy.ray_serve", raising=False)
    args = build_parser().parse_args(["serve", "--ray", "--replicas", "2"])
    with pytest.raises(SystemExit) as e:
        args.func(args)
    assert "pip install -c requirements.lock -e '.[ray]'" in str(e.value)


@pytest.mark.parametrize("argv, message", [(["--replicas", "2"], "go with --ray"),
                                           (["--ray", "--workers", "2"], "--workers is for one uvicorn"),
                                           (["--ray", "--autoscale", "3:2"], "1 <= MIN <= MAX"),
                                           (["--ray", "--replicas", "0"], "at least 1"),
                                           (["--ray", "--replicas", "2", "--autoscale", "1:2"], "not both")])
def test_serve_ray_refuses_what_does_not_fit(argv, message):
    from service.cli import build_parser

    if "--ray" in argv and not HAS_RAY:
        pytest.skip("ray[serve] is not installed")
    args = build_parser().parse_args(["serve", *argv])
    with pytest.raises(SystemExit) as e:
        args.func(args)
    assert message in str(e.value)


@needs_ray
def test_the_ingress_is_haproxy_or_proxy_and_a_local_one_takes_no_fixed_port(monkeypatch):
    from service.deploy.ray_serve import ingress_env

    monkeypatch.setenv("IMOS_RAY_INGRESS", "nginx")
    with pytest.raises(ValueError, match="expected one of haproxy, proxy"):
        ingress_env()
    local = ingress_env("haproxy")
    with socket.socket() as s:  # the fallback proxy's port (Ray's default: 8500 for every local Ray) is free
        s.bind(("127.0.0.1", int(local["RAY_SERVE_FALLBACK_PROXY_HTTP_PORT"])))
    assert "RAY_SERVE_FALLBACK_PROXY_HTTP_PORT" not in ingress_env("haproxy", local=False)
    assert ingress_env("proxy")["RAY_SERVE_ENABLE_HA_PROXY"] == "0"


@needs_ray
def test_the_serve_config_is_valid_and_builds():
    import yaml
    from ray import serve
    from ray.serve.schema import ServeDeploySchema

    from service.deploy.ray_serve import build_app

    doc = yaml.safe_load((Path(__file__).resolve().parents[1] / "service/deploy/serve.yaml").read_text())
    app = ServeDeploySchema.model_validate(doc).applications[0]
    assert app.import_path == "service.deploy.ray_serve:build_app"
    assert isinstance(build_app(app.args), serve.Application)
    assert isinstance(build_app({"autoscale": "1:3"}), serve.Application)
    with pytest.raises(ValueError, match="accepted: replicas, autoscale"):
        build_app({"replica": 2})


# ---- a local Ray with 2 replicas -------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    if not HAS_RAY:
        pytest.skip("ray[serve] is not installed")
    import ray
    from ray import serve

    from service.config import get_settings
    from service.deploy.ray_serve import APP_NAME, build_app, ingress_env

    if not (get_settings().model_dir / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {get_settings().model_dir}")
    store = tmp_path_factory.mktemp("shared-store")
    port = _free_port()
    saved = dict(os.environ)
    os.environ.update({k: v for k, v in ingress_env().items() if k not in os.environ})  # as serve_ray does
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        serve.start(http_options={"host": "127.0.0.1", "port": port})
        env = {"IMOS_STORE_BACKEND": "shared", "IMOS_STORE_DIR": str(store)}
        serve.run(build_app({"replicas": 2, "env": env}), name=APP_NAME, route_prefix="/")
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120) as client:
            yield {"client": client, "store": Path(store), "serve": serve, "ray": ray}
    finally:
        if ray.is_initialized():
            serve.shutdown()
            ray.shutdown()
        os.environ.clear()
        os.environ.update(saved)


def _until_replica(send, want=lambda rid: True) -> httpx.Response:
    """Send until a replica that `want`s answers (bounded)."""
    for _ in range(TRIES):
        r = send()
        assert r.status_code == 200, (r.status_code, r.text[:300])
        if want(r.headers["x-replica-id"]):
            return r
    raise AssertionError(f"no wanted replica answered in {TRIES} requests")


@needs_ray
def test_two_replicas_answer_and_each_is_ready(cluster):
    client, seen = cluster["client"], {}
    for _ in range(TRIES):
        r = client.get("/readyz")
        assert r.status_code == 200 and r.json()["ready"] and r.json()["state"] == "ready"
        seen[r.headers["x-replica-id"]] = r.json()["model"]
        if len(seen) == 2:
            break
    assert len(seen) == 2, seen
    assert len({m["fingerprint"] for m in seen.values()}) == 1  # one model on every replica
    assert client.get("/healthz").json() == {"status": "ok"}


@needs_ray
def test_a_motion_made_through_one_replica_is_fetched_through_the_other(cluster):
    client = cluster["client"]
    made = client.post("/v1/motions", json={**BODY, "seed": 11}, headers=GLB)
    assert made.status_code == 200, made.text[:300]
    maker, motion_id = made.headers["x-replica-id"], made.headers["x-motion-id"]
    fetched = _until_replica(lambda: client.get(f"/v1/motions/{motion_id}.glb"), lambda rid: rid != maker)
    assert fetched.content == made.content and fetched.headers["x-motion-id"] == motion_id
    assert (cluster["store"] / "motions" / f"{motion_id}.npz").is_file()  # in the folder both read


@needs_ray
def test_the_same_request_gives_the_same_bytes_on_each_replica(cluster):
    client = cluster["client"]
    by_replica: dict[str, bytes] = {}
    for _ in range(TRIES):
        r = client.post("/v1/motions", json={**BODY, "seed": 12, "num_samples": 2}, headers=GLB)
        assert r.status_code == 200, r.text[:300]
        by_replica.setdefault(r.headers["x-replica-id"], r.content)
        if len(by_replica) == 2:
            break
    assert len(by_replica) == 2 and len(set(by_replica.values())) == 1


def _scrape(client) -> tuple[list[str], float]:
    """imos_ready lines, and motions generated on all replicas, from one /metrics."""
    lines = client.get("/metrics").text.splitlines()
    ready = [line for line in lines if line.startswith("imos_ready{")]
    generated = sum(float(line.rsplit(" ", 1)[1]) for line in lines
                    if line.startswith('imos_generations_total{outcome="ok"'))
    return ready, generated


@needs_ray
def test_metrics_through_the_proxy_have_every_replica(cluster):
    deadline = time.monotonic() + 15  # another replica's series are at most FLUSH_S (2 s) old
    while True:
        ready, generated = _scrape(cluster["client"])
        if (len(ready) == 2 and generated >= 2) or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert len(ready) == 2 and all(line.endswith(" 1.0") for line in ready), ready
    assert generated >= 2  # seeds 11 and 12, wherever they ran


@needs_ray
def test_the_service_shuts_down_cleanly(cluster):
    serve, ray, client = cluster["serve"], cluster["ray"], cluster["client"]
    folder = cluster["store"] / ".metrics"
    assert len(list(folder.rglob("*.prom"))) == 2
    serve.delete("imos")  # each replica's lifespan shutdown stops its model runtime
    assert "imos" not in serve.status().applications
    assert list(folder.rglob("*.prom")) == []  # both replicas ran their shutdown
    # The ingress routes nothing any more: no replica answers; HAProxy says 500 (no server: Serve's
    # mapping of HAProxy's own 503) until its route table has lost the app, then 404.
    deadline = time.monotonic() + 15
    while True:
        r = client.get("/healthz")
        assert "x-replica-id" not in r.headers and r.status_code in (404, 500), (r.status_code, r.headers)
        if r.status_code == 404 or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert r.status_code == 404
    serve.shutdown()
    ray.shutdown()
    assert not ray.is_initialized()
