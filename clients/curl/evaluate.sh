#!/usr/bin/env bash
# A whole deltamap evaluation with curl (and coreutils) alone: create a map,
# upload the reference traverse, wait until it is built, stream the query
# through a vehicle session batch by batch (or send it to the batch match
# endpoint), and save every answer. Metrics come afterwards from the saved
# answers: `deltamap eval OUT/answers.jsonl --radius 1`.
#
#   clients/curl/evaluate.sh --reference summer.npy --query winter.npy --out results/ \
#       [--server http://127.0.0.1:8080] [--map eval] [--mode session|batch] [--batch 10] \
#       [--config '{"descriptor": "delta", "delta_length": 4, "pca_components": 0, "seqmatch_length": 10}'] \
#       [--session '{}'] [--key KEY] [--keep-map]
#
# The .npy files may be any dtype the server takes (uint8, float16/32/64).
# Session batches are cut from the query file with dd and sent as raw
# bytes with X-Shape and X-Dtype headers, so no numpy is needed anywhere. A
# session lost on the way (404, 502, 503, 504) is reopened and the stream goes
# on; the saved answers keep the query's numbering.
set -euo pipefail

server="${DELTAMAP_SERVER:-http://127.0.0.1:8080}"
map=eval mode=session batch=10 key="${DELTAMAP_API_KEY:-}" keep=0
config='{"descriptor": "delta", "delta_length": 4, "pca_components": 0, "seqmatch_length": 10}'
session='{}'
reference="" query="" out=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --server) server="$2"; shift 2 ;;
    --map) map="$2"; shift 2 ;;
    --reference) reference="$2"; shift 2 ;;
    --query) query="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --mode) mode="$2"; shift 2 ;;
    --batch) batch="$2"; shift 2 ;;
    --config) config="$2"; shift 2 ;;
    --session) session="$2"; shift 2 ;;
    --key) key="$2"; shift 2 ;;
    --keep-map) keep=1; shift ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "evaluate.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[[ -n "$reference" && -n "$query" && -n "$out" ]] || { echo "evaluate.sh: --reference, --query and --out are required" >&2; exit 2; }
[[ "$mode" == session || "$mode" == batch ]] || { echo "evaluate.sh: --mode is session or batch" >&2; exit 2; }
mkdir -p "$out"
auth=()
[[ -n "$key" ]] && auth=(-H "Authorization: Bearer $key")
log() { echo "evaluate.sh: $*" >&2; }

# call METHOD PATH [curl args...]: fails with the server's error message on a non-2xx answer.
call() {
  local method="$1" path="$2"; shift 2
  local body status
  body=$(curl -sS -X "$method" "${auth[@]}" -w '\n%{http_code}' "$@" "$server$path")
  status="${body##*$'\n'}"
  body="${body%$'\n'*}"
  if [[ "$status" != 2* ]]; then
    echo "evaluate.sh: $method $path: HTTP $status: $body" >&2
    return 1
  fi
  printf '%s' "$body"
}

# npy_info FILE -> "descr rows dim data_offset" (NumPy format 1.x, or 2.x/3.x)
npy_info() {
  local f="$1" major hlen off header
  [[ "$(head -c 6 "$f" | tail -c 5)" == NUMPY ]] || { echo "evaluate.sh: $f is not a .npy file" >&2; return 1; }
  major=$(od -An -tu1 -j6 -N1 "$f" | tr -d ' ')
  if [[ "$major" == 1 ]]; then
    hlen=$(od -An -tu2 -j8 -N2 --endian=little "$f" | tr -d ' '); off=$((10 + hlen))
  else
    hlen=$(od -An -tu4 -j8 -N4 --endian=little "$f" | tr -d ' '); off=$((12 + hlen))
  fi
  header=$(head -c "$off" "$f" | tail -c "$hlen")
  local descr shape rows dim
  descr=$(sed -n "s/.*'descr': *'\([^']*\)'.*/\1/p" <<<"$header")
  shape=$(sed -n "s/.*'shape': *(\([0-9]*\), *\([0-9]*\)).*/\1 \2/p" <<<"$header")
  read -r rows dim <<<"$shape"
  [[ -n "$descr" && -n "$rows" && -n "$dim" ]] || { echo "evaluate.sh: $f: cannot read a 2-D shape from the header" >&2; return 1; }
  grep -q "'fortran_order': *False" <<<"$header" || { echo "evaluate.sh: $f: fortran order is not supported" >&2; return 1; }
  echo "$descr $rows $dim $off"
}

read -r rdescr rrows rdim roff <<<"$(npy_info "$reference")"
read -r qdescr qrows qdim qoff <<<"$(npy_info "$query")"
[[ "$rdim" == "$qdim" ]] || { log "reference is ${rdim}-D, query ${qdim}-D"; exit 1; }
log "reference $reference: $rrows x $rdim ($rdescr); query $query: $qrows x $qdim ($qdescr)"

# 1. the map (any existing map of this name is replaced)
curl -sS -o /dev/null -X DELETE "${auth[@]}" "$server/v1/maps/$map" || true
cfg="{\"dim\": $rdim, ${config#\{}"
call PUT "/v1/maps/$map" -H 'Content-Type: application/json' -d "$cfg" >/dev/null
log "created map $map: $cfg"

# 2. the reference traverse, whole (the server sniffs .npy); 202, built in the background
call PUT "/v1/maps/$map/traverses/reference" -H 'Content-Type: application/x-npy' --data-binary "@$reference" >/dev/null

# 3. wait until it is built
t0=$(date +%s)
while :; do
  st=$(call GET "/v1/maps/$map")
  state=$(sed -n 's/.*"state":"\([a-z]*\)".*/\1/p' <<<"$st")
  [[ "$state" == ready ]] && break
  [[ "$state" == failed ]] && { log "map failed to build: $st"; exit 1; }
  sleep 0.5
done
log "map $map ready after $(( $(date +%s) - t0 )) s"

# 4. the query
if [[ "$mode" == batch ]]; then
  call POST "/v1/maps/$map/match?ranked=1" -H 'Content-Type: application/x-npy' --data-binary "@$query" >"$out/answers.json"
  log "batch answers in $out/answers.json"
  answers="$out/answers.json"
else
  open_session() {
    call POST "/v1/maps/$map/sessions" -H 'Content-Type: application/json' -d "$session" |
      sed -n 's/.*"session_id":"\([^"]*\)".*/\1/p'
  }
  sid=$(open_session)
  [[ -n "$sid" ]] || { log "no session id"; exit 1; }
  case "$qdescr" in *1) isz=1 ;; *2) isz=2 ;; *4) isz=4 ;; *8) isz=8 ;; *) log "unsupported dtype $qdescr"; exit 1 ;; esac
  row=$((qdim * isz))
  answers="$out/answers.jsonl"
  : >"$answers"
  # post_frames SEQ N SESSION_SEQ: posts the batch (its bytes in $out/.batch), the answer
  # into $out/.answer; prints the HTTP status.
  post_frames() {
    curl -sS "${auth[@]}" -o "$out/.answer" -w '%{http_code}' -H 'Content-Type: application/octet-stream' \
         -H "X-Shape: $2,$qdim" -H "X-Dtype: $qdescr" --data-binary "@$out/.batch" \
         "$server/v1/sessions/$sid/frames?seq=$3" || echo 000
  }
  # shift_answers BASE: adds BASE to every "seq" and every non-negative "centre"
  # of the JSON answer on stdin (a reopened session counts from 0 again).
  shift_answers() {
    awk -v base="$1" '{
      out = ""; s = $0
      while (match(s, /"(seq|centre)":-?[0-9]+/)) {
        tok = substr(s, RSTART, RLENGTH); p = index(tok, ":"); v = substr(tok, p + 1) + 0
        if (v >= 0) v += base
        out = out substr(s, 1, RSTART - 1) substr(tok, 1, p) v
        s = substr(s, RSTART + RLENGTH)
      }
      print out s
    }'
  }
  base=0 reopens=0
  t0=$(date +%s.%N)
  for ((seq = 0; seq < qrows; seq += batch)); do
    n=$(( qrows - seq < batch ? qrows - seq : batch ))
    # The batch's bytes, sliced from the file, as raw rows of the file's dtype.
    dd if="$query" iflag=skip_bytes,count_bytes skip=$((qoff + seq * row)) count=$((n * row)) bs=1M status=none \
      >"$out/.batch"
    status=$(post_frames "$seq" "$n" $((seq - base)))
    # A lost session (its node restarted, or is gone behind a proxy): reopen
    # it on the map and resend the batch there from seq 0 (docs/scaling.md).
    if [[ "$status" =~ ^(404|502|503|504)$ ]]; then
      old="$sid"
      sid=$(open_session)
      [[ -n "$sid" ]] || { log "session $old answered $status and no new session opened"; exit 1; }
      base=$seq reopens=$((reopens + 1))
      log "session $old answered $status; reopened as $sid on map $map, resending from frame $seq"
      status=$(post_frames "$seq" "$n" 0)
    fi
    [[ "$status" == 2* ]] || { log "POST /v1/sessions/$sid/frames: HTTP $status: $(cat "$out/.answer")"; exit 1; }
    if ((base > 0)); then shift_answers "$base" <"$out/.answer" >>"$answers"; else cat "$out/.answer" >>"$answers"; fi
    echo >>"$answers"
  done
  rm -f "$out/.batch" "$out/.answer"
  secs=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  call DELETE "/v1/sessions/$sid" >/dev/null
  log "streamed $qrows frames in batches of $batch through session $sid ($secs s, $reopens reopens); answers in $answers"
fi
[[ "$keep" == 1 ]] || call DELETE "/v1/maps/$map" >/dev/null
echo "$answers"
log "metrics: deltamap eval $answers --radius 1"
