# Ray Serve config of the service: the same application as `imos serve --ray` (service/deploy/ray_serve.py).
#
#   export RAY_SERVE_ENABLE_HA_PROXY=1 RAY_SERVE_THROUGHPUT_OPTIMIZED=1 RAY_worker_niceness=0   # on every machine:
#   ray start --head --num-cpus 2                    # the first (a worker: ray start --address HEAD:6379)
#   serve deploy service/deploy/serve.yaml           # or: serve run service/deploy/serve.yaml (blocks)
#
# Every replica must see the same IMOS_STORE_DIR (a shared volume across machines): the motion store
# and the merged /metrics live there. A replica takes 1 CPU; pending replicas wait for CPUs.
# The exports (read by `ray start`, not by this file) are what `imos serve --ray` gives a local Ray
# (service/deploy/ray_serve.py `ingress_env`): Serve's HAProxy ingress on port 8000 of every node
# instead of its Python proxy, and Ray's workers at nice 0 rather than 15.
proxy_location: EveryNode          # a proxy on every node, port 8000: any node answers any request
http_options:
  host: 0.0.0.0
  port: 8000
applications:
  - name: imos
    route_prefix: /
    import_path: service.deploy.ray_serve:build_app
    args:
      replicas: 2                  # or, instead: autoscale: "1:4"
    runtime_env:
      env_vars:
        IMOS_STORE_BACKEND: shared
        IMOS_STORE_DIR: /var/lib/imos/motions
