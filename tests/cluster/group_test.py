#!/usr/bin/env python3
"""A replica group on etcd, on loopback (docs/scaling.md, "Replica groups").

Three real deltamapd with the same arguments (--group g1 --etcd ...
--backup-dir <shared>), a real etcd, Debian's HAProxy with
deploy/haproxy/haproxy.cfg and groups.cfg, and placement_watcher.py
pointing writer_g1 at the elected writer. It checks that:

- exactly one writer is elected and every member agrees on it and its term;
- an upload through a follower follows the 409 to the writer and, with
  --min-replicas 1, returns once a follower serves it;
- kill -9 of the writer while six vehicles stream through HAProxy: a new
  writer with a larger term within 3 x the lease TTL, every replicated map
  at its generation with byte-identical match answers, and every vehicle's
  stream answered frame for frame (reopened where its node died);
- kill -9 of the writer during an upload: the CLI's upload resumes on the
  new writer and completes, replicated;
- the killed member back on an empty disk joins as a follower and restores,
  and the group keeps every map;
- a writer whose etcd lease is revoked (a partition) stops taking writes,
  and another member takes over;
- a commit acknowledged and building when its writer dies is built by the
  next writer, with no client sending it again.

    group_test.py DELTAMAPD DELTAMAP REPO [--transfer shared|http] [--sanitizer] [--measure]

--measure prints the failover times and the follower's memory.
Bounded: 240 s (measured about 45 s); 420 s with --sanitizer.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

DELTAMAPD, CLI, REPO = sys.argv[1], sys.argv[2], sys.argv[3]
MEASURE = "--measure" in sys.argv
# --transfer http: each member keeps its own backup directory and followers
# copy the writer's over HTTP (--backup-transfer http); default: one shared.
HTTP = "--transfer" in sys.argv and sys.argv[sys.argv.index("--transfer") + 1] == "http"
# --sanitizer: the binaries are a sanitizer build, several times slower:
# smaller uploads and builds (still long enough to kill one mid-way).
SANITIZER = "--sanitizer" in sys.argv
BIG_FRAMES, SLOW_FRAMES, STREAM_FRAMES = (10000, 120000, 300) if SANITIZER else (40000, 200000, 600)
sys.path.insert(0, os.path.join(REPO, "clients", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402
from harness import RUN, Node, Proc, check, etcdctl, free_port, http, jget, start_etcd, wait_until  # noqa: E402
from deltamap_client import Client, NpyFile  # noqa: E402

harness.DELTAMAPD[0] = DELTAMAPD
TTL = 2


def group_view(node):
    s, j = jget(node.url + "/v1/admin/group")
    return j if s == 200 else {}


def elected(nodes, above=0):
    """The writer node once every given member agrees on one writer of a term > above."""
    views = [group_view(n) for n in nodes]
    writers = [n for n, v in zip(nodes, views) if v.get("role") == "writer"]
    if len(writers) != 1 or any(v.get("writer") != writers[0].name for v in views):
        return None
    if len({v.get("term") for v in views}) != 1 or views[0]["term"] <= above:
        return None
    return writers[0]


def match_body(node, m, query):
    """The batch match answer of the query's first 300 frames (a sanitizer
    build takes seconds per request: few frames, and a long timeout)."""
    body, headers = query.frames().raw(0, 300)
    s, b = http("POST", "%s/v1/maps/%s/match" % (node.url, m), body, headers, timeout=120)
    return b if s == 200 else None


def cli_upload(m, traverse, npy, url, *extra):
    return subprocess.Popen([CLI, "upload", m, traverse, npy, "--server", url, "--create", "--pca", "16",
                             "--chunk-frames", "500", "--min-replicas", "1"] + list(extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


class Vehicle(threading.Thread):
    """Streams the query through HAProxy in 10-frame batches until stopped."""

    def __init__(self, proxy, m, query, frames):
        super().__init__(daemon=True)
        self.client, self.m, self.query, self.frames = Client(proxy), m, query, frames
        self.answers, self.error, self.session = [], None, None

    def run(self):
        try:
            self.session = self.client.open_session(self.m)
            for off in range(0, self.frames, 10):
                self.answers += self.session.post(self.query.slice(off % (len(self.query) - 10), 10))
                time.sleep(0.02)
        except BaseException as e:  # noqa: BLE001 - reported by the check
            self.error = e

    def seqs(self):
        return [f["seq"] for f in self.answers if not f.get("revised")]


def start_proxy(nodes, endpoint):
    sock, bind, placement = os.path.join(RUN, "haproxy.sock"), free_port(), os.path.join(RUN, "placement.map")
    open(placement, "w").close()
    env = dict(os.environ, DELTAMAP_PROXY_BIND="127.0.0.1:%d" % bind, DELTAMAP_HAPROXY_SOCKET=sock,
               DELTAMAP_PLACEMENT=placement, **{"DELTAMAP_G1_%d" % i: n.addr for i, n in enumerate(nodes)})
    Proc("haproxy", ["haproxy", "-db", "-f", os.path.join(REPO, "deploy/haproxy/haproxy.cfg"),
                     "-f", os.path.join(REPO, "deploy/haproxy/groups.cfg")], env=env)
    proxy = "http://127.0.0.1:%d" % bind
    wait_until(lambda: os.path.exists(sock) and http("GET", proxy + "/livez")[0] == 200, "haproxy")
    Proc("watcher", [sys.executable, os.path.join(REPO, "deploy/haproxy/placement_watcher.py"), "--etcd",
                     "http://" + endpoint, "--socket", sock, "--map-file", placement])
    return proxy


def writer_lease(endpoint):
    out = etcdctl(endpoint, "get", "/deltamap/groups/g1/writer", "-w", "json", capture=True)
    return "%x" % json.loads(out)["kvs"][0]["lease"]


def rss_peak_mb(node):
    with open("/proc/%d/status" % node.proc.p.pid) as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def body():
    data = os.path.join(RUN, "data")
    subprocess.run([CLI, "synth", "--out-dir", data, "--frames", "1500", "--dim", "32"], check=True,
                   stdout=subprocess.DEVNULL)
    big = os.path.join(RUN, "big")
    subprocess.run([CLI, "synth", "--out-dir", big, "--frames", str(BIG_FRAMES), "--dim", "32", "--seed", "9"], check=True,
                   stdout=subprocess.DEVNULL)
    ref, query_npy = os.path.join(data, "ref.npy"), os.path.join(data, "query.npy")
    query = NpyFile(query_npy)
    endpoint = start_etcd()
    flags = ["--group", "g1", "--etcd", "http://" + endpoint, "--lease-ttl", str(TTL), "--backup-every", "0.2",
             "--disk-reserve", "0"]

    def backup_dir(i):
        return os.path.join(RUN, "g1-%d" % i, "backups") if HTTP else os.path.join(RUN, "backups")
    transfer = ["--backup-transfer", "http"] if HTTP else []
    nodes = [Node("g1-%d" % i, *(flags + transfer + ["--backup-dir", backup_dir(i)])) for i in range(3)]
    writer = wait_until(lambda: elected(nodes), "one writer", timeout=3 * TTL + 5)
    term = group_view(writer)["term"]
    check(True, "one writer elected (%s, term %d); all three members agree (backups %s)"
          % (writer.name, term, "copied over HTTP" if HTTP else "in one shared directory"))
    proxy = start_proxy(nodes, endpoint)
    etcdctl(endpoint, "put", "/deltamap/placement/a", "g1")
    etcdctl(endpoint, "put", "/deltamap/placement/b", "g1")
    etcdctl(endpoint, "put", "/deltamap/placement/c", "g1")

    follower = next(n for n in nodes if n is not writer)
    up = cli_upload("a", "ref", ref, follower.url)
    out, err = up.communicate(timeout=60)
    res = json.loads(out) if up.returncode == 0 else {}
    check(up.returncode == 0 and res.get("replicas", 0) >= 1,
          "an upload sent to a follower followed its 409 to the writer and returned replicated: %s"
          % (out.decode().strip() + err.decode()[-1500:]))
    s, b = http("PUT", follower.url + "/v1/maps/x", b'{"dim": 32}')
    check(s == 409 and json.loads(b)["error"]["writer"] == writer.name,
          "a write on a follower is a 409 naming the writer (%s)" % json.loads(b)["error"].get("writer_address"))
    wait_until(lambda: all(jget(n.url + "/v1/maps/a")[1].get("generation") == res["generation"] for n in nodes),
               "every member to serve a")
    baseline = match_body(writer, "a", query)
    check(baseline is not None and all(match_body(n, "a", query) == baseline for n in nodes),
          "every member answers a batch match on a byte for byte alike (%d bytes)" % len(baseline))

    # kill -9 the writer while six vehicles stream through HAProxy.
    vehicles = [Vehicle(proxy, "a", query, STREAM_FRAMES) for _ in range(6)]
    for v in vehicles:
        v.start()
    wait_until(lambda: all(len(v.answers) >= 50 for v in vehicles), "the vehicles to stream")
    writer.proc.stop(signal.SIGKILL)
    t_kill = time.time()
    alive = [n for n in nodes if n is not writer]
    second = wait_until(lambda: elected(alive, term), "a new writer", timeout=3 * TTL + 5, every=0.02)
    failover = time.time() - t_kill
    term2 = group_view(second)["term"]
    check(failover <= 3 * TTL and term2 > term, "kill -9 of the writer: %s elected with term %d > %d in %.2f s "
          "(lease TTL %d s; at most 3 x TTL)" % (second.name, term2, term, failover, TTL))
    for v in vehicles:
        v.join(60)
    check(all(v.error is None and v.seqs() == list(range(STREAM_FRAMES)) for v in vehicles),
          "six vehicles streamed on through it: %d frames answered once each, numbered 0..%d (%d reopened)"
          % (STREAM_FRAMES, STREAM_FRAMES - 1, sum(v.session.reopens for v in vehicles if v.session)))
    check(all(jget(n.url + "/v1/maps/a")[1].get("generation") == res["generation"] for n in alive)
          and all(match_body(n, "a", query) == baseline for n in alive),
          "the replicated map is served at its generation by both survivors, answering byte for byte as before")

    # The killed member comes back on an empty disk: a follower, restored.
    shutil.rmtree(writer.data)
    writer.start()
    wait_until(lambda: group_view(writer).get("role") == "follower" and group_view(writer).get("maps") ==
               {"a": res["generation"]}, "the rejoin")
    check(group_view(writer)["writer"] == second.name and group_view(second)["role"] == "writer",
          "the killed member rejoined on an empty disk as a follower, restored map a; %s is still the writer"
          % second.name)

    # kill -9 the (new) writer during an upload through HAProxy.
    up = cli_upload("b", "ref", os.path.join(big, "ref.npy"), proxy, "--failover-seconds", "60")
    wait_until(lambda: any(s["contiguous_frames"] >= BIG_FRAMES // 8
                           for s in jget(second.url + "/v1/maps/b")[1].get("staging", [])),
               "the upload to be under way", timeout=30, every=0.02)
    second.proc.stop(signal.SIGKILL)
    t_kill = time.time()
    third = wait_until(lambda: elected([n for n in nodes if n is not second], term2), "a third writer",
                       timeout=3 * TTL + 5, every=0.02)
    failover2 = time.time() - t_kill
    out, err = up.communicate(timeout=120)
    res_b = json.loads(out) if up.returncode == 0 else {}
    check(up.returncode == 0 and res_b.get("resumptions", 0) >= 1 and res_b.get("replicas", 0) >= 1
          and res_b.get("state") == "ready",
          "kill -9 of the writer during an upload: %s took over in %.2f s and the upload resumed there and "
          "completed (%s)" % (third.name, failover2, out.decode().strip() + err.decode()[-1500:]))

    # The second killed member back on an empty disk too; the group keeps every map.
    shutil.rmtree(second.data)
    second.start()
    want = {"a": res["generation"], "b": jget(third.url + "/v1/maps/b")[1]["generation"]}
    wait_until(lambda: all(group_view(n).get("maps") == want for n in nodes), "every member to hold every map")
    check(all(group_view(n).get("writer") == third.name for n in nodes) and group_view(second)["role"] == "follower",
          "the second killed member rejoined on an empty disk as a follower of %s; all three serve every map at "
          "its generation %s" % (third.name, want))
    check(wait_until(lambda: jget(third.url + "/v1/maps/b")[1].get("replicas") == 2, "2 replicas", timeout=5),
          "the writer counts both followers into map b's replicas")

    if MEASURE:
        before = rss_peak_mb(writer)
        up = cli_upload("c", "ref", ref, proxy)
        up.communicate(timeout=60)
        wait_until(lambda: group_view(writer).get("maps", {}).get("c"), "the follower to take c")
        print("MEASURE follower peak RSS %.1f MB before, %.1f MB after a one-map change" % (before, rss_peak_mb(writer)))

    # A partition: the writer's lease is revoked; it must stop taking writes.
    term3 = group_view(third)["term"]
    etcdctl(endpoint, "lease", "revoke", writer_lease(endpoint))
    t_rev = time.time()
    wait_until(lambda: http("PUT", third.url + "/v1/maps/late", b'{"dim": 32}')[0] == 409, "the writes to stop",
               timeout=TTL, every=0.02)
    stopped = time.time() - t_rev
    fourth = wait_until(lambda: elected(nodes, term3), "a writer after the revoke", timeout=3 * TTL + 5, every=0.05)
    check(stopped < TTL, "a writer whose etcd lease was revoked stopped taking writes %.2f s later; %s was elected "
          "with term %d" % (stopped, fourth.name, group_view(fourth)["term"]))
    # A commit acknowledged and building when its writer dies: the next
    # writer builds it, with no client left to send it again.
    slow = os.path.join(RUN, "slow")
    subprocess.run([CLI, "synth", "--out-dir", slow, "--frames", str(SLOW_FRAMES), "--dim", "64", "--seed", "11"],
                   check=True, stdout=subprocess.DEVNULL)
    builder = fourth
    up = subprocess.run([CLI, "upload", "d", "ref", os.path.join(slow, "ref.npy"), "--server", builder.url, "--create",
                         "--chunk-frames", "5000", "--no-wait"], capture_output=True)
    check(up.returncode == 0, "a %d-frame commit acknowledged on %s (--no-wait)" % (SLOW_FRAMES, builder.name))

    def pending_listed():
        backups = jget(builder.url + "/v1/admin/backups")[1].get("backups", [])
        return backups[-1]["id"] if backups and any(p["map"] == "d" for p in backups[-1].get("pending", [])) else 0
    listed = wait_until(pending_listed, "a backup to list the building commit", timeout=30, every=0.05)
    # Replicated: the other members serve that backup (with --transfer http
    # they copied it, pending frames included).
    wait_until(lambda: all(group_view(n).get("serving_backup", 0) >= listed for n in nodes if n is not builder),
               "the followers to take it", timeout=30, every=0.05)
    check(jget(builder.url + "/v1/maps/d")[1].get("state") == "building", "killed while it builds")
    builder.proc.stop(signal.SIGKILL)
    others = [n for n in nodes if n is not builder]
    term4 = max(group_view(n).get("term", 0) for n in others)
    fifth = wait_until(lambda: elected(others, term4 - 1), "a writer after the builder's death", timeout=3 * TTL + 5,
                       every=0.05)
    t_res = time.time()
    done = wait_until(lambda: [j for j in [jget(fifth.url + "/v1/maps/d")[1]] if j.get("state") == "ready"
                               and [t["name"] for t in j.get("traverses", [])] == ["ref"]], "the resumed build",
                      timeout=120, every=0.2)[0]
    want = SLOW_FRAMES - done["config"]["delta_length"] + 1  # one delta descriptor per centre frame
    check(done["frames"] == want, "the next writer %s resumed and published the build (%d descriptors of %d "
          "frames) %.1f s after its election, with no client resending it" % (fifth.name, done["frames"], SLOW_FRAMES,
                                                                               time.time() - t_res))

    if MEASURE:
        print("MEASURE failover during streaming %.2f s, during an upload %.2f s, writes stopped %.2f s after a "
              "revoke (TTL %d s)" % (failover, failover2, stopped, TTL))


def main():
    return harness.run_main(body, 420 if SANITIZER else 240)


if __name__ == "__main__":
    sys.exit(main())
