"""deltamap_client against a real deltamapd (started here on 127.0.0.1:0).

Run by ctest with DELTAMAP_BIN pointing at the server binary and
PYTHONPATH at clients/python; standard library only (numpy cases are
skipped when it is absent).
"""

import math
import os
import random
import re
import shutil
import socket
import struct
import threading
import subprocess
import sys
import tempfile
import time
import unittest

from deltamap_client import Client, DeltamapError, NpyFile, read_npy_header

try:
    import numpy as np
except ImportError:
    np = None


def synthetic(n, dim, seed):
    """A route (smooth random walk) and the same route under another
    condition: a fixed offset per dimension plus per-frame noise."""
    rng = random.Random(seed)
    state = [0.0] * dim
    ref, qry = [], []
    offset = [rng.gauss(0, 3) for _ in range(dim)]
    for _ in range(n):
        state = [0.9 * s + rng.gauss(0, 1) for s in state]
        ref.append(list(state))
        qry.append([s + o + rng.gauss(0, 0.3) for s, o in zip(state, offset)])
    return ref, qry


def write_npy_f4(path, rows):
    dim = len(rows[0])
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (%d, %d), }" % (len(rows), dim)
    pad = 64 - (10 + len(header) + 1) % 64
    header += " " * pad + "\n"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1"))
        for r in rows:
            f.write(struct.pack("<%df" % dim, *r))


class Server:
    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="deltamap-py-")
        self.log = open(os.path.join(self.dir, "server.log"), "w+")
        self.proc = subprocess.Popen([os.environ["DELTAMAP_BIN"], "--data-dir", os.path.join(self.dir, "data"),
                                      "--listen", "127.0.0.1:0"], stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.time() + 30
        self.port = None
        while time.time() < deadline and self.port is None:
            time.sleep(0.05)
            self.log.seek(0)
            m = re.search(r'"listen":"127\.0\.0\.1:(\d+)","msg":"serving"', self.log.read())
            if m:
                self.port = int(m.group(1))
        if self.port is None:
            self.stop()
            raise RuntimeError("deltamapd did not start")
        self.url = "http://127.0.0.1:%d" % self.port

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=30)
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


class DroppingProxy:
    """A TCP proxy to the server that, for the first request whose first line
    contains `needle`, forwards the request and then closes the client's
    connection without relaying the answer: the server applied the batch, the
    vehicle never heard back."""

    def __init__(self, port, needle):
        self.port, self.needle, self.dropped = port, needle.encode(), 0
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.url = "http://127.0.0.1:%d" % self.sock.getsockname()[1]
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(c,), daemon=True).start()

    @staticmethod
    def _read_message(sock, buf):
        """One HTTP message (headers + Content-Length body) from sock; (msg, rest) or (None, b'')."""
        while b"\r\n\r\n" not in buf:
            d = sock.recv(65536)
            if not d:
                return None, b""
            buf += d
        head, _, body = buf.partition(b"\r\n\r\n")
        m = re.search(rb"content-length: *(\d+)", head, re.I)
        need = int(m.group(1)) if m else 0
        while len(body) < need:
            d = sock.recv(65536)
            if not d:
                return None, b""
            body += d
        return head + b"\r\n\r\n" + body[:need], body[need:]

    def _serve(self, c):
        up = socket.create_connection(("127.0.0.1", self.port))
        cbuf, ubuf = b"", b""
        try:
            while True:
                req, cbuf = self._read_message(c, cbuf)
                if req is None:
                    return
                up.sendall(req)
                res, ubuf = self._read_message(up, ubuf)
                if res is None:
                    return
                if self.dropped == 0 and self.needle in req.split(b"\r\n", 1)[0]:
                    self.dropped += 1  # the server answered; the vehicle never hears it
                    return
                c.sendall(res)
        finally:
            c.close()
            up.close()

    def close(self):
        self.sock.close()


class ClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server()
        cls.ref, cls.qry = synthetic(600, 24, 5)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()

    def client(self):
        return Client(self.server.url)

    def build_map(self, name, sequence=None, **kw):
        c = self.client()
        c.create_map(name, dim=24, delta_length=8, pca_components=0, seqmatch_length=10, sequence=sequence)
        calls = []
        st = c.upload_traverse(name, "ref", self.ref, chunk_frames=100, progress=lambda a, b: calls.append((a, b)), **kw)
        return c, st, calls

    def test_upload_match_and_stream(self):
        c, st, calls = self.build_map("m1", sequence="seqmatch")
        self.assertEqual(st["state"], "ready")
        self.assertEqual(st["traverses"][0]["frames"], 600)
        self.assertEqual(calls, [(k, 600) for k in range(100, 601, 100)])
        self.assertEqual(c.map_status("m1")["config"]["delta_length"], 8)
        self.assertIn("m1", [m["name"] for m in c.list_maps()])
        # Batch match: delta + SeqMatch localises the query.
        frames = c.match("m1", self.qry)
        good = sum(1 for f in frames if f["match"] and abs(f["match"]["frame"] - f["seq"]) <= 2)
        self.assertEqual(len(frames), 600)
        self.assertGreater(good / 600.0, 0.9)
        single = c.match("m1", self.qry, seqmatch_length=1, ranked=True)
        with_ranked = [f for f in single if f["match"]]
        self.assertTrue(all(f["ranked"][0] == f["match"]["frame"] for f in with_ranked))
        # A session in batches of 7 agrees with the batch path (causal) and localises.
        s = c.open_session("m1")
        streamed = []
        for off in range(0, 600, 7):
            streamed += s.post(self.qry[off:off + 7])
        self.assertEqual([f["seq"] for f in streamed], list(range(600)))
        self.assertEqual(streamed[0]["status"], "warming_up")
        matched = [f for f in streamed if f["match"]]
        ok = sum(1 for f in matched if abs(f["match"]["frame"] - f["centre"]) <= 2)
        self.assertGreater(ok / len(matched), 0.9)
        causal = c.match("m1", self.qry, causal=True)
        same = sum(1 for f in matched if causal[f["centre"]]["match"]
                   and causal[f["centre"]]["match"]["frame"] == f["match"]["frame"])
        self.assertGreater(same / len(matched), 0.98)
        self.assertEqual(s.state()["next_seq"], 600)
        s.close()
        with self.assertRaises(DeltamapError) as e:
            s.state()
        self.assertEqual(e.exception.status, 404)

    def test_retries_are_idempotent_and_gaps_refused(self):
        c, _, _ = self.build_map("m2")
        s = c.open_session("m2")
        a = c.post_frames(s, 0, self.qry[0:10])
        b = c.post_frames(s, 10, self.qry[10:20])
        again = c.post_frames(s, 10, self.qry[10:20])  # the vehicle timed out and resent
        self.assertEqual(again, b)
        self.assertEqual(s.state()["next_seq"], 20)
        with self.assertRaises(DeltamapError) as e:
            c.post_frames(s, 30, self.qry[30:40])
        self.assertEqual(e.exception.status, 409)
        self.assertEqual(e.exception.body["error"]["expected_seq"], 20)
        self.assertEqual(len(a), 10)

    def test_a_lost_answer_is_retried_with_the_same_seq(self):
        c, _, _ = self.build_map("m6")
        direct = c.open_session("m6")
        want = []
        for off in range(0, 60, 10):
            want += direct.post(self.qry[off:off + 10])
        proxy = DroppingProxy(self.server.port, "seq=20")
        try:
            v = Client(proxy.url)
            s = v.open_session("m6")
            got = []
            for off in range(0, 60, 10):
                got += s.post(self.qry[off:off + 10])
            self.assertEqual(proxy.dropped, 1)  # batch 20..29 was applied, its answer lost, then resent
            self.assertEqual(got, want)         # nothing skipped, nothing applied twice
            self.assertEqual(v.session_state(s.id)["next_seq"], 60)
        finally:
            proxy.close()

    def test_resume_sends_only_the_missing_chunks(self):
        c = self.client()
        c.create_map("m3", dim=24, delta_length=8, pca_components=0)
        # An interrupted upload: the first 300 frames staged, then the client died.
        partial = Client(self.server.url)
        for off in (0, 100, 200):
            body = struct.pack("<%df" % (100 * 24), *[v for r in self.ref[off:off + 100] for v in r])
            partial._json("POST", "/v1/maps/m3/traverses/ref/chunks", params={"offset": off}, body=body,
                          headers={"X-Shape": "100,24", "Content-Type": "application/octet-stream"})
        self.assertEqual(c.map_status("m3")["staging"], [{"traverse": "ref", "contiguous_frames": 300}])
        calls = []
        st = c.upload_traverse("m3", "ref", self.ref, chunk_frames=100, progress=lambda a, b: calls.append(a))
        self.assertEqual(calls, [400, 500, 600])  # only the missing chunks
        self.assertEqual(st["state"], "ready")
        self.assertEqual(st["traverses"][0]["frames"], 600)

    def test_npy_file_upload_and_errors(self):
        c = self.client()
        d = tempfile.mkdtemp()
        try:
            path = os.path.join(d, "ref.npy")
            write_npy_f4(path, self.ref)
            self.assertEqual(read_npy_header(path)[1], (600, 24))
            c.create_map("m4", dim=24, delta_length=8, pca_components=8)
            st = c.upload_traverse("m4", "ref", path, chunk_frames=250)
            self.assertEqual(st["state"], "ready")
            self.assertEqual(st["stored_dim"], 8)
            # Streaming slices of a file gives what streaming the rows does.
            qpath = os.path.join(d, "query.npy")
            write_npy_f4(qpath, self.qry)
            qf = NpyFile(qpath)
            self.assertEqual((len(qf), qf.dim, qf.dtype), (600, 24, "<f4"))
            s1, s2 = c.open_session("m4"), c.open_session("m4")
            a, b = [], []
            for seq in range(0, 600, 10):
                a += s1.post(qf.slice(seq, 10))
                b += s2.post(self.qry[seq:seq + 10])
            self.assertEqual(a, b)
            # The map's default method, the filter: an answer per frame, and
            # a revision (lag 3) for most centres.
            self.assertEqual([f["seq"] for f in a if not f.get("revised")], list(range(600)))
            self.assertGreater(sum(1 for f in a if f.get("revised")), 500)
            self.assertTrue(all(f["method"] == "filter" for f in a if f["status"] != "warming_up"))
        finally:
            shutil.rmtree(d)
        with self.assertRaises(DeltamapError) as e:
            c.map_status("nope")
        self.assertEqual(e.exception.status, 404)
        self.assertEqual(e.exception.code, "NotFound")
        with self.assertRaises(DeltamapError) as e:
            c.match("m4", [[1.0] * 23] * 20)
        self.assertEqual(e.exception.status, 422)
        with self.assertRaises(DeltamapError) as e:
            c.match("m4", [[float("nan")] * 24] * 20)
        self.assertEqual(e.exception.status, 422)
        self.assertTrue(c.ready())

    @unittest.skipIf(np is None, "numpy not installed")
    def test_numpy_arrays(self):  # pragma: no cover - when numpy is present
        c, _, _ = self.build_map("m5")
        q = np.asarray(self.qry, dtype=np.float32)
        a = c.match("m5", q)
        b = c.match("m5", self.qry)
        self.assertEqual([f["match"] for f in a], [f["match"] for f in b])


if __name__ == "__main__":
    unittest.main()
