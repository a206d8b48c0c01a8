#!/usr/bin/env python3
"""Backups and followers, measured (docs/performance.md, "Scale-out").

1. A large map's store (--store, e.g. the 1M-frame map of bench_store
   ingest): the writer's first backup and a second one with nothing changed
   (time, size, bytes added) against the store's size; then, --runs times, a
   new follower from process start to /readyz 200 (restore + open, the
   index loaded, never rebuilt) and its resident memory.
2. Commit to follower: a writer with --backup-every 5 and a follower with
   --follow-interval 5, on a new map of --frames frames of --dim dimensions
   (the server's defaults otherwise: PCA to 128, the filter); for the first
   commit and a second traverse's, the seconds from the writer serving the
   new generation to the follower serving it.

    scaleout_bench.py DELTAMAPD DELTAMAP --store DIR [--runs 3] [--frames 100000] [--dim 512]
"""

import argparse
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testing"))
from loopback_http import http  # noqa: E402


def jget(url):
    s, b = http("GET", url, timeout=600)
    return json.loads(b) if s == 200 else {}


def du(path):
    n = 0
    for root, _, files in os.walk(path):
        for f in files:
            try:
                n += os.path.getsize(os.path.join(root, f))
            except OSError:
                pass
    return n


def rss_mb(pid):
    with open("/proc/%d/status" % pid) as f:
        return int(re.search(r"VmRSS:\s+(\d+)", f.read()).group(1)) / 1024


class Server:
    def __init__(self, binary, run, name, *flags):
        self.log = os.path.join(run, name + ".log")
        self.t0 = time.time()
        with open(self.log, "wb") as out:
            self.p = subprocess.Popen([binary, "--listen", "127.0.0.1:0", "--node-id", name] + list(flags),
                                      stdout=out, stderr=subprocess.STDOUT)
        self.url = None
        for _ in range(6000):
            m = re.search(r'"listen":"(127\.0\.0\.1:\d+)","msg":"serving"', open(self.log).read())
            if m:
                self.url = "http://" + m.group(1)
                break
            time.sleep(0.01)
        assert self.url, open(self.log).read()

    def until(self, fn, timeout=600, every=0.05):
        end = time.time() + timeout
        while time.time() < end:
            if fn():
                return time.time()
            time.sleep(every)
        raise SystemExit("timed out; log %s" % self.log)

    def stop(self):
        self.p.send_signal(signal.SIGTERM)
        self.p.wait(60)


def large_map(a, run):
    print("== backup and follower of the store in %s (%.0f MB on disk)" % (a.store, du(a.store) / 1e6))
    bk = os.path.join(run, "backups")
    w = Server(a.deltamapd, run, "writer", "--data-dir", a.store, "--backup-dir", bk)
    w.until(lambda: http("GET", w.url + "/readyz")[0] == 200)
    store_bytes = du(a.store)
    for label in ("first backup", "nothing changed"):
        t = time.time()
        s, b = http("POST", w.url + "/v1/admin/backups")
        m = json.loads(b)
        assert s == 201, b
        print("%-16s %.2f s wall (%.2f s in the server), size %.0f MB, added %.1f MB; store %.0f MB; maps %s"
              % (label, time.time() - t, m["seconds"], m["size"] / 1e6, m["bytes_added"] / 1e6, store_bytes / 1e6,
                 [(x["name"], x["frames"], x["generation"]) for x in m["maps"]]))
    w.stop()
    times, rss = [], []
    for i in range(a.runs):
        d = os.path.join(run, "follower%d" % i)
        f = Server(a.deltamapd, run, "follower%d" % i, "--data-dir", d, "--follow", bk, "--follow-interval", "1")
        t = f.until(lambda: http("GET", f.url + "/readyz")[0] == 200) - f.t0
        times.append(t)
        rss.append(rss_mb(f.p.pid))
        rebuilt = "index_rebuilt" in open(f.log).read()
        print("follower %d: start to ready %.2f s, RSS %.0f MB, copy %.0f MB, index rebuilt: %s"
              % (i, t, rss[-1], du(d) / 1e6, rebuilt))
        f.stop()
        shutil.rmtree(d)
    print("follower start to ready: median %.2f s of %d (min %.2f, max %.2f); RSS median %.0f MB"
          % (statistics.median(times), a.runs, min(times), max(times), statistics.median(rss)))


def commit_lag(a, run):
    print("== commit to follower: %d x %d frames, --backup-every 5, --follow-interval 5" % (a.frames, a.dim))
    data = os.path.join(run, "synth")
    subprocess.run([a.deltamap, "synth", "--out-dir", data, "--frames", str(a.frames), "--dim", str(a.dim)],
                   check=True, stdout=subprocess.DEVNULL)
    bk = os.path.join(run, "backups2")
    w = Server(a.deltamapd, run, "writer2", "--data-dir", os.path.join(run, "w2"), "--backup-dir", bk,
               "--backup-every", "5")
    f = Server(a.deltamapd, run, "follower2", "--data-dir", os.path.join(run, "f2"), "--follow", bk,
               "--follow-interval", "5")
    http("PUT", w.url + "/v1/maps/m", json.dumps({"dim": a.dim}).encode())
    for gen, (trav, npy) in enumerate((("ref", "ref.npy"), ("query", "query.npy")), start=1):
        with open(os.path.join(data, npy), "rb") as fh:
            body = fh.read()
        t0 = time.time()
        s, b = http("PUT", "%s/v1/maps/m/traverses/%s" % (w.url, trav), body, {"Content-Type": "application/x-npy"})
        assert s == 202, b
        served = w.until(lambda: jget(w.url + "/v1/maps/m").get("generation") == gen
                         and jget(w.url + "/v1/maps/m").get("state") == "ready")
        followed = f.until(lambda: jget(f.url + "/v1/maps/m").get("generation") == gen)
        st = jget(f.url + "/v1/admin/backups")["follower"]
        print("generation %d (%s): upload + build %.1f s; writer serving to follower serving %.1f s "
              "(the follower's restore + open %.2f s)" % (gen, trav, served - t0, followed - served,
                                                          st["last_restore_seconds"]))
    f.stop()
    w.stop()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("deltamapd")
    p.add_argument("deltamap")
    p.add_argument("--store", required=True)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--frames", type=int, default=100000)
    p.add_argument("--dim", type=int, default=512)
    a = p.parse_args()
    run = tempfile.mkdtemp(prefix="deltamap_scaleout_", dir=os.path.dirname(os.path.abspath(a.store)))
    try:
        large_map(a, run)
        commit_lag(a, run)
    finally:
        shutil.rmtree(run, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
