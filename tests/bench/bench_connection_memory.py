#!/usr/bin/env python3
"""RSS of deltamapd while one connection sends a huge chunk extension (or a
trailer) with no CRLF, on GET /livez with no key.

usage: bench_connection_memory.py DELTAMAPD [--mib 1024] [--what extension|trailer]

Starts DELTAMAPD on 127.0.0.1:0 with a fresh data directory, records its
VmRSS, sends the bytes from one connection until the server closes it or
all are sent (or 60 s pass), then prints one JSON line: bytes sent, whether
and what the server answered, seconds, RSS before, peak RSS while sending
and RSS after, in MiB.
"""
import argparse, json, os, re, socket, subprocess, sys, tempfile, threading, time


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return -1.0


def start(binary, data):
    log = open(os.path.join(data, "server.log"), "w+")
    p = subprocess.Popen([binary, "--data-dir", os.path.join(data, "data"), "--listen", "127.0.0.1:0",
                          "--admin-key", "a", "--vehicle-key", "v"], stdout=log, stderr=subprocess.STDOUT)
    for _ in range(500):
        time.sleep(0.02)
        log.seek(0)
        m = re.search(r'"listen":"127\.0\.0\.1:(\d+)","msg":"serving"|"msg":"serving".*?"listen":"127\.0\.0\.1:(\d+)"',
                      log.read())
        if m:
            return p, int(m.group(1) or m.group(2))
    p.kill()
    sys.exit("deltamapd did not start")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--mib", type=int, default=1024)
    ap.add_argument("--what", choices=["extension", "trailer"], default="extension")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        p, port = start(a.binary, d)
        try:
            time.sleep(0.3)
            before = rss_mib(p.pid)
            peak = [before]
            done = threading.Event()

            def watch():
                while not done.is_set():
                    peak[0] = max(peak[0], rss_mib(p.pid))
                    time.sleep(0.05)

            threading.Thread(target=watch, daemon=True).start()
            s = socket.create_connection(("127.0.0.1", port))
            s.settimeout(5)
            head = b"GET /livez HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n"
            head += b"1;e=" if a.what == "extension" else b"1\r\nx\r\n0\r\nX-Trailer: "
            s.sendall(head)
            piece = b"a" * (1 << 20)
            sent, t0 = 0, time.time()
            try:
                while sent < a.mib << 20 and time.time() - t0 < 60:
                    s.sendall(piece)
                    sent += len(piece)
            except (BrokenPipeError, ConnectionResetError, socket.timeout):
                pass
            secs = time.time() - t0
            reply = b""
            try:
                while True:
                    b = s.recv(4096)
                    if not b:
                        break
                    reply += b
            except (socket.timeout, ConnectionResetError):
                pass
            s.close()
            time.sleep(0.3)
            done.set()
            after = rss_mib(p.pid)
            print(json.dumps({"what": a.what, "sent_mib": round(sent / 2**20, 1), "seconds": round(secs, 2),
                              "answer": reply.split(b"\r\n", 1)[0].decode(errors="replace") or None,
                              "rss_before_mib": round(before, 1), "rss_peak_mib": round(peak[0], 1),
                              "rss_after_mib": round(after, 1)}))
        finally:
            p.terminate()
            p.wait(timeout=30)


if __name__ == "__main__":
    main()
