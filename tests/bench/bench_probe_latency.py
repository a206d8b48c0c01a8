#!/usr/bin/env python3
"""/livez latency while 8 clients send the heaviest allowed batch matches.

usage: bench_probe_latency.py DELTAMAPD [--clients 8] [--seconds 30] [-- extra deltamapd flags]

Starts DELTAMAPD on 127.0.0.1:0 (its defaults unless flags follow `--`),
creates map m (16-D, PCA 8, 3,000 random reference frames) and, once it is
ready, runs CLIENTS threads that each send, again and again, a 150-frame
(9.7 KB) batch match with 1000 candidates, seqmatch_length 1000 and 16
slopes (the heaviest kind the limits allow per body byte), while one
thread sends GET /livez every 50 ms on a kept-alive connection. After
SECONDS it prints one JSON line: probes, p50/p99/max latency in ms
(a probe still waiting after 60 s counts as 60,000 ms), and the match
answers by status.
"""
import argparse, array, http.client, json, os, random, re, subprocess, sys, tempfile, threading, time


def npy(rows, dim, seed):
    r = random.Random(seed)
    hdr = "{'descr': '<f4', 'fortran_order': False, 'shape': (%d, %d), }" % (rows, dim)
    hdr += " " * (64 - (10 + len(hdr) + 1) % 64) + "\n"
    a = array.array("f", (r.gauss(0, 1) for _ in range(rows * dim)))
    return b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr.encode() + a.tobytes()


def request(port, method, path, body=None, ct="application/json", timeout=600):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        c.request(method, path, body=body, headers={"Content-Type": ct})
        r = c.getresponse()
        return r.status, r.read(), r.getheader("Retry-After")
    finally:
        c.close()


def start(binary, data, extra):
    log = open(os.path.join(data, "server.log"), "w+")
    p = subprocess.Popen([binary, "--data-dir", os.path.join(data, "data"), "--listen", "127.0.0.1:0"] + extra,
                         stdout=log, stderr=subprocess.STDOUT)
    for _ in range(500):
        time.sleep(0.02)
        log.seek(0)
        m = re.search(r'"listen":"127\.0\.0\.1:(\d+)"[^\n]*"msg":"serving"', log.read())
        if m:
            return p, int(m.group(1))
    p.kill()
    sys.exit("deltamapd did not start")


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(q * len(v)))]


def main():
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=30)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        p, port = start(a.binary, d, extra)
        try:
            request(port, "PUT", "/v1/maps/m", json.dumps({"dim": 16, "pca_components": 8}).encode())
            request(port, "PUT", "/v1/maps/m/traverses/ref", npy(3000, 16, 1), "application/x-npy")
            while b'"ready"' not in request(port, "GET", "/v1/maps/m")[1]:
                time.sleep(0.1)
            vel = ",".join(str(0.25 + 0.25 * i) for i in range(16))
            target = f"/v1/maps/m/match?seqmatch_length=1000&candidates=1000&velocities={vel}"
            q = npy(150, 16, 2)
            stop = threading.Event()
            statuses, lock = {}, threading.Lock()

            def client():
                while not stop.is_set():
                    try:
                        s, _, retry = request(port, "POST", target, q, "application/x-npy", timeout=a.seconds + 120)
                    except Exception:
                        s, retry = "error", None
                    with lock:
                        statuses[s] = statuses.get(s, 0) + 1
                    if s == 429:
                        stop.wait(min(float(retry or 1), 5))

            threads = [threading.Thread(target=client, daemon=True) for _ in range(a.clients)]
            for t in threads:
                t.start()
            time.sleep(1)
            lat, t_end = [], time.time() + a.seconds
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
            while time.time() < t_end:
                t0 = time.time()
                try:
                    conn.request("GET", "/livez")
                    conn.getresponse().read()
                    lat.append((time.time() - t0) * 1000)
                except Exception:
                    lat.append(60000.0)
                    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
                time.sleep(0.05)
            stop.set()
            print(json.dumps({"probes": len(lat), "p50_ms": round(pct(lat, 0.5), 2), "p99_ms": round(pct(lat, 0.99), 2),
                              "max_ms": round(max(lat), 2), "matches": {str(k): v for k, v in statuses.items()},
                              "flags": extra}))
        finally:
            p.kill()
            p.wait()


if __name__ == "__main__":
    main()
