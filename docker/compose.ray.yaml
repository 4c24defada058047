# The service on Ray Serve: a Ray head (Serve controller and proxy, one replica) and a Ray worker
# (one more replica), one image, one shared motion volume. Beside docker/compose.yaml (one process).
#
#   export RAY_AUTH_TOKEN=$(openssl rand -hex 32)                 (the cluster's token: Ray 2.61 wants one)
#   docker compose -f docker/compose.ray.yaml up --build          (then http://localhost:8000/readyz)
#   podman-compose -f docker/compose.ray.yaml up --build
#
# The head deploys service/deploy/serve.yaml (2 replicas, 1 CPU each): one lands on the head, one on
# the worker. Add workers with `--scale ray-worker=N` and raise `replicas:` (or use `autoscale:`).
x-imos: &imos
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      EXTRAS: ray
  image: imos-service:0.1.0-ray
  environment:
    IMOS_STORE_BACKEND: shared
    IMOS_STORE_DIR: /var/lib/imos/motions
    RAY_USAGE_STATS_ENABLED: "0"
    # Serve's HAProxy ingress (service/deploy/ray_serve.py `ingress_env`): HAProxy on :8000 straight
    # onto an HTTP server in each replica; read by `ray start`, so head and worker both have it.
    RAY_SERVE_ENABLE_HA_PROXY: "1"
    RAY_SERVE_THROUGHPUT_OPTIMIZED: "1"
    RAY_SERVE_HAPROXY_METRICS_ENABLED: "0"
    RAY_worker_niceness: "0"
    # A proxy whose process is slow to start (a busy machine) is killed after 5 s by default.
    RAY_SERVE_PROXY_READY_CHECK_TIMEOUT_S: "60"
    # Ray 2.61 starts no cluster without a token; head and worker share this one.
    RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:?export RAY_AUTH_TOKEN=$(openssl rand -hex 32) first}
  volumes:
    - motions:/var/lib/imos/motions   # every replica's store and metrics: the one volume
  shm_size: 1g                        # Ray's object store lives in /dev/shm
  restart: unless-stopped

services:
  ray-head:
    <<: *imos
    hostname: ray-head
    ports:
      - "8000:8000"
    # ray start returns once the head is up; serve run deploys and blocks (SIGTERM: replicas shut down).
    # The agent's ports given: Ray 2.61's raylet waits only 15 s for an agent that
    # picks its own and aborts (docker/build-local.sh met that on a busy 2-core VM).
    command: ["bash", "-c", "ray start --head --port 6379 --num-cpus 1 --dashboard-host 127.0.0.1 --disable-usage-stats --metrics-export-port 52368 --dashboard-agent-listen-port 52365 --dashboard-agent-grpc-port 52366 --runtime-env-agent-port 52367 && exec serve run /etc/imos/serve.yaml"]
    stop_grace_period: 30s
    healthcheck:                      # the image's: /readyz through the proxy (a ready replica answers)
      start_period: 120s

  ray-worker:
    <<: *imos
    depends_on: [ray-head]
    command: ["ray", "start", "--address", "ray-head:6379", "--num-cpus", "1", "--block", "--disable-usage-stats",
              "--metrics-export-port", "52368", "--dashboard-agent-listen-port", "52365",
              "--dashboard-agent-grpc-port", "52366", "--runtime-env-agent-port", "52367"]
    healthcheck:                      # no replica may be here yet: the node is healthy when Ray sees it
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      start_period: 60s

volumes:
  motions: {}
