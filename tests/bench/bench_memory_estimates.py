#!/usr/bin/env python3
"""Sessions' memory against their estimates, and a batch match's memory peak
per body byte, measured as the RSS of a real deltamapd.

usage: bench_memory_estimates.py DELTAMAPD ROWS

Creates a 64-D map of ROWS random frames (PCA 32), opens 30 sessions at lag
3 and 30 at lag 20 (the dense filter up to 20,000 rows), each with one
100-frame batch, and prints the RSS growth per session beside the
session's memory_bytes; then a 20,000-frame batch match (SeqMatch, 10
candidates) as .npy and as JSON, with its peak RSS over the idle server per
body byte.
"""
# Sessions' memory against their estimates, and a batch match's peak per body byte.
import array, json, os, random, re, subprocess, sys, tempfile, threading, time, urllib.error, urllib.request
def npy(rows, dim, seed):
    r = random.Random(seed)
    hdr = "{'descr': '<f4', 'fortran_order': False, 'shape': (%d, %d), }" % (rows, dim)
    hdr += " " * (64 - (10 + len(hdr) + 1) % 64) + "\n"
    a = array.array('f', (r.gauss(0, 1) for _ in range(rows * dim)))
    return b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr.encode() + a.tobytes()
def req(port, method, path, body=b"", ct="application/json"):
    rq = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=body if body else None, method=method, headers={"Content-Type": ct})
    try:
        with urllib.request.urlopen(rq, timeout=600) as r: return r.status, r.read()
    except urllib.error.HTTPError as e: return e.code, e.read()
def rss(pid):
    for l in open(f"/proc/{pid}/status"):
        if l.startswith("VmRSS:"): return int(l.split()[1]) * 1024
binary = sys.argv[1]
d = tempfile.mkdtemp(prefix="deltamap-memcount-")
log = open(d + "/log", "w+")
p = subprocess.Popen([binary, "--data-dir", d + "/data", "--listen", "127.0.0.1:18123", "--work-memory", str(8 << 30)], stdout=log, stderr=subprocess.STDOUT)
port = 18123
for _ in range(100):
    time.sleep(0.1)
    try: req(port, "GET", "/livez"); break
    except Exception: pass
rows, dim = int(sys.argv[2]), 64
req(port, "PUT", "/v1/maps/m", json.dumps({"dim": dim, "pca_components": 32}).encode())
req(port, "PUT", "/v1/maps/m/traverses/ref", npy(rows + 3, dim, 1), "application/x-npy")
while b'"ready"' not in req(port, "GET", "/v1/maps/m")[1]: time.sleep(0.2)
q = npy(100, dim, 2)
for lag in [3, 20]:
    time.sleep(1); r0 = rss(p.pid); est = 0; n = 30
    for i in range(n):
        s, b = req(port, "POST", "/v1/maps/m/sessions", json.dumps({"lag": lag}).encode())
        o = json.loads(b); est = o["memory_bytes"]
        req(port, "POST", f"/v1/sessions/{o['session_id']}/frames?seq=0", q, "application/x-npy")
    time.sleep(1); r1 = rss(p.pid)
    print(json.dumps({"rows": rows, "lag": lag, "sessions": n, "measured_per_session_mb": round((r1 - r0) / n / 1e6, 2), "estimate_mb": round(est / 1e6, 2)}))
# batch match peak per body byte
for kind in ["npy", "json"]:
    frames = 20000
    if kind == "npy":
        body, ct = npy(frames, dim, 3), "application/x-npy"
    else:
        import random
        r = random.Random(4)
        body = json.dumps({"descriptors": [[round(r.gauss(0, 1), 6) for _ in range(dim)] for _ in range(frames)]}).encode(); ct = "application/json"
    time.sleep(1); base = rss(p.pid); peak = [base]; done = threading.Event()
    def watch():
        while not done.is_set():
            peak[0] = max(peak[0], rss(p.pid)); time.sleep(0.005)
    t = threading.Thread(target=watch); t.start()
    s, b = req(port, "POST", "/v1/maps/m/match?sequence=seqmatch", body, ct)
    done.set(); t.join()
    print(json.dumps({"body": kind, "status": s, "frames": frames, "body_bytes": len(body), "peak_over_base_mb": round((peak[0] - base) / 1e6, 1), "per_body_byte": round((peak[0] - base) / len(body), 1)}))
p.terminate(); p.wait()
