#!/usr/bin/env python3
"""A follower's memory while it takes a one-map change, measured as the RSS
of a real follower process.

usage: bench_follower_memory.py DELTAMAPD DELTAMAP MAPS ROWS [DIM]

A writer (--backup-dir, --backup-every 1) with MAPS maps of ROWS synthetic
frames each (DIM, default 128; the server's default PCA), a follower
(--follow, --follow-interval 0.5) that serves them; then one map gets a
second traverse of 2,000 frames. Prints the follower's resident memory idle
(median of 5 samples) and its peak while it takes the change (VmHWM after
clear_refs 5), and their ratio. Run it with two builds side by side (the
follower's strategy is the only difference the ratio shows).
"""

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

DELTAMAPD, CLI, MAPS, ROWS = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
DIM = int(sys.argv[5]) if len(sys.argv) > 5 else 128
RUN = tempfile.mkdtemp(prefix="deltamap-follower-mem-")


def get(port, path):
    with urllib.request.urlopen("http://127.0.0.1:%d%s" % (port, path), timeout=60) as r:
        return json.loads(r.read())


def start(name, port, *flags):
    log = open(os.path.join(RUN, name + ".log"), "w")
    # No disk reserve where the build has one (an older baseline has not).
    help_text = subprocess.run([DELTAMAPD, "--help"], capture_output=True, text=True).stdout
    reserve = ["--disk-reserve", "0"] if "--disk-reserve" in help_text else []
    p = subprocess.Popen([DELTAMAPD, "--data-dir", os.path.join(RUN, name), "--listen", "127.0.0.1:%d" % port]
                         + reserve + list(flags), stdout=log, stderr=subprocess.STDOUT)
    for _ in range(300):
        try:
            get(port, "/livez")
            return p
        except OSError:
            time.sleep(0.1)
    raise SystemExit(name + " did not start")


def status_kb(pid, field):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def wait(fn, what, timeout=1800):
    end = time.time() + timeout
    while time.time() < end:
        if fn():
            return
        time.sleep(0.1)
    raise SystemExit("timed out waiting for " + what)


def main():
    wport, fport = 18231, 18232
    data, extra = os.path.join(RUN, "data"), os.path.join(RUN, "extra")
    subprocess.run([CLI, "synth", "--out-dir", data, "--frames", str(ROWS), "--dim", str(DIM)], check=True,
                   stdout=subprocess.DEVNULL)
    subprocess.run([CLI, "synth", "--out-dir", extra, "--frames", "2000", "--dim", str(DIM), "--seed", "3"],
                   check=True, stdout=subprocess.DEVNULL)
    backups = os.path.join(RUN, "backups")
    writer = start("writer", wport, "--backup-dir", backups, "--backup-every", "1")
    procs = [writer]
    try:
        url = "http://127.0.0.1:%d" % wport
        for i in range(MAPS):
            subprocess.run([CLI, "upload", "m%d" % i, "ref", os.path.join(data, "ref.npy"), "--create", "--server", url],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        follower = start("follower", fport, "--follow", backups, "--follow-interval", "0.5")
        procs.append(follower)
        wait(lambda: len([m for m in get(fport, "/v1/maps")["maps"] if m["state"] == "ready"]) == MAPS,
             "the follower to serve every map")
        time.sleep(3)
        idle = statistics.median(status_kb(follower.pid, "VmRSS") for _ in range(5) if not time.sleep(0.2))
        with open("/proc/%d/clear_refs" % follower.pid, "w") as f:
            f.write("5")  # resets VmHWM to the current RSS
        subprocess.run([CLI, "upload", "m0", "second", os.path.join(extra, "ref.npy"), "--server", url], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        gen = get(wport, "/v1/maps/m0")["generation"]
        t0 = time.time()
        wait(lambda: get(fport, "/v1/maps/m0")["generation"] == gen, "the follower to take the change")
        took = time.time() - t0
        time.sleep(1)
        peak = status_kb(follower.pid, "VmHWM")
        print("follower of %d maps x %d frames (%d-D): idle RSS %.0f MB, peak while taking a one-map change %.0f MB "
              "(%.2fx), taken %.1f s after the commit" % (MAPS, ROWS, DIM, idle / 1024, peak / 1024, peak / idle, took))
    finally:
        for p in procs:
            p.terminate()
            p.wait(30)
        shutil.rmtree(RUN, ignore_errors=True)


if __name__ == "__main__":
    main()
