#!/usr/bin/env python3
"""deltamap on loopback behind the engines operators run (docs/scaling.md).

Stage 1, a ring: three real deltamapd behind Debian's nginx with
deploy/nginx/deltamap-ring.conf. Each map lands on one node only; a session
streamed through the proxy answers exactly as one streamed directly; a
killed node costs its own maps only (502), the others serve on.

Stage 2, a replica group: a writer (--backup-every) and a follower
(--follow) behind Debian's HAProxy with deploy/haproxy/haproxy.cfg and
groups.cfg, the placement in a real etcd applied by
deploy/haproxy/placement_watcher.py. A map placed in etcd and uploaded
through the proxy reaches the follower from a backup and is served there;
a drained node gets no new sessions while its open ones go on; a killed
node's vehicle (the Python client) reopens on the other replica and goes on.

Everything runs in a temporary directory on high loopback ports; every
process is stopped by PID on exit, failure or signal; every wait has a
deadline.

    cluster_test.py DELTAMAPD DELTAMAP REPO [--measure N]

--measure N also times N 10-frame batches through each proxy and directly
(the figures of docs/performance.md, "Scale-out").
"""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import time

DELTAMAPD, CLI, REPO = sys.argv[1], sys.argv[2], sys.argv[3]
MEASURE = int(sys.argv[sys.argv.index("--measure") + 1]) if "--measure" in sys.argv else 0
sys.path.insert(0, os.path.join(REPO, "clients", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402
from harness import RUN, Node, Proc, check, etcdctl, free_port, http, jget, start_etcd  # noqa: E402
from deltamap_client import Client, DeltamapError, NpyFile  # noqa: E402

harness.DELTAMAPD[0] = DELTAMAPD


def wait_until(fn, what, timeout=20.0, every=0.05):
    return harness.wait_until(fn, what, timeout, every, (OSError, ValueError, KeyError, DeltamapError))


def stream(client, m, frames, count=None, batch=10):
    """Frames [0, count) of an NpyFile streamed through a new session; its answers."""
    count = len(frames) if count is None else count
    s = client.open_session(m)
    out = []
    for off in range(0, count, batch):
        out += s.post(frames.slice(off, min(batch, count - off)))
    s.close()
    return out


def overhead(direct_url, proxy_url, m, frames, n):
    """Median seconds of n 10-frame session batches posted directly and
    through the proxy, interleaved (one of each in turn, so both see the same
    machine), on sessions opened on the same node."""
    sessions = []
    for url in (direct_url, proxy_url):
        c = Client(url)
        sessions.append((c, c.open_session(m, reopen=False)))
    times = ([], [])
    for i in range(n):
        off = (i * 10) % (len(frames) - 10)
        for k, (c, s) in enumerate(sessions):
            t = time.perf_counter()
            c.post_frames(s, i * 10, frames.slice(off, 10))
            times[k].append(time.perf_counter() - t)
    for c, s in sessions:
        s.close()
        c.close()
    return statistics.median(times[0]), statistics.median(times[1])


def make_data():
    subprocess.run([CLI, "synth", "--out-dir", os.path.join(RUN, "data"), "--frames", "600", "--dim", "32"],
                   check=True, stdout=subprocess.DEVNULL)
    return os.path.join(RUN, "data", "ref.npy"), NpyFile(os.path.join(RUN, "data", "query.npy"))


def upload(url, m, ref, headers=None):
    h = dict(headers or {})
    s, b = http("PUT", "%s/v1/maps/%s" % (url, m), b'{"dim": 32, "delta_length": 8, "pca_components": 16}', h)
    assert s in (200, 201), (s, b)
    with open(ref, "rb") as f:
        s, b = http("PUT", "%s/v1/maps/%s/traverses/ref" % (url, m), f.read(), dict(h, **{"Content-Type": "application/x-npy"}))
    assert s == 202, (s, b)
    wait_until(lambda: jget("%s/v1/maps/%s" % (url, m))[1].get("state") == "ready", m + " to build")


def ring_stage(ref, query):
    nodes = [Node("r%d" % i) for i in range(3)]
    conf = os.path.join(RUN, "nginx")
    os.makedirs(conf)
    port = free_port()
    with open(os.path.join(conf, "deltamap-ring-servers.conf"), "w") as f:
        for n in nodes:
            f.write("server %s max_fails=0;\n" % n.addr)
    with open(os.path.join(conf, "deltamap-ring-listen.conf"), "w") as f:
        f.write("listen 127.0.0.1:%d;\n" % port)
    with open(os.path.join(conf, "nginx.conf"), "w") as f:
        f.write("daemon off;\npid %s/nginx.pid;\nerror_log %s/error.log;\nevents { worker_connections 256; }\n"
                "http {\n  access_log off;\n" % (conf, conf))
        for t in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"):
            f.write("  %s_temp_path %s/%s;\n" % (t, conf, t))
        f.write("  include %s/deploy/nginx/deltamap-ring.conf;\n}\n" % REPO)
    nginx = Proc("nginx", ["nginx", "-c", os.path.join(conf, "nginx.conf"), "-p", conf, "-e", conf + "/error.log"])
    proxy = "http://127.0.0.1:%d" % port
    wait_until(lambda: http("GET", proxy + "/livez")[0] == 200, "nginx to proxy")

    names = ["route%d" % i for i in range(6)]
    for m in names:
        upload(proxy, m, ref)
    owners = {}
    for m in names:
        holders = [n for n in nodes if n.has(m)]
        check(len(holders) == 1, "map %s is on exactly one node (%s)" % (m, ",".join(h.name for h in holders)))
        owners[m] = holders[0]
    # The ring's points come from the nodes' addresses, whose ports are random:
    # six maps can all land on one node (it happened once in a few hundred
    # runs). Then more maps, up to 18, until a second node holds one.
    extra = 6
    while len(set(o.name for o in owners.values())) < 2 and extra < 18:
        m = "route%d" % extra
        upload(proxy, m, ref)
        holders = [n for n in nodes if n.has(m)]
        if len(holders) != 1:
            check(False, "map %s is on exactly one node (%s)" % (m, ",".join(h.name for h in holders)))
        owners[m] = holders[0]
        names.append(m)
        extra += 1
    check(len(set(o.name for o in owners.values())) >= 2, "the ring spreads %d maps over %d nodes"
          % (len(owners), len(set(o.name for o in owners.values()))))

    via = stream(Client(proxy), "route0", query)
    direct = stream(Client(owners["route0"].url), "route0", query)
    check(via == direct and len(via) >= len(query), "a session through nginx answers exactly as one streamed directly "
          "(%d answers)" % len(via))
    sess = Client(proxy).open_session("route0")
    s, _ = http("GET", proxy + "/v1/sessions/" + sess.id.replace("~", "%7E"))
    check(s == 200, "a percent-encoded session id (%7E) routes to its map's node")

    if MEASURE:
        d, p = overhead(owners["route0"].url, proxy, "route0", query, MEASURE)
        print("MEASURE nginx: direct %.3f ms, through nginx %.3f ms, overhead %.3f ms per 10-frame batch (median of %d)"
              % (d * 1e3, p * 1e3, (p - d) * 1e3, MEASURE), flush=True)

    dead = owners["route0"]
    dead.proc.stop(signal.SIGKILL)
    s, _ = http("GET", proxy + "/v1/maps/route0")
    check(s == 502, "a killed node's map answers 502 through the pinned ring (got %d)" % s)
    alive = [m for m in names if owners[m] is not dead]
    check(all(jget(proxy + "/v1/maps/" + m)[1].get("state") == "ready" for m in alive),
          "the other nodes' %d maps still serve" % len(alive))
    other = alive[0]
    check(len(stream(Client(proxy), other, query, 50)) >= 50, "a session on %s still streams" % other)
    nginx.stop()
    for n in nodes:
        n.proc.stop()


def group_stage(ref, query):
    backups = os.path.join(RUN, "backups")
    writer = Node("g1-0", "--backup-dir", backups, "--backup-every", "1")
    follower = Node("g1-1", "--follow", backups, "--follow-interval", "1")
    endpoint = start_etcd()
    placement, sock, bind = os.path.join(RUN, "placement.map"), os.path.join(RUN, "haproxy.sock"), free_port()
    open(placement, "w").close()
    env = dict(os.environ, DELTAMAP_PROXY_BIND="127.0.0.1:%d" % bind, DELTAMAP_HAPROXY_SOCKET=sock,
               DELTAMAP_PLACEMENT=placement, DELTAMAP_G1_0=writer.addr, DELTAMAP_G1_1=follower.addr,
               DELTAMAP_G1_2="127.0.0.1:%d" % free_port())  # a third node that is down
    haproxy = Proc("haproxy", ["haproxy", "-db", "-f", os.path.join(REPO, "deploy/haproxy/haproxy.cfg"),
                               "-f", os.path.join(REPO, "deploy/haproxy/groups.cfg")], env=env)
    proxy = "http://127.0.0.1:%d" % bind
    wait_until(lambda: os.path.exists(sock) and http("GET", proxy + "/livez")[0] == 200, "haproxy")
    etcdctl(endpoint, "put", "/deltamap/placement/early", "g1")  # before the watcher: its first sync applies it
    Proc("watcher", [sys.executable, os.path.join(REPO, "deploy/haproxy/placement_watcher.py"), "--etcd",
                     "http://" + endpoint, "--socket", sock, "--map-file", placement])
    wait_until(lambda: b"not placed" not in http("GET", proxy + "/v1/maps/early")[1], "the first sync")
    check(wait_until(lambda: open(placement).read() == "early g1\n", "the map file", timeout=5),
          "the watcher's first sync placed a map put before it started, "
          "and wrote the map file")
    etcdctl(endpoint, "del", "/deltamap/placement/early")
    wait_until(lambda: b"not placed" in http("GET", proxy + "/v1/maps/early")[1], "the deletion to reach HAProxy")
    check(wait_until(lambda: open(placement).read() == "", "the map file", timeout=5),
          "an etcd delete unplaced the map, in HAProxy and in the file")

    s, b = http("GET", proxy + "/v1/maps/route")
    check(s == 404 and b"not placed" in b, "an unplaced map is a 404 from the proxy naming the etcd key")
    t = time.time()
    etcdctl(endpoint, "put", "/deltamap/placement/route", "g1")
    wait_until(lambda: b"not placed" not in http("GET", proxy + "/v1/maps/route")[1], "the placement to reach HAProxy")
    check(True, "an etcd put reached HAProxy's routing in %.0f ms" % ((time.time() - t) * 1e3))
    etcdctl(endpoint, "put", "/deltamap/placement/elsewhere", "nogroup")

    t = time.time()
    upload(proxy, "route", ref)
    committed = time.time()
    check(writer.has("route") and not follower.has("route"), "the upload through HAProxy went to the writer")
    wait_until(lambda: jget(follower.url + "/v1/maps/route")[1].get("state") == "ready", "the follower to serve route")
    check(True, "the follower serves the new map %.1f s after its commit (backup every 1 s, follow every 1 s)"
          % (time.time() - committed))
    gen = jget(follower.url + "/v1/maps/route")[1]["generation"]
    check(gen == jget(writer.url + "/v1/maps/route")[1]["generation"], "follower and writer serve generation %d" % gen)
    s, b = http("PUT", follower.url + "/v1/maps/route/traverses/x", b"")
    check(s == 409 and b"read-only follower" in b, "the follower refuses writes, naming why")
    s, b = http("GET", proxy + "/v1/maps/elsewhere")
    check(s == 404 and b"not placed" in b, "a placement on a group HAProxy lacks is ignored by the watcher")

    c = Client(proxy)
    # Once HAProxy's check sees the follower ready (rise 2 x 250 ms), opens
    # go to both replicas.
    nodes_seen = set()
    wait_until(lambda: nodes_seen.add(c.open_session("route").id.split("~")[1]) or len(nodes_seen) == 2,
               "opens on both replicas", timeout=10)
    check(nodes_seen == {"g1-0", "g1-1"}, "opens through HAProxy go to both replicas (leastconn): %s" % sorted(nodes_seen))
    on_writer = wait_until(lambda: [s for s in [c.open_session("route")] if s.id.split("~")[1] == "g1-0"],
                           "a session on the writer")[0]
    on_writer.post(query.slice(0, 20))
    status, _ = http("PUT", proxy + "/v1/admin/drain", b"", {"X-Deltamap-Node": "g1-0"})
    check(status == 201, "the writer is drained through the proxy (X-Deltamap-Node)")
    wait_until(lambda: all(c.open_session("route").id.split("~")[1] == "g1-1" for _ in range(3)), "drain to be seen")
    opened = [c.open_session("route").id.split("~")[1] for _ in range(10)]
    check(opened == ["g1-1"] * 10, "a drained node gets no new sessions: 10 of 10 opens on the follower")
    more = on_writer.post(query.slice(20, 20))
    check(max(f["seq"] for f in more) == 39 and on_writer.reopens == 0, "the drained node's open session goes on")
    http("DELETE", proxy + "/v1/admin/drain", None, {"X-Deltamap-Node": "g1-0"})

    vehicle = wait_until(lambda: [s for s in [c.open_session("route")] if s.id.split("~")[1] == "g1-1"],
                         "a session on the follower")[0]
    got = vehicle.post(query.slice(0, 100))
    follower.proc.stop(signal.SIGKILL)
    rest = []
    for off in range(100, 300, 10):
        rest += vehicle.post(query.slice(off, 10))
    check(vehicle.reopens == 1 and vehicle.id.split("~")[1] == "g1-0",
          "a killed node's vehicle reopened on the other replica (%s)" % vehicle.id)
    seqs = [f["seq"] for f in got + rest if not f.get("revised")]
    check(seqs == list(range(300)), "and went on: 300 frames answered once each, numbered 0..299")
    # After the reopen the vehicle's session is a new one from frame 100 on:
    # the same answers as a session opened directly on that node with frames
    # 100..299, numbered from 100.
    fresh = Client(writer.url).open_session("route", reopen=False)
    want = []
    for off in range(100, 300, 10):
        want += fresh.post(query.slice(off, 10))
    shifted = [dict(f, seq=f["seq"] + 100, centre=f["centre"] + 100 if f["centre"] >= 0 else -1) for f in want]
    check(rest == shifted, "its answers after the reopen equal a direct session's from frame 100 (%d answers)"
          % len(rest))
    if MEASURE:
        d, p = overhead(writer.url, proxy, "route", query, MEASURE)
        print("MEASURE haproxy: direct %.3f ms, through HAProxy %.3f ms, overhead %.3f ms per 10-frame batch "
              "(median of %d)" % (d * 1e3, p * 1e3, (p - d) * 1e3, MEASURE), flush=True)
    haproxy.stop()


def main():
    def body():
        ref, query = make_data()
        ring_stage(ref, query)
        group_stage(ref, query)
    return harness.run_main(body, 240)


if __name__ == "__main__":
    sys.exit(main())
