#!/usr/bin/env bash
# Nordland summer (reference) vs winter (query), 3576 x 2048 uint8 pixels each.
# For each setting: top-1 within 1 frame, and wall time / peak RSS of the
# whole `deltamap match` process (median of RUNS runs, /usr/bin/time).
# Baselines in the same run: the portable (no AVX) GEMM kernel, and the
# published pipeline re-implemented in numpy (nordland_numpy_baseline.py),
# when python3 with numpy is available.
# Usage: tests/bench/bench_nordland.sh NORDLAND_NPY_DIR [RUNS]
set -euo pipefail
N="${1:?usage: bench_nordland.sh NORDLAND_NPY_DIR [RUNS]}"
RUNS="${2:-5}"
HERE="$(cd "$(dirname "$0")" && pwd)"
B="${DELTAMAP_BIN:-$HERE/../../build/clients/deltamap}"
REF="$N/summer_pixels_u8.npy"
QRY="$N/winter_pixels_u8.npy"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT

median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

run() {  # label, env, args...
  local label="$1" envs="$2"; shift 2
  : > "$TMP/t"
  for _ in $(seq "$RUNS"); do
    env $envs /usr/bin/time -f "%e %M" -o "$TMP/one" "$B" match "$REF" "$QRY" "$@" --out "$TMP/m.csv"
    cat "$TMP/one" >> "$TMP/t"
  done
  local top1 wall rss
  top1=$("$B" eval "$TMP/m.csv" --radius 1 | awk 'NR==3 {print $2}')
  wall=$(awk '{print $1}' "$TMP/t" | median)
  rss=$(awk '{print $2/1024}' "$TMP/t" | median)
  printf "| %s | %s | %s | %.0f |\n" "$label" "$top1" "$wall" "$rss"
}

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $RUNS runs each"
echo
echo "| setting | top-1 (r=1) | wall s (median) | peak RSS MB (median) |"
echo "|---|---|---|---|"
C="--reference-compat --index exact"
run "raw" "" $C --op raw
run "delta L=2" "" $C --op delta -L 2
run "delta L=4" "" $C --op delta -L 4
run "delta L=16" "" $C --op delta -L 16
run "delta L=16, portable GEMM (baseline)" "DELTAMAP_GEMM_KERNEL=portable" $C --op delta -L 16
run "delta L=16, AVX2 GEMM" "DELTAMAP_GEMM_KERNEL=avx2" $C --op delta -L 16
run "delta L=4 + SeqMatch 10" "" $C --op delta -L 4 --seqmatch 10
run "delta L=4 + SeqMatch 20" "" $C --op delta -L 4 --seqmatch 20
run "delta L=4, default mode" "" --index exact --op delta -L 4
run "delta L=4 + SeqMatch 10, default mode" "" --index exact --op delta -L 4 --seqmatch 10
run "delta L=4 + SeqMatch 10, causal, default mode" "" --index exact --op delta -L 4 --seqmatch 10 --causal
run "delta L=4 + SeqMatch 10, FLANN candidates" "" --reference-compat --index flann --op delta -L 4 --seqmatch 10

PY="${PYTHON:-python3}"
if "$PY" -c "import numpy" 2>/dev/null; then
  : > "$TMP/p"
  for _ in $(seq "$RUNS"); do "$PY" "$HERE/nordland_numpy_baseline.py" "$REF" "$QRY" 16 >> "$TMP/p"; done
  printf "| delta L=16, numpy re-implementation of the published code (baseline) | %s | %s | %.0f |\n" \
    "$(awk 'NR==1{print $1}' "$TMP/p")" "$(awk '{print $2}' "$TMP/p" | median)" "$(awk '{print $3}' "$TMP/p" | median)"
fi
