#!/usr/bin/env bash
# The bundled example: a synthetic route driven twice (the second time under a
# changed "condition" and at varying speed), matched raw, with deltas, and with
# deltas + SeqMatch, then evaluated against the known positions.
# Usage: clients/examples/synthetic.sh [OUT_DIR]   (default: out/example)
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN="${DELTAMAP_BIN:-build/clients/deltamap}"
OUT="${1:-out/example}"
mkdir -p "$OUT"

"$BIN" synth --out-dir "$OUT" --frames 2000 --dim 64
for run in "raw:--op raw" "delta:--op delta -L 8" "delta_seqmatch:--op delta -L 8 --seqmatch 10"; do
  name="${run%%:*}"; args="${run#*:}"
  # shellcheck disable=SC2086
  "$BIN" match "$OUT/ref.npy" "$OUT/query.npy" $args --out "$OUT/$name.csv"
  echo "== $name ($args), radius in metres (reference frames are 5 m apart)"
  "$BIN" eval "$OUT/$name.csv" --radius 10,25,50 --ref-positions "$OUT/ref_positions.npy" \
    --query-positions "$OUT/query_positions.npy" --pr-csv "$OUT/$name.pr.csv" --pr-svg "$OUT/$name.pr.svg"
done
echo "matches, PR curves (.pr.csv, .pr.svg) written to $OUT/"
