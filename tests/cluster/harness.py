"""The pieces the loopback cluster tests share (cluster_test.py,
group_test.py): numbered checks, processes stopped by PID, deadlines on
every wait, deltamapd nodes on port 0, a single-member etcd.

Everything runs in one temporary directory (RUN) on loopback; stop_all()
stops every process started here, newest first, and removes RUN."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testing"))
from loopback_http import http  # noqa: E402

RUN = tempfile.mkdtemp(prefix="deltamap_cluster_")
PROCS = []
CHECKS = [0]
T0 = time.time()
DELTAMAPD = [""]  # set by the test: the deltamapd binary


def check(cond, what):
    if not cond:
        raise AssertionError(what)
    CHECKS[0] += 1
    print("ok %2d  %5.1fs  %s" % (CHECKS[0], time.time() - T0, what), flush=True)


class Proc:
    def __init__(self, name, cmd, env=None):
        self.name, self.log = name, os.path.join(RUN, name + ".log")
        with open(self.log, "ab") as out:
            self.p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        PROCS.append(self)

    def stop(self, sig=signal.SIGTERM):
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()

    def text(self):
        with open(self.log, errors="replace") as f:
            return f.read()


def stop_all(*_):
    for p in reversed(PROCS):
        p.stop()
    if os.environ.get("DELTAMAP_KEEP_RUN"):
        print("kept %s" % RUN)
    else:
        shutil.rmtree(RUN, ignore_errors=True)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(fn, what, timeout=20.0, every=0.05, errors=(OSError, ValueError, KeyError)):
    end = time.time() + timeout
    while time.time() < end:
        try:
            v = fn()
            if v:
                return v
        except errors:
            pass
        time.sleep(every)
    raise AssertionError("timed out after %.0f s waiting for %s" % (timeout, what))


def jget(url, headers=None):
    s, b = http("GET", url, None, headers)
    return s, (json.loads(b) if b[:1] == b"{" else {})


class Node:
    """A deltamapd on 127.0.0.1:0 with its own data directory (RUN/name);
    start() again after a kill restarts it on the same port."""

    def __init__(self, name, *flags, port=0, data=None):
        self.name, self.flags = name, list(flags)
        self.data = data or os.path.join(RUN, name)
        self.port = port
        self.start()

    def start(self):
        before = self.proc.text().count('"msg":"serving"') if hasattr(self, "proc") else 0
        listen = "127.0.0.1:%d" % self.port
        self.proc = Proc(self.name, [DELTAMAPD[0], "--data-dir", self.data, "--listen", listen, "--node-id", self.name,
                                     "--workers", "1"] + self.flags)

        def listening():
            return re.findall(r'"listen":"127\.0\.0\.1:(\d+)","msg":"serving"', self.proc.text())[before:]
        self.port = int(wait_until(listening, self.name + " to listen")[-1])
        self.addr = "127.0.0.1:%d" % self.port
        self.url = "http://" + self.addr

    def has(self, m):
        return http("GET", "%s/v1/maps/%s" % (self.url, m))[0] == 200


def start_etcd():
    """A single-member etcd on loopback; its client endpoint HOST:PORT."""
    cport, pport = free_port(), free_port()
    endpoint = "127.0.0.1:%d" % cport
    Proc("etcd", ["etcd", "--data-dir", os.path.join(RUN, "etcd"), "--listen-client-urls", "http://" + endpoint,
                  "--advertise-client-urls", "http://" + endpoint, "--listen-peer-urls", "http://127.0.0.1:%d" % pport,
                  "--initial-advertise-peer-urls", "http://127.0.0.1:%d" % pport,
                  "--initial-cluster", "default=http://127.0.0.1:%d" % pport])
    wait_until(lambda: http("GET", "http://%s/health" % endpoint)[0] == 200, "etcd")
    return endpoint


def etcdctl(endpoint, *args, capture=False):
    env = dict(os.environ, ETCDCTL_API="3")
    r = subprocess.run(["etcdctl", "--endpoints", endpoint] + list(args), check=True, env=env,
                       stdout=subprocess.PIPE if capture else subprocess.DEVNULL)
    return r.stdout.decode() if capture else ""


def run_main(body, seconds):
    """Runs body() under an alarm of `seconds`; prints PASS or FAIL with every
    process's log tail; stops everything; the exit code."""
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGALRM):
        signal.signal(sig, lambda *_: sys.exit("cluster test: stopped by signal"))
    signal.alarm(seconds)
    try:
        body()
        print("PASS: %d checks in %.1f s" % (CHECKS[0], time.time() - T0))
        return 0
    except BaseException as e:
        print("FAIL: %s" % e, flush=True)
        for p in PROCS:
            print("---- %s (%s)\n%s" % (p.name, p.log, p.text()[-3000:]))
        return 1
    finally:
        stop_all()
