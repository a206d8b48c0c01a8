#!/usr/bin/env bash
# The README's quick start, run as written: the server block (after its
# `bash deploy/setup.sh && `, which the test command has already run) in one
# process, the client block in a shell beside it, in a fresh directory
# whose build/ is this build. Only the port is changed (8080 -> a free one),
# so a server already on 8080 does not interfere. Bounded to 180 s.
#   quickstart_test.sh README.md BUILD_DIR
set -euo pipefail
readme=$(realpath "$1") build=$(realpath "$2")
block() {  # the first ```sh block after the marker line
  awk -v m="<!-- quickstart: $1 -->" '$0 == m {f = 1; next} f && /^```sh/ {b = 1; next} b && /^```/ {exit} b' "$readme"
}
server=$(block server) client=$(block client)
[[ "$server" == "bash deploy/setup.sh && "* ]] || { echo "FAIL: the server block no longer starts with setup.sh: $server"; exit 1; }
[[ -n "$client" ]] || { echo "FAIL: no client block in $readme"; exit 1; }
dir=$(mktemp -d)
pid=""
trap '[[ -n "$pid" ]] && kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$dir"' EXIT
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cd "$dir" && ln -s "$build" build
server=${server//8080/$port} client=${client//8080/$port}
bash -c "${server#bash deploy/setup.sh && }" >server.log 2>&1 &
pid=$!
out=$(timeout 180 bash -euo pipefail -c "$client" 2>client.err) || { cat client.err server.log; echo "FAIL: the client block failed"; exit 1; }
# The last answer on stdout is the session batch's (the curls print no newlines).
python3 - "$out" <<'PY' || exit 1
import json, sys
s = sys.argv[1]
frames = json.JSONDecoder().raw_decode(s[s.rindex('{"frames":['):])[0]["frames"]
first = [f for f in frames if not f.get("revised")]
warming = [f for f in first if f["status"] == "warming_up"]
matched = [f for f in first if f["status"] == "matched"]
revised = [f for f in frames if f.get("revised")]
print("quick start: %d answers (%d warming_up, %d matched), %d revisions" % (len(first), len(warming), len(matched), len(revised)))
assert [f["seq"] for f in first] == list(range(10)), "not one answer per posted frame"
assert (len(warming), len(matched)) == (3, 7), "README says 3 warming_up and 7 matched"
assert revised, "README says the filter revises earlier centres"
last = first[-1]
assert abs(last["match"]["frame"] - last["centre"]) <= 2, "the last frame is not matched to its place: %r" % last
PY
[[ -d data ]] || { echo "FAIL: the store is not in ./data"; exit 1; }
