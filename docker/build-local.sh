#!/usr/bin/env bash
# Build and run the image with podman, without Docker Hub or any image registry:
#   1. a base image made here from Debian packages (mmdebstrap bookworm: python3.11 + venv, imported
#      with `podman import`), once;
#   2. docker/Dockerfile on that base, with the pinned CPU torch wheel from the local wheel folder
#      pip already uses (WHEELS, default /opt/wheels: bind-mounted into the build, not copied);
#   3. the container started: time to /readyz 200, one motion, the image's HEALTHCHECK.
#
#   bash docker/build-local.sh            # the service image (imos-service:0.1.0)
#   bash docker/build-local.sh --ray      # the Ray Serve image (EXTRAS=ray, imos-service:0.1.0-ray)
#   bash docker/build-local.sh --ray --run-only   # step 3 only, on the image built before
#
# Needs root (or rootless podman), podman, mmdebstrap (apt-get install podman mmdebstrap) and PyPI
# for the other wheels. Not run in CI: the build takes several minutes. Prints what it measured.
set -euo pipefail
cd "$(dirname "$0")/.."

BASE=${BASE:-localhost/imos-base:bookworm}
WHEELS=${WHEELS:-/opt/wheels}
# The CA bundle pip trusts here (a TLS-intercepting proxy's CA is in it), handed to pip in the build.
CA_BUNDLE=${CA_BUNDLE-$(pip config get global.cert 2>/dev/null || echo /etc/ssl/certs/ca-certificates.crt)}
PORT=${PORT:-8765}
TAG=imos-service:0.1.0
EXTRAS=
RUN_ONLY=
for arg in "$@"; do
  case $arg in
    --ray) TAG=imos-service:0.1.0-ray; EXTRAS=ray ;;
    --run-only) RUN_ONLY=1 ;;
    *) echo "unknown argument $arg (expected --ray, --run-only)" >&2; exit 2 ;;
  esac
done
NICE="nice -n 10"

say() { printf '== %s\n' "$*"; }

if ! podman image exists "$BASE"; then
  say "base image $BASE from Debian bookworm (mmdebstrap)"
  tarball=$(mktemp --suffix=.tar)
  $NICE mmdebstrap --quiet --variant=minbase --include=python3,python3-venv,ca-certificates \
    bookworm "$tarball" http://deb.debian.org/debian
  podman import --change 'CMD ["/bin/bash"]' "$tarball" "$BASE" >/dev/null
  rm -f "$tarball"
fi
ls "$WHEELS"/torch-2.13.0*.whl >/dev/null || { echo "no torch 2.13.0 wheel in $WHEELS" >&2; exit 1; }

if [ -n "$RUN_ONLY" ]; then
  podman image exists "$TAG" || { echo "no image $TAG: build it first (without --run-only)" >&2; exit 1; }
  build_s=-
else
say "build $TAG (base $BASE, torch from $WHEELS)"
start=$(date +%s)
# --network host: pip in the build reaches PyPI as this machine does (no bridge network needed).
# --format docker: OCI images drop HEALTHCHECK. --isolation chroot (ISOLATION): RUN steps without an OCI
# runtime, which needs to set rlimits that a sandbox without CAP_SYS_RESOURCE refuses.
$NICE podman build --isolation "${ISOLATION:-chroot}" --format docker --network host -f docker/Dockerfile -t "$TAG" \
  --build-arg BASE_IMAGE="$BASE" --build-arg TORCH_FIND_LINKS=/wheels --build-arg EXTRAS="$EXTRAS" \
  --build-context wheels="$WHEELS" \
  ${CA_BUNDLE:+--build-arg BUILD_CA_BUNDLE=/certs/$(basename "$CA_BUNDLE") --build-context certs="$(dirname "$CA_BUNDLE")"} .
build_s=$(( $(date +%s) - start ))
fi
size=$(podman image inspect --format '{{.Size}}' "$TAG")
say "built in ${build_s} s, image $(( size / 1000000 )) MB"

say "run $TAG on 127.0.0.1:$PORT"
name=imos-local-$$
if [ -n "$EXTRAS" ]; then  # the Ray image: a one-node Ray, serve.yaml's application, 1 replica
  export RAY_AUTH_TOKEN=${RAY_AUTH_TOKEN:-$(python3 -c 'import secrets; print(secrets.token_hex(32))')}
  # What a busy 2-core VM needs (each of these stopped it here before): the dashboard agent's ports
  # given, since Ray 2.61's raylet waits only 15 s (fixed) for an agent that picks its own, and
  # aborts; Ray's workers at nice 0, not 15, and 60 s for the Serve proxy's readiness (5 s: the
  # controller killed a proxy whose process had not started yet); serve run on this container's Ray
  # (with the host's network it also sees every other Ray on the machine). Serve's HAProxy ingress
  # as in service/deploy/serve.yaml, with at most 256 connections: HAProxy wants 2 descriptors and
  # more for each, and a container here may not raise its limit (1024) as HAProxy would for 4096.
  ray_env=(RAY_worker_niceness=0 RAY_SERVE_PROXY_READY_CHECK_TIMEOUT_S=60 RAY_SERVE_ENABLE_HA_PROXY=1 RAY_SERVE_HAPROXY_MAXCONN=256
           RAY_SERVE_THROUGHPUT_OPTIMIZED=1 RAY_SERVE_HAPROXY_METRICS_ENABLED=0 RAY_ADDRESS=127.0.0.1:6390)
  agent_ports="--metrics-export-port 52368 --dashboard-agent-listen-port 52365 --dashboard-agent-grpc-port 52366 --runtime-env-agent-port 52367"
  cmd=(bash -c "ray start --head --node-ip-address 127.0.0.1 --port 6390 --num-cpus 1 --disable-usage-stats $agent_ports && sed 's/replicas: 2/replicas: 1/; s/port: 8000/port: $PORT/' /etc/imos/serve.yaml > /tmp/serve.yaml && exec serve run /tmp/serve.yaml")
else
  ray_env=()
  cmd=(imos serve --host 127.0.0.1 --port "$PORT")
fi
# podman run where it can start containers; else (no CAP_SYS_RESOURCE: the OCI runtime cannot set its
# rlimits) the same image run by buildah with chroot isolation: its root file system, user, env, command.
if why=$(podman run --rm --network host "$TAG" true 2>&1); then
  runner=podman
  podman run -d --name "$name" --network host --shm-size 1g -e IMOS_PORT="$PORT" -e RAY_USAGE_STATS_ENABLED=0 \
    ${RAY_AUTH_TOKEN:+-e RAY_AUTH_TOKEN} ${ray_env[@]/#/-e } \
    "$TAG" "${cmd[@]}" >/dev/null
  running() { [ "$(podman inspect --format '{{.State.Running}}' "$name")" = true ]; }
  in_ctr() { podman exec "$name" "$@"; }
  logs() { podman logs "$name" 2>&1 | tail -30; }
  cleanup() { podman rm -f "$name" >/dev/null 2>&1 || true; }
else
  runner="buildah run --isolation chroot"
  say "podman run cannot start a container here (${why##*: }); running the image with $runner"
  buildah from --name "$name" "$TAG" >/dev/null
  log=$(mktemp)
  # BUILD_LOCAL_RUN (not in this script's environment): what marks this container's processes for cleanup
  setsid buildah run --isolation chroot --network host --env IMOS_PORT="$PORT" --env RAY_USAGE_STATS_ENABLED=0 \
    --env BUILD_LOCAL_RUN="$name" \
    ${RAY_AUTH_TOKEN:+--env RAY_AUTH_TOKEN="$RAY_AUTH_TOKEN"} ${ray_env[@]/#/--env } \
    "$name" -- "${cmd[@]}" >"$log" 2>&1 &  # its own process group: stopped as one
  pid=$!
  running() { kill -0 "$pid" 2>/dev/null; }
  in_ctr() { buildah run --isolation chroot --network host --env IMOS_PORT="$PORT" "$name" -- "$@"; }
  logs() { tail -30 "$log"; }
  cleanup() {  # Ray's daemons leave the process group, and `ray stop` would stop every Ray on the
    # machine (it finds them by name): end the processes that carry this run's BUILD_LOCAL_RUN.
    kill -TERM -- "-$pid" 2>/dev/null || true
    sleep 3
    for p in $(grep -lsaF "BUILD_LOCAL_RUN=$name" /proc/[0-9]*/environ | cut -d/ -f3); do
      kill -KILL "$p" 2>/dev/null || true
    done
    buildah rm "$name" >/dev/null 2>&1 || true
  }
fi
trap cleanup EXIT
start=$(date +%s.%N)
until curl -sf "http://127.0.0.1:$PORT/readyz" >/dev/null; do
  if ! running; then logs; echo "the container stopped" >&2; exit 1; fi
  if (( $(date +%s) - ${start%.*} > 600 )); then echo "not ready within 600 s" >&2; logs; exit 1; fi
  sleep 0.2
done
ready_s=$(echo "$(date +%s.%N) - $start" | bc)
say "ready (/readyz 200) $(printf '%.1f' "$ready_s") s after start"
curl -sf "http://127.0.0.1:$PORT/readyz"; echo
out=$(mktemp --suffix=.glb)
code=$(curl -s -o "$out" -w '%{http_code}' -X POST "http://127.0.0.1:$PORT/v1/motions" \
  -H 'content-type: application/json' -H 'accept: model/gltf-binary' \
  -d '{"intent": "drink", "object": "mug", "seed": 1, "keyframes": 10}')
say "POST /v1/motions: HTTP $code, $(stat -c %s "$out") bytes of glb"
rm -f "$out"
[ "$code" = 200 ]
# The image's own HEALTHCHECK command, run in the container (podman healthcheck run needs podman's runtime).
mapfile -t check < <(podman image inspect --format '{{json .Config.Healthcheck.Test}}' "$TAG" |
                     python3 -c 'import json, sys; print(*json.load(sys.stdin)[1:], sep="\n")')
in_ctr "${check[@]}" && say "HEALTHCHECK (${check[0]} ...): healthy" || { say "HEALTHCHECK: unhealthy"; exit 1; }
say "ok ($runner): $TAG build ${build_s} s, size $(( size / 1000000 )) MB, ready $(printf '%.1f' "$ready_s") s"
