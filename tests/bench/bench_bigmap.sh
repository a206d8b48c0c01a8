#!/usr/bin/env bash
# A big map on one node, end to end: ingest N frames of DIM-D with the
# server's defaults (bench_store ingest: phases, index build, recall against
# exact), open it RUNS times (open to ready, resident memory), then RUNS load
# runs of 64 vehicles at 5,000 frames/s with the filter, each on a fresh
# deltamapd (time to /readyz, steady p99, server CPU per frame, RSS), and the
# kidnap study of session-recall with the default budget and with the
# index's full one. docs/performance.md, "Ten million frames on one node",
# ran it as: tests/bench/bench_bigmap.sh /data/s10m 10000000 512 5
# (about 12 minutes of ingest and build, then about 1 minute per run).
# Usage: tests/bench/bench_bigmap.sh STORE_DIR [N] [DIM] [RUNS] [PORT]
#   STORE_DIR must not exist (it is created) unless KEEP_STORE=1 reuses it.
set -euo pipefail
DIR="${1:?usage: bench_bigmap.sh STORE_DIR [N] [DIM] [RUNS] [PORT]}"
N="${2:-10000000}" DIM="${3:-512}" RUNS="${4:-5}" PORT="${5:-18083}"
HERE="$(cd "$(dirname "$0")" && pwd)"
BUILD="${DELTAMAP_BUILD:-$HERE/../../build}"
S="$BUILD/tests/bench/bench_store" L="$BUILD/tests/bench/bench_load" D="$BUILD/server/deltamapd"
server=""
trap '[[ -n "$server" ]] && kill "$server" 2>/dev/null; true' EXIT

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem:/ {print $2}') GB"
if [[ "${KEEP_STORE:-0}" != 1 ]]; then
  [[ -e "$DIR" ]] && { echo "$DIR exists; remove it or set KEEP_STORE=1" >&2; exit 2; }
  echo "== ingest $N x $DIM"
  "$S" ingest --dir "$DIR" --n "$N" --dim "$DIM"
fi
echo "== open, $RUNS runs"
for _ in $(seq "$RUNS"); do "$S" open --dir "$DIR" | grep -E "open to ready|resident"; done
echo "== load, $RUNS runs, a fresh server each"
for i in $(seq "$RUNS"); do
  t0=$(date +%s.%N)
  "$D" --data-dir "$DIR" --listen "127.0.0.1:$PORT" --workers 2 >"$DIR.server.log" 2>&1 &
  server=$!
  until curl -sf "127.0.0.1:$PORT/readyz" >/dev/null; do
    kill -0 "$server" 2>/dev/null || { echo "deltamapd exited; see $DIR.server.log" >&2; exit 1; }
    sleep 0.2
  done
  echo "run $i: ready after $(echo "$(date +%s.%N) - $t0" | bc) s"
  "$L" --port "$PORT" --map bench --sessions 64 --batch 10 --dim "$DIM" --seconds 20 --rate 5000 \
    --server-pid "$server" --session-json '{"sequence":"filter"}' 2>&1 | grep -E "throughput|after 2 s|matches|RSS|CPU"
  kill "$server"
  wait "$server" 2>/dev/null || true
  server=""
done
echo "== kidnap study (session-recall): default budget, then the index's full budget"
for checks in 0 4096; do
  echo "search_checks $checks:"
  "$S" session-recall --dir "$DIR" --vehicles 8 --frames 500 --sequence filter --search-checks "$checks" |
    grep -E "matches|relocalised|stream time"
done
