#!/usr/bin/env bash
# Throughput of 1 and of 2 Ray Serve replicas: `imos serve --ray --replicas N` (fresh shared store),
# then `imos loadtest` at concurrency 8 against it (every request a new seed: uncached). One JSON
# line per replica count (requests/s, latencies, errors, the loadtest client's own CPU per request),
# then one line of where the cores went during the load (service/deploy/proc_cpu.py: by process
# kind: replicas, proxy, controller, raylet, ...), then the machine's load (uptime). README
# "Scale out" has the figures. IMOS_RAY_INGRESS (haproxy | proxy) and other settings pass through.
#
#   bash service/deploy/bench_replicas.sh [SECONDS=30] [REPLICA_COUNTS="1 2"] [CONCURRENCY=8]
set -euo pipefail
cd "$(dirname "$0")/../.."
SECONDS_PER_LEVEL=${1:-30}
COUNTS=${2:-1 2}
CONCURRENCY=${3:-8}
PORT=${PORT:-8790}
PY=${PYTHON:-python3}
for n in $COUNTS; do
  store=$(mktemp -d)
  IMOS_STORE_DIR=$store imos serve --ray --replicas "$n" --port "$PORT" >"$store.log" 2>&1 &
  pid=$!
  for _ in $(seq 600); do  # the proxy answers once a replica is ready
    [ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$PORT/readyz")" = 200 ] && break
    kill -0 "$pid" 2>/dev/null || { tail -30 "$store.log"; exit 1; }
    sleep 1
  done
  for _ in $(seq 300); do  # and every replica has written its metrics: all are up
    [ "$(curl -s "http://127.0.0.1:$PORT/metrics" | grep -c '^imos_ready{.*} 1.0')" -ge "$n" ] && break
    sleep 1
  done
  $PY -m service.deploy.proc_cpu snapshot "$pid" >"$store.cpu0"
  t0=$(date +%s.%N)
  imos loadtest --url "http://127.0.0.1:$PORT" --pid "$pid" --concurrency "$CONCURRENCY" \
    --seconds "$SECONDS_PER_LEVEL" --warmup-requests 16 --seed0 $((5000000 + n * 100000)) >"$store.json"
  t1=$(date +%s.%N)
  $PY -m service.deploy.proc_cpu snapshot "$pid" >"$store.cpu1"
  $PY -c "import json, sys; d = json.load(open(sys.argv[1])); lv = d['levels'][0]; print(json.dumps({'replicas': $n, 'ingress': '${IMOS_RAY_INGRESS:-default}', **{k: lv.get(k) for k in ('concurrency', 'ok', 'requests_per_s', 'latency_ms', 'shed_503', 'other_5xx', 'other_status', 'transport_errors', 'machine_loadavg_1', 'server_cpu_cores_used', 'server_cpu_ms_per_ok_request', 'client_cpu_ms_per_request')}}))" "$store.json"
  $PY -m service.deploy.proc_cpu diff "$store.cpu0" "$store.cpu1" "$(echo "$t1 - $t0" | bc)"
  kill -TERM "$pid"; wait "$pid" || true
  rm -rf "$store" "$store.log" "$store.json" "$store.cpu0" "$store.cpu1"
done
uptime
