"""HTTP client for deltamapd (see docs/api.md). Standard library only."""

import ast
import http.client
import json
import socket
import struct
import time
import urllib.parse

try:  # optional
    import numpy as _np
except ImportError:  # pragma: no cover - exercised when numpy is absent
    _np = None

_RETRY_STATUS = (429, 503)


class DeltamapError(Exception):
    """A non-2xx answer: HTTP status, the server's error code and message."""

    def __init__(self, status, code, message, request_id=None, body=None):
        super().__init__("HTTP %d %s: %s" % (status, code, message))
        self.status = status
        self.code = code
        self.message = message
        self.request_id = request_id
        self.body = body or {}


def read_npy_header(path):
    """(descr, shape, data_offset) of a .npy file, without numpy."""
    with open(path, "rb") as f:
        magic = f.read(8)
        if magic[:6] != b"\x93NUMPY":
            raise ValueError("%s is not a .npy file" % path)
        major = magic[6]
        if major == 1:
            (hlen,) = struct.unpack("<H", f.read(2))
            offset = 10 + hlen
        else:
            (hlen,) = struct.unpack("<I", f.read(4))
            offset = 12 + hlen
        header = ast.literal_eval(f.read(hlen).decode("latin1"))
    if header.get("fortran_order"):
        raise ValueError("%s: fortran-order arrays are not supported" % path)
    shape = tuple(header["shape"])
    if len(shape) != 2:
        raise ValueError("%s: expected a 2-D array (frames, dim), got shape %r" % (path, shape))
    return header["descr"], shape, offset


_ITEM_SIZE = {"u1": 1, "i1": 1, "f2": 2, "f4": 4, "f8": 8}


class _Frames:
    """Frames from a .npy path, a numpy array or a list of lists, sliced into raw bodies."""

    def __init__(self, frames):
        self._path = None
        self._array = None
        self._rows = None
        if isinstance(frames, str):
            self._path = frames
            self.descr, shape, self._offset = read_npy_header(frames)
            self.n, self.dim = shape
            self._item = _ITEM_SIZE.get(self.descr[1:])
            if self._item is None:
                raise ValueError("%s: unsupported dtype %s" % (frames, self.descr))
        elif _np is not None and isinstance(frames, _np.ndarray):
            if frames.ndim != 2:
                raise ValueError("frames must be 2-D (frames, dim)")
            if frames.dtype not in (_np.float32, _np.float64, _np.uint8, _np.float16):
                frames = frames.astype(_np.float32)
            self._array = _np.ascontiguousarray(frames)
            self.descr = self._array.dtype.str
            self.n, self.dim = self._array.shape
        else:
            rows = [list(map(float, r)) for r in frames]
            if not rows or not rows[0]:
                raise ValueError("frames must be a non-empty list of non-empty rows")
            self.dim = len(rows[0])
            if any(len(r) != self.dim for r in rows):
                raise ValueError("every frame must have the same length")
            self._rows = rows
            self.descr = "<f4"
            self.n = len(rows)

    def raw(self, start, count):
        """(body bytes, headers) for rows [start, start+count)."""
        count = min(count, self.n - start)
        if self._path is not None:
            with open(self._path, "rb") as f:
                f.seek(self._offset + start * self.dim * self._item)
                body = f.read(count * self.dim * self._item)
        elif self._array is not None:
            body = self._array[start:start + count].tobytes()
        else:
            flat = [v for r in self._rows[start:start + count] for v in r]
            body = struct.pack("<%df" % len(flat), *flat)
        return body, {"X-Shape": "%d,%d" % (count, self.dim), "X-Dtype": self.descr,
                      "Content-Type": "application/octet-stream"}


class _Slice:
    """Rows [start, start+n) of another frames source."""

    def __init__(self, src, start, count):
        self._src = src
        self.start = start
        self.n = max(0, min(count, src.n - start))
        self.dim = src.dim
        self.descr = src.descr

    def raw(self, start, count):
        return self._src.raw(self.start + start, min(count, self.n - start))


class NpyFile:
    """A .npy file read lazily, in slices, without numpy:

        winter = NpyFile("winter.npy")
        for seq in range(0, len(winter), 10):
            session.post(winter.slice(seq, 10))
    """

    def __init__(self, path):
        self._f = _Frames(path)
        self.path = path
        self.dim = self._f.dim
        self.dtype = self._f.descr

    def __len__(self):
        return self._f.n

    def slice(self, start, count):
        return _Slice(self._f, start, count)


def _frames(frames):
    if isinstance(frames, NpyFile):
        return frames.slice(0, len(frames))
    return frames if hasattr(frames, "raw") else _Frames(frames)


class Session:
    """An open vehicle session; post() numbers the batches itself."""

    def __init__(self, client, session_id, info):
        self.client = client
        self.id = session_id
        self.info = info
        self.next_seq = 0

    def post(self, frames, **kw):
        f = _frames(frames)
        out = self.client.post_frames(self.id, self.next_seq, f, **kw)
        self.next_seq += f.n
        return out

    def state(self):
        return self.client.session_state(self.id)

    def close(self):
        self.client.close_session(self.id)


class Client:
    """Client(base_url, api_key=None): one keep-alive connection to a deltamapd."""

    def __init__(self, base_url, api_key=None, timeout=60.0):
        u = urllib.parse.urlsplit(base_url if "://" in base_url else "http://" + base_url)
        if u.scheme != "http":
            raise ValueError("only http:// URLs are supported, got %r" % base_url)
        self.host = u.hostname or "127.0.0.1"
        self.port = u.port or 80
        self.api_key = api_key
        self.timeout = timeout
        self._conn = None

    # -- transport -------------------------------------------------------
    def _request(self, method, path, body=None, headers=None, params=None):
        if params:
            path += "?" + urllib.parse.urlencode(params)
        h = {"Accept": "application/json"}
        if self.api_key:
            h["Authorization"] = "Bearer " + self.api_key
        h.update(headers or {})
        for attempt in (0, 1):  # one transparent reconnect for a stale keep-alive connection
            fresh = self._conn is None
            if fresh:
                self._conn = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
            try:
                self._conn.request(method, path, body=body, headers=h)
                r = self._conn.getresponse()
                data = r.read()
                if r.getheader("Connection", "").lower() == "close":
                    self._close()
                return r.status, r.getheader("Content-Type", ""), data, r
            except (http.client.HTTPException, OSError):
                self._close()
                if fresh or attempt == 1:
                    raise
        raise ConnectionError("unreachable")

    def _close(self):
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _json(self, method, path, obj=None, params=None, body=None, headers=None, ok=(200, 201, 202)):
        if obj is not None:
            body = json.dumps(obj).encode()
            headers = dict(headers or {}, **{"Content-Type": "application/json"})
        status, ctype, data, resp = self._request(method, path, body, headers, params)
        if status not in ok:
            raise self._error(status, data, resp)
        return json.loads(data.decode()) if data else {}

    @staticmethod
    def _error(status, data, resp):
        try:
            e = json.loads(data.decode())["error"]
            return DeltamapError(status, e.get("code", ""), e.get("message", ""), e.get("request_id"),
                                 json.loads(data.decode()))
        except (ValueError, KeyError, TypeError):
            return DeltamapError(status, "", data[:300].decode("latin1"), resp.getheader("X-Request-Id"))

    @staticmethod
    def _q(name):
        return urllib.parse.quote(name, safe="")

    # -- maps ------------------------------------------------------------
    def list_maps(self):
        return self._json("GET", "/v1/maps")["maps"]

    def create_map(self, name, dim, descriptor="delta", delta_length=4, pca_components=128, seqmatch_length=10,
                   index="auto", sequence=None, whiten=False):
        """Creates a map; sequence: "filter" (the server's default) or "seqmatch"."""
        cfg = {"dim": dim, "descriptor": descriptor, "delta_length": delta_length,
               "pca_components": pca_components, "seqmatch_length": seqmatch_length, "index": index}
        if sequence is not None:
            cfg["sequence"] = sequence
        if whiten:
            cfg["whiten"] = True
        return self._json("PUT", "/v1/maps/" + self._q(name), cfg)

    def map_status(self, name):
        return self._json("GET", "/v1/maps/" + self._q(name))

    def delete_map(self, name):
        return self._json("DELETE", "/v1/maps/" + self._q(name))

    def wait_ready(self, name, timeout=3600.0, poll=0.2, progress=None):
        """Polls the map until it is ready; raises DeltamapError-like RuntimeError if it failed."""
        t0 = time.monotonic()
        while True:
            s = self.map_status(name)
            if progress:
                progress(s)
            if s["state"] == "ready":
                return s
            if s["state"] == "failed":
                raise RuntimeError("map %s failed to build: %s" % (name, s.get("message", "")))
            if time.monotonic() - t0 > timeout:
                raise TimeoutError("map %s still %s after %.0f s" % (name, s["state"], timeout))
            time.sleep(poll)

    def upload_traverse(self, map_name, traverse, frames, chunk_frames=1000, wait=True, positions=None,
                        progress=None, retries=5):
        """Chunked, resumable upload of a traverse, then the commit (and the build, with wait).

        Frames already staged on the server for this traverse (an interrupted
        upload) are not sent again; a resent chunk is acknowledged by the
        server without being stored twice. progress(frames_sent, total) is
        called after each chunk. Returns the map status (after the build with wait).
        """
        f = _frames(frames)
        st = self.map_status(map_name)
        start = 0
        for s in st.get("staging", []):
            if s["traverse"] == traverse:
                start = min(int(s["contiguous_frames"]), f.n)
        base = "/v1/maps/%s/traverses/%s" % (self._q(map_name), self._q(traverse))
        off = start
        while off < f.n:
            body, headers = f.raw(off, chunk_frames)
            n = int(headers["X-Shape"].split(",")[0])
            self._with_retries(lambda: self._json("POST", base + "/chunks", params={"offset": off}, body=body,
                                                  headers=headers), retries)
            off += n
            if progress:
                progress(off, f.n)
        self._json("POST", base + "/commit")
        status = self.wait_ready(map_name) if wait else self.map_status(map_name)
        if positions is not None:
            self.put_positions(map_name, traverse, positions)
        return status

    def put_positions(self, map_name, traverse, positions):
        path = "/v1/maps/%s/traverses/%s/positions" % (self._q(map_name), self._q(traverse))
        if isinstance(positions, str):
            with open(positions, "rb") as fh:
                return self._json("PUT", path, body=fh.read(), headers={"Content-Type": "application/x-npy"})
        if _np is not None and isinstance(positions, _np.ndarray):
            positions = positions.tolist()
        return self._json("PUT", path, {"positions": [list(map(float, p)) for p in positions]})

    # -- sessions --------------------------------------------------------
    def open_session(self, map_name, **options):
        """Opens a session; options: seqmatch_length, candidates, max_ratio, search, ..."""
        info = self._json("POST", "/v1/maps/%s/sessions" % self._q(map_name), options)
        return Session(self, info["session_id"], info)

    def post_frames(self, session, seq, frames, retries=5, backoff=0.1):
        """Posts frames seq, seq+1, ...; returns the answer's per-frame list.

        frames: a list of lists, a numpy array, a .npy path, or NpyFile.slice().

        Retries (lost connection, timeout, 429, 503) resend the same seq: the
        server answers a repeated batch from its record without applying it
        twice, so a retry never skips or duplicates frames. A gap raises
        DeltamapError(409) whose body["error"] carries "expected_seq".
        """
        sid = session.id if isinstance(session, Session) else session
        f = _frames(frames)
        body, headers = f.raw(0, f.n)
        path = "/v1/sessions/%s/frames" % self._q(sid)
        ans = self._with_retries(lambda: self._json("POST", path, params={"seq": seq}, body=body, headers=headers),
                                 retries, backoff)
        return ans["frames"]

    def session_state(self, session_id):
        return self._json("GET", "/v1/sessions/" + self._q(session_id))

    def close_session(self, session_id):
        return self._json("DELETE", "/v1/sessions/" + self._q(session_id))

    # -- batch -----------------------------------------------------------
    def match(self, map_name, frames, seqmatch_length=None, candidates=None, causal=False, ranked=False,
              sequence=None):
        """A whole query traverse in one request; returns the per-frame list.

        sequence: "filter" or "seqmatch" (default: the map's)."""
        f = _frames(frames)
        body, headers = f.raw(0, f.n)
        params = {}
        if sequence is not None:
            params["sequence"] = sequence
        if seqmatch_length is not None:
            params["seqmatch_length"] = seqmatch_length
        if candidates is not None:
            params["candidates"] = candidates
        if causal:
            params["causal"] = 1
        if ranked:
            params["ranked"] = 1
        return self._json("POST", "/v1/maps/%s/match" % self._q(map_name), params=params, body=body,
                          headers=headers)["frames"]

    def ready(self):
        status, _, _, _ = self._request("GET", "/readyz")
        return status == 200

    # -- helpers ---------------------------------------------------------
    def _with_retries(self, fn, retries, backoff=0.1):
        for attempt in range(retries + 1):
            try:
                return fn()
            except DeltamapError as e:
                if e.status not in _RETRY_STATUS or attempt == retries:
                    raise
            except (OSError, http.client.HTTPException, socket.timeout):
                if attempt == retries:
                    raise
            time.sleep(backoff * (2 ** attempt))
        raise RuntimeError("unreachable")
