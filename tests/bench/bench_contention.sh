#!/usr/bin/env bash
# The dense kernels on a shared machine: wall time of the offline Nordland
# match (delta L=4 + SeqMatch 10, median of RUNS) and ingest throughput of
# bench_store (N frames of 4096-D, one run each), quiet and with one CPU hog
# (a busy loop) beside them, for the blocked GEMM (the default) and, as the
# baseline in the same run, Eigen's even split (DELTAMAP_GEMM_SPLIT=even).
# Usage: tests/bench/bench_contention.sh NORDLAND_NPY_DIR [RUNS] [N] [SCRATCH_DIR]
set -euo pipefail
N_DIR="${1:?usage: bench_contention.sh NORDLAND_NPY_DIR [RUNS] [N] [SCRATCH_DIR]}"
RUNS="${2:-5}" N="${3:-200000}" SCRATCH="${4:-/tmp}"
HERE="$(cd "$(dirname "$0")" && pwd)"
B="${DELTAMAP_BIN:-$HERE/../../build/clients/deltamap}"
S="${DELTAMAP_BENCH_STORE:-$HERE/../../build/tests/bench/bench_store}"
TMP="$(mktemp -d "$SCRATCH/deltamap_contention.XXXX")"
hog=""
trap '[[ -n "$hog" ]] && kill "$hog" 2>/dev/null; rm -rf "$TMP"' EXIT

match() {  # env -> median wall seconds
  for _ in $(seq "$RUNS"); do
    env $1 /usr/bin/time -f "%e" -o "$TMP/one" "$B" match "$N_DIR/summer_pixels_u8.npy" "$N_DIR/winter_pixels_u8.npy" \
      -L 4 --seqmatch 10 --out "$TMP/m.csv" >/dev/null 2>&1
    cat "$TMP/one"
  done | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'
}
ingest() {  # env -> frames/s
  rm -rf "$TMP/store"
  env $1 "$S" ingest --dir "$TMP/store" --n "$N" 2>&1 | awk '/ingest throughput/ {print $3}'
}
row() {  # label
  printf "| %s | %s | %s | %s | %s |\n" "$1" "$(match X=1)" "$(match DELTAMAP_GEMM_SPLIT=even)" \
    "$(ingest X=1)" "$(ingest DELTAMAP_GEMM_SPLIT=even)"
}
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); match: median of $RUNS; ingest: $N frames"
echo
echo "| machine | match s, blocks | match s, even split | ingest frames/s, blocks | ingest frames/s, even split |"
echo "|---|---|---|---|---|"
row "quiet"
( while :; do :; done ) & hog=$!
row "one CPU hog"
