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
if [ "${1:-}" = "--ray" ]; then TAG=imos-service:0.1.0-ray; EXTRAS=ray; fi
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
size=$(podman image inspect --format '{{.Size}}' "$TAG")
say "built in ${build_s} s, image $(( size / 1000000 )) MB"

say "run $TAG on 127.0.0.1:$PORT"
name=imos-local-$$
if [ -n "$EXTRAS" ]; then  # the Ray image: a one-node Ray, serve.yaml's application, 1 replica
  export RAY_AUTH_TOKEN=${RAY_AUTH_TOKEN:-$(python3 -c 'import secrets; print(secrets.token_hex(32))')}
  cmd=(bash -c "ray start --head --num-cpus 1 --disable-usage-stats && sed 's/replicas: 2/replicas: 1/; s/port: 8000/port: $PORT/' /etc/imos/serve.yaml > /tmp/serve.yaml && exec serve run /tmp/serve.yaml")
else
  cmd=(imos serve --host 127.0.0.1 --port "$PORT")
fi
# podman run where it can start containers; else (no CAP_SYS_RESOURCE: the OCI runtime cannot set its
# rlimits) the same image run by buildah with chroot isolation: its root file system, user, env, command.
if why=$(podman run --rm --network host "$TAG" true 2>&1); then
  runner=podman
  podman run -d --name "$name" --network host --shm-size 1g -e IMOS_PORT="$PORT" -e RAY_USAGE_STATS_ENABLED=0 \
    ${RAY_AUTH_TOKEN:+-e RAY_AUTH_TOKEN} \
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
  setsid buildah run --isolation chroot --network host --env IMOS_PORT="$PORT" --env RAY_USAGE_STATS_ENABLED=0 \
    ${RAY_AUTH_TOKEN:+--env RAY_AUTH_TOKEN="$RAY_AUTH_TOKEN"} \
    "$name" -- "${cmd[@]}" >"$log" 2>&1 &  # its own process group: stopped as one
  pid=$!
  running() { kill -0 "$pid" 2>/dev/null; }
  in_ctr() { buildah run --isolation chroot --network host --env IMOS_PORT="$PORT" "$name" -- "$@"; }
  logs() { tail -30 "$log"; }
  cleanup() {  # Ray's daemons leave the process group: `ray stop` first
    if [ -n "$EXTRAS" ]; then in_ctr ray stop --force >/dev/null 2>&1 || true; fi
    kill -TERM -- "-$pid" 2>/dev/null || true; sleep 3; buildah rm "$name" >/dev/null 2>&1 || true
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
