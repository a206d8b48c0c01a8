"""deltamap_client against a real deltamapd (started here on 127.0.0.1:0).

Run by ctest (tests/python/venv_test.sh) with DELTAMAP_BIN pointing at the
server binary, from outside the repository, with the package installed into
a new venv by pip (DELTAMAP_EXPECT_INSTALLED=1 checks it is that copy that
is imported). Standard library only; the numpy cases are skipped when it is
absent.
"""

import http.client
import http.server
import json
import inspect
import math
import os
import pathlib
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
import typing
import unittest

import deltamap_client
from deltamap_client import Client, DeltamapConnectionError, DeltamapError, NpyFile, read_npy_header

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


class NotTheWriter:
    """A replica group member that is not the writer, as deltamapd answers
    map writes there: 409 naming the writer (X-Deltamap-Writer), after
    `elections` answers of 409 "no writer is elected right now"."""

    def __init__(self, writer_addr, elections=0):
        member = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def _answer(self):
                n = int(self.headers.get("Content-Length") or 0)
                self.rfile.read(n)
                member.seen.append(self.command + " " + self.path)
                if member.elections > 0:
                    member.elections -= 1
                    msg, hdr = "this node (n1) is a candidate of replica group 'g1'; no writer is elected right now", {}
                else:
                    msg, hdr = "send map writes to its writer", {"X-Deltamap-Writer": writer_addr}
                body = json.dumps({"error": {"code": "FailedPrecondition", "message": msg, "request_id": "r"}}).encode()
                self.send_response(409)
                for k, v in hdr.items():
                    self.send_header(k, v)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            do_GET = do_PUT = do_POST = do_DELETE = _answer

            def log_message(self, *args):
                pass

        self.seen, self.elections = [], elections
        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = "http://127.0.0.1:%d" % self.httpd.server_address[1]
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


class ClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server()
        cls.ref, cls.qry = synthetic(600, 24, 5)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()

    def client(self):
        c = Client(self.server.url)
        self.addCleanup(c.close)
        return c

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

    def test_a_lost_session_is_reopened_and_its_answers_keep_their_numbering(self):
        c, _, _ = self.build_map("m9", sequence="seqmatch")
        s = c.open_session("m9", seqmatch_length=5)
        first = s.post(self.qry[0:50])
        old_id = s.id
        c.close_session(s.id)  # as a node restart would: the session is gone (404)
        with self.assertLogs("deltamap_client", level="WARNING") as logs:
            second = s.post(self.qry[50:100])
        self.assertEqual(s.reopens, 1)
        self.assertNotEqual(s.id, old_id)
        self.assertIn("reopened as " + s.id, logs.output[0])
        self.assertIn("404", logs.output[0])
        self.assertEqual(s.options, {"seqmatch_length": 5})
        self.assertEqual(c.session_state(s.id)["next_seq"], 50)  # the batch went to the new session's seq 0..49
        # This object's numbering goes on: seq 50..99; the new session warmed up again (L - 1 = 7 frames).
        self.assertEqual([f["seq"] for f in second], list(range(50, 100)))
        self.assertEqual([f["status"] for f in second[:7]], ["warming_up"] * 7)
        matched = [f for f in second if f["match"]]
        self.assertTrue(all(f["centre"] >= 50 for f in matched))
        ok = sum(1 for f in matched if abs(f["match"]["frame"] - f["centre"]) <= 2)
        self.assertGreater(ok / len(matched), 0.8)
        self.assertEqual(len(first), 50)
        third = s.post(self.qry[100:110])
        self.assertEqual([f["seq"] for f in third], list(range(100, 110)))
        # Without reopen the loss is the caller's.
        n = c.open_session("m9", reopen=False)
        c.close_session(n.id)
        with self.assertRaises(DeltamapError) as e:
            n.post(self.qry[0:10])
        self.assertEqual(e.exception.status, 404)

    def test_resume_sends_only_the_missing_chunks(self):
        c = self.client()
        c.create_map("m3", dim=24, delta_length=8, pca_components=0)
        # An interrupted upload: the first 300 frames staged, then the client died.
        partial = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=30)
        for off in (0, 100, 200):
            body = struct.pack("<%df" % (100 * 24), *[v for r in self.ref[off:off + 100] for v in r])
            partial.request("POST", "/v1/maps/m3/traverses/ref/chunks?offset=%d" % off, body=body,
                            headers={"X-Shape": "100,24", "Content-Type": "application/octet-stream"})
            r = partial.getresponse()
            r.read()
            self.assertEqual(r.status, 200)
        partial.close()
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

    def test_pathlike_context_managers_and_idempotent_upload(self):
        d = pathlib.Path(tempfile.mkdtemp())
        try:
            path = d / "ref.npy"
            write_npy_f4(str(path), self.ref)
            self.assertEqual(NpyFile(path).dim, 24)
            with Client(self.server.url) as c:
                c.create_map("m7", dim=24, delta_length=8, pca_components=0)
                st = c.upload_traverse("m7", "ref", path, chunk_frames=200)
                self.assertEqual(st["generation"], 1)
                crc = st["traverses"][0]["frames_crc32"]
                # The same data again, as a file, as rows or as a u8 copy's
                # float32 values: nothing is sent, nothing is rebuilt.
                calls = []
                again = c.upload_traverse("m7", "ref", self.ref, progress=lambda a, b: calls.append(a))
                self.assertEqual(calls, [])
                self.assertEqual(again["generation"], 1)
                self.assertEqual(c.upload_traverse("m7", "ref", path)["generation"], 1)
                # Different data: a clear 409, the stored traverse untouched.
                other = [[v + 1.0 for v in r] for r in self.ref]
                with self.assertRaises(DeltamapError) as e:
                    c.upload_traverse("m7", "ref", other)
                self.assertEqual(e.exception.status, 409)
                self.assertIn("replace=True", e.exception.message)
                self.assertIn("%08x" % crc, e.exception.message)
                self.assertEqual(c.map_status("m7")["traverses"][0]["frames_crc32"], crc)
                # replace=True: the old traverse goes, the new one is committed.
                st = c.upload_traverse("m7", "ref", other, replace=True)
                self.assertEqual([t["name"] for t in st["traverses"]], ["ref"])
                self.assertNotEqual(st["traverses"][0]["frames_crc32"], crc)
                with c.open_session("m7") as s:
                    self.assertEqual(len(s.post(self.qry[:10])), 10)
                with self.assertRaises(DeltamapError) as e:
                    c.session_state(s.id)  # closed on exit
                self.assertEqual(e.exception.status, 404)
                with c.open_session("m7") as s2:
                    c.close_session(s2.id)  # already gone at exit: no error
        finally:
            shutil.rmtree(str(d))

    def test_u8_frames_have_the_crc_of_their_float32_values(self):
        d = tempfile.mkdtemp()
        try:
            rows = [[(7 * i + 3 * j) % 256 for j in range(24)] for i in range(300)]
            path = os.path.join(d, "u8.npy")
            header = "{'descr': '|u1', 'fortran_order': False, 'shape': (300, 24), }"
            header += " " * (64 - (10 + len(header) + 1) % 64) + "\n"
            with open(path, "wb") as f:
                f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1"))
                f.write(bytes(v for r in rows for v in r))
            c = self.client()
            c.create_map("m8", dim=24, delta_length=8, pca_components=0)
            st = c.upload_traverse("m8", "ref", path)  # sent as u8, stored as float32
            calls = []
            c.upload_traverse("m8", "ref", [[float(v) for v in r] for r in rows], progress=lambda a, b: calls.append(a))
            self.assertEqual(calls, [])
            self.assertEqual(c.map_status("m8")["generation"], st["generation"])
        finally:
            shutil.rmtree(d)

    def test_connection_failures_name_the_url_and_the_cause(self):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()  # nothing listens there now
        with self.assertRaises(DeltamapConnectionError) as e:
            Client("http://127.0.0.1:%d" % port).list_maps()
        self.assertEqual(e.exception.status, 0)
        self.assertIn("127.0.0.1:%d/v1/maps" % port, str(e.exception))
        self.assertIsInstance(e.exception.__cause__, ConnectionRefusedError)
        self.assertIsInstance(e.exception, DeltamapError)
        # https:// to a plain-HTTP server: the TLS handshake fails, reported the same way.
        with self.assertRaises(DeltamapConnectionError) as e:
            Client("https://127.0.0.1:%d" % self.server.port, timeout=5).list_maps()
        self.assertIn("https://127.0.0.1:%d/v1/maps" % self.server.port, str(e.exception))
        with self.assertRaises(ValueError):
            Client("ftp://127.0.0.1:1")

    def test_writes_follow_the_writer_a_group_member_names(self):
        member = NotTheWriter("127.0.0.1:%d" % self.server.port, elections=2)
        self.addCleanup(member.close)
        c = Client(member.url, failover=10)
        self.addCleanup(c.close)
        st = c.create_map("followed", dim=24, delta_length=8, pca_components=0)  # rode through 2 "no writer" answers
        self.assertEqual(st["name"], "followed")
        self.assertEqual(len(member.seen), 3)
        st = c.upload_traverse("followed", "ref", self.ref, chunk_frames=200)  # to the writer from now on
        self.assertEqual(st["state"], "ready")
        self.assertEqual(len(member.seen), 3)
        self.assertNotIn("replicas", st)
        with self.assertRaises(DeltamapError) as e:  # outside a group there are no replicas to wait for
            c.upload_traverse("followed", "ref", self.ref, min_replicas=1)
        self.assertEqual(e.exception.status, 400)
        self.assertIn("replica group", str(e.exception))
        # A wrong URL still fails at once: nothing answered yet, so no failover to ride through.
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        t0 = time.time()
        with self.assertRaises(DeltamapConnectionError):
            Client("http://127.0.0.1:%d" % port, failover=30).map_status("followed")
        self.assertLess(time.time() - t0, 5)

    def test_every_public_name_has_a_docstring_and_type_hints(self):
        for name in deltamap_client.__all__:
            if name == "__version__":
                continue
            obj = getattr(deltamap_client, name)
            if name == "MATCH_COLUMNS":
                self.assertEqual(len(obj), 6)
                continue
            self.assertTrue(inspect.getdoc(obj), name)
            if inspect.isclass(obj):
                for m, f in inspect.getmembers(obj, inspect.isfunction):
                    if m.startswith("_") and m not in ("__init__", "__enter__", "__exit__"):
                        continue
                    if m not in ("__init__", "__enter__", "__exit__"):
                        self.assertTrue(inspect.getdoc(f), "%s.%s has no docstring" % (name, m))
                    self.assert_annotated(f, "%s.%s" % (name, m))
            else:
                self.assert_annotated(obj, name)
        pydoc = __import__("pydoc")
        self.assertIn("upload_traverse(self, map_name: 'str'", pydoc.render_doc(Client, renderer=pydoc.plaintext))

    def assert_annotated(self, f, what):
        hints = typing.get_type_hints(f, localns=vars(deltamap_client))  # every hint resolves
        self.assertIn("return", hints, "%s has no return annotation" % what)
        for p in list(inspect.signature(f).parameters)[1 if inspect.signature(f).parameters.get("self") else 0:]:
            if p not in ("args", "kwargs", "options"):
                self.assertIn(p, hints, "%s: parameter %s has no annotation" % (what, p))

    def test_the_installed_package_is_the_one_imported(self):
        if os.environ.get("DELTAMAP_EXPECT_INSTALLED") != "1":
            self.skipTest("not run from an installed copy")
        where = os.path.dirname(deltamap_client.__file__)
        self.assertIn("site-packages", where)
        self.assertTrue(os.path.exists(os.path.join(where, "py.typed")))
        self.assertTrue(deltamap_client.__version__)

    @unittest.skipIf(np is None, "numpy not installed")
    def test_numpy_arrays(self):  # pragma: no cover - when numpy is present
        c, _, _ = self.build_map("m5")
        q = np.asarray(self.qry, dtype=np.float32)
        a = c.match("m5", q)
        b = c.match("m5", self.qry)
        self.assertEqual([f["match"] for f in a], [f["match"] for f in b])
        calls = []  # the same frames as float64: the same CRC, nothing sent
        c.upload_traverse("m5", "ref", np.asarray(self.ref, dtype=np.float64), progress=lambda a, b: calls.append(a))
        self.assertEqual(calls, [])
        arr = c.match("m5", q, as_array=True)
        self.assertEqual(arr.shape, (600, 6))
        self.assertEqual(arr.dtype, np.float64)
        for row, f in zip(arr, a):
            self.assertEqual(int(row[0]), f["seq"])
            self.assertEqual(int(row[2]), f["match"]["frame"] if f["match"] else -1)
        dist = c.distances("m5", q)
        self.assertEqual(dist.dtype, np.float32)
        self.assertEqual(dist.shape, (600, 600))
        self.assertTrue(np.isnan(dist[0]).all())  # no delta at the query's first frames
        self.assertLess(np.nanargmin(dist[300]) - 300, 3)


if __name__ == "__main__":
    unittest.main()
