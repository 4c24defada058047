# Ray Serve config of the service: the same application as `imos serve --ray` (service/deploy/ray_serve.py).
#
#   ray start --head --num-cpus 2                    # on the first machine (a worker: ray start --address HEAD:6379)
#   serve deploy service/deploy/serve.yaml           # or: serve run service/deploy/serve.yaml (blocks)
#
# Every replica must see the same IMOS_STORE_DIR (a shared volume across machines): the motion store
# and the merged /metrics live there. A replica takes 1 CPU; pending replicas wait for CPUs.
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
