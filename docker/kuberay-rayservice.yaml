# The service on Kubernetes with KubeRay (the Ray operator; its CRDs: ray.io/v1 RayService).
#
#   kubectl apply -f docker/kuberay-rayservice.yaml
#   kubectl port-forward svc/imos-serve-svc 8000:8000        # KubeRay's Serve service of the RayService
#
# The image: docker/Dockerfile built with EXTRAS=ray (docker/build-local.sh --ray), pushed where the
# cluster pulls from. serveConfigV2 is service/deploy/serve.yaml's application. The motion store is
# a ReadWriteMany volume mounted on the head and every worker (service/api/shared_store.py).
# Every Ray container has Serve's HAProxy ingress on (the env below, read by `ray start`): HAProxy
# on port 8000 of each pod, straight onto an HTTP server in each replica, no Python proxy hop
# (service/deploy/ray_serve.py `ingress_env`; README "Scale out").
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: imos-motions
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: ray.io/v1
kind: RayService
metadata:
  name: imos
spec:
  serveConfigV2: |
    proxy_location: EveryNode
    http_options:
      host: 0.0.0.0
      port: 8000
    applications:
      - name: imos
        route_prefix: /
        import_path: service.deploy.ray_serve:build_app
        args:
          autoscale: "2:8"
        runtime_env:
          env_vars:
            IMOS_STORE_BACKEND: shared
            IMOS_STORE_DIR: /var/lib/imos/motions
  rayClusterConfig:
    rayVersion: "2.61.0"
    authOptions:
      mode: token                          # Ray 2.61 refuses to start a head without one; KubeRay makes the token
    enableInTreeAutoscaling: true          # Serve's autoscaler asks for pods as replicas go pending
    headGroupSpec:
      rayStartParams:
        num-cpus: "1"
        dashboard-host: "0.0.0.0"
      template:
        spec:
          securityContext: {runAsUser: 10001, fsGroup: 10001}
          containers:
            - name: ray-head
              image: imos-service:0.1.0-ray
              env: &ingress
                - {name: RAY_SERVE_ENABLE_HA_PROXY, value: "1"}
                - {name: RAY_SERVE_THROUGHPUT_OPTIMIZED, value: "1"}
                - {name: RAY_SERVE_HAPROXY_METRICS_ENABLED, value: "0"}
              resources:
                requests: {cpu: "1", memory: 2Gi}
                limits: {cpu: "1", memory: 2Gi}
              ports:
                - {containerPort: 6379, name: gcs}
                - {containerPort: 8265, name: dashboard}
                - {containerPort: 8000, name: serve}
              volumeMounts:
                - {name: motions, mountPath: /var/lib/imos/motions}
          volumes:
            - name: motions
              persistentVolumeClaim: {claimName: imos-motions}
    workerGroupSpecs:
      - groupName: replicas
        replicas: 1
        minReplicas: 1
        maxReplicas: 7
        rayStartParams:
          num-cpus: "1"                    # one Serve replica per pod (ray_actor_options num_cpus 1)
        template:
          spec:
            securityContext: {runAsUser: 10001, fsGroup: 10001}
            containers:
              - name: ray-worker
                image: imos-service:0.1.0-ray
                env: *ingress
                resources:
                  requests: {cpu: "1", memory: 2Gi}
                  limits: {cpu: "1", memory: 2Gi}
                volumeMounts:
                  - {name: motions, mountPath: /var/lib/imos/motions}
            volumes:
              - name: motions
                persistentVolumeClaim: {claimName: imos-motions}
