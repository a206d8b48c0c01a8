#!/usr/bin/env bash
# clients/curl/evaluate.sh against a live deltamapd on a small synthetic map
# (run by ctest): session and batch modes, metrics by `deltamap eval`, and the
# session answers equal to those of `deltamap stream` on the same map.
#   curl_eval_test.sh DELTAMAPD DELTAMAP EVALUATE_SH
set -euo pipefail
server_bin="$1" cli="$2" script="$3"
command -v curl >/dev/null || { echo "curl is not installed"; exit 1; }
dir=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$dir"' EXIT
"$server_bin" --data-dir "$dir/data" --listen 127.0.0.1:0 >"$dir/server.log" 2>&1 &
pid=$!
port=""
for _ in $(seq 300); do
  port=$(sed -n 's/.*"listen":"127\.0\.0\.1:\([0-9]*\)","msg":"serving".*/\1/p' "$dir/server.log")
  [[ -n "$port" ]] && break
  sleep 0.05
done
[[ -n "$port" ]] || { cat "$dir/server.log"; echo "FAIL: server did not start"; exit 1; }
url="http://127.0.0.1:$port"
"$cli" synth --out-dir "$dir" --frames 800 --dim 32 >/dev/null
cfg='{"descriptor": "delta", "delta_length": 8, "pca_components": 0, "seqmatch_length": 10}'
pos=(--ref-positions "$dir/ref_positions.npy" --query-positions "$dir/query_positions.npy")

top1() {  # top1 from `deltamap eval --json`
  sed -n 's/.*"top1": \([0-9.]*\).*/\1/p' <<<"$1" | head -1
}

# Session mode, batches of 7.
answers=$("$script" --server "$url" --map m --reference "$dir/ref.npy" --query "$dir/query.npy" --out "$dir/s" \
          --batch 7 --config "$cfg" --keep-map)
[[ "$answers" == "$dir/s/answers.jsonl" ]] || { echo "FAIL: answers path '$answers'"; exit 1; }
lines=$(grep -c '"frames"' "$answers")
session=$("$cli" eval "$answers" --radius 10 "${pos[@]}" --json)
s1=$(top1 "$session")
echo "session: $lines batches, top-1 $s1"
awk -v a="$s1" 'BEGIN { exit !(a > 0.8) }' || { echo "FAIL: session top-1 $s1 <= 0.8 (measured 0.88)"; exit 1; }

# The same through the CLI's stream on the same map: identical answers.
"$cli" stream m "$dir/query.npy" --batch 7 --server "$url" --answers "$dir/cli.jsonl" --quiet 2>/dev/null
cli_eval=$("$cli" eval "$dir/cli.jsonl" --radius 10 "${pos[@]}" --json)
[[ "$cli_eval" == "$session" ]] || { echo "FAIL: curl and CLI sessions differ"; echo "$session"; echo "$cli_eval"; exit 1; }

# A session lost mid-stream (ended by another client, as a node restart
# would): the script reopens it, goes on, and keeps the query's numbering.
"$script" --server "$url" --map m --reference "$dir/ref.npy" --query "$dir/query.npy" --out "$dir/r" \
          --batch 7 --config "$cfg" --keep-map 2>"$dir/r.log" >/dev/null &
spid=$!
deleted=""
for _ in $(seq 600); do
  list=$(curl -s "$url/v1/sessions")
  sid=$(sed -n 's/.*"session_id":"\([^"]*\)".*/\1/p' <<<"$list")
  next=$(sed -n 's/.*"next_seq":\([0-9]*\).*/\1/p' <<<"$list")
  if [[ -n "$sid" && -n "$next" ]] && (( next >= 100 )); then
    curl -s -o /dev/null -X DELETE "$url/v1/sessions/$sid"; deleted=1; break
  fi
  sleep 0.02
done
wait "$spid" || { cat "$dir/r.log"; echo "FAIL: the stream did not survive its lost session"; exit 1; }
[[ -n "$deleted" ]] || { echo "FAIL: the session was never seen to delete"; exit 1; }
grep -q "answered 404; reopened as m~" "$dir/r.log" || { cat "$dir/r.log"; echo "FAIL: no reopen logged"; exit 1; }
/usr/bin/python3 - "$dir/r/answers.jsonl" <<'PY' || { echo "FAIL: answers after the reopen are not numbered 0..799"; exit 1; }
import json, sys
seqs = [f["seq"] for line in open(sys.argv[1]) if line.strip() for f in json.loads(line)["frames"] if not f.get("revised")]
centres = [f["centre"] for line in open(sys.argv[1]) if line.strip() for f in json.loads(line)["frames"]]
assert seqs == list(range(len(seqs))) and len(seqs) == 799, (len(seqs), seqs[:3])
assert max(centres) > 700, max(centres)
PY
echo "reopen: the stream went on after its session was deleted"

# Batch mode.
answers=$("$script" --server "$url" --map b --mode batch --reference "$dir/ref.npy" --query "$dir/query.npy" \
          --out "$dir/b" --config "$cfg")
b1=$(top1 "$("$cli" eval "$answers" --radius 10 "${pos[@]}" --json)")
echo "batch: top-1 $b1"
awk -v a="$b1" 'BEGIN { exit !(a > 0.8) }' || { echo "FAIL: batch top-1 $b1 <= 0.8"; exit 1; }
# The map was deleted (no --keep-map), the session map kept.
maps=$("$cli" maps --server "$url")
grep -q '^m	ready' <<<"$maps" || { echo "FAIL: map m missing: $maps"; exit 1; }
! grep -q '^b	' <<<"$maps" || { echo "FAIL: map b not deleted"; exit 1; }
# A bad input is reported with the server's message and a non-zero exit.
if "$script" --server "$url" --map m --reference "$dir/ref.npy" --query "$dir/ref_positions.npy" --out "$dir/x" \
     --config "$cfg" 2>"$dir/err"; then
  echo "FAIL: a 2-column query was accepted"; exit 1
fi
grep -q "reference is 32-D, query 2-D" "$dir/err" || { cat "$dir/err"; echo "FAIL: no clear error"; exit 1; }
echo PASS
