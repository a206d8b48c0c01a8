"""The deltamapd client: maps, traverses, sessions and batch matches
(the REST API of docs/api.md)."""

from __future__ import annotations

from types import TracebackType
import logging
import ssl
import time
import urllib.parse
from typing import Any, Callable, Dict, List, Optional, Sequence, Type, Union

from .errors import DeltamapError
from .npy import FramesLike, PathLike, as_frames, decode_npy, numpy_available
from .session import Session
from .transport import Transport, riding, transient, with_retries

log = logging.getLogger("deltamap_client")

Json = Dict[str, Any]
Progress = Callable[[int, int], None]

#: Columns of ``match(..., as_array=True)``: one row per query frame, -1 where there is no match.
MATCH_COLUMNS = ("query_frame", "traverse", "frame", "score", "single_frame_score", "ratio")


class Client:
    """A client of one deltamapd over one keep-alive connection.

    Args:
        base_url: ``http://host:port`` or ``https://host:port`` (a bare
            ``host:port`` means http).
        api_key: sent as ``Authorization: Bearer KEY`` when given.
        timeout: seconds per request.
        ssl_context: for https, e.g. ``ssl.create_default_context(cafile=...)``
            (default: the system's trust store).
        failover: seconds to ride through a writer's restart or a replica
            group's failover: map reads, creates and deletes are sent again
            on a lost connection, 429, 502, 503, 504 or "no writer is
            elected", and ``upload_traverse`` resumes from what the (new)
            writer holds. Writes follow a 409's writer (``X-Deltamap-Writer``).

    Every failed request raises DeltamapError: the server's status, code and
    message, or status 0 (DeltamapConnectionError) when there was no answer.
    Usable as a context manager (the connection is closed on exit).
    """

    def __init__(self, base_url: str, api_key: Optional[str] = None, timeout: float = 60.0,
                 ssl_context: Optional[ssl.SSLContext] = None, failover: float = 120.0) -> None:
        self._t = Transport(base_url, api_key, timeout, ssl_context)
        self.failover = failover
        self.base_url: str = self._t.base_url

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]], exc: Optional[BaseException],
                 tb: Optional[TracebackType]) -> None:
        self.close()

    def close(self) -> None:
        """Closes the connection (a later request opens a new one)."""
        self._t.close()

    @staticmethod
    def _q(name: str) -> str:
        return urllib.parse.quote(name, safe="")

    # -- maps ------------------------------------------------------------
    def list_maps(self) -> List[Json]:
        """Every map's status (as map_status())."""
        return riding(lambda: self._t.json("GET", "/v1/maps"), self.failover, self._t)["maps"]

    def create_map(self, name: str, dim: int, descriptor: str = "delta", delta_length: int = 4,
                   pca_components: int = 128, seqmatch_length: int = 10, index: str = "auto",
                   sequence: Optional[str] = None, whiten: bool = False) -> Json:
        """Creates a map (idempotent: the same configuration again is no error).

        Args:
            dim: the frames' dimension.
            descriptor: ``"delta"`` (the paper's) or ``"raw"``.
            delta_length: the filter length L (frames).
            pca_components: dimensions kept by the map's PCA (0: none).
            seqmatch_length: SeqMatch's sequence length Ls.
            index: ``"auto"``, ``"exact"`` or ``"flann"``.
            sequence: ``"filter"`` (the server's default) or ``"seqmatch"``.
            whiten: shrinkage-whiten the PCA components.
        Returns the map's status.
        """
        cfg: Json = {"dim": dim, "descriptor": descriptor, "delta_length": delta_length,
                     "pca_components": pca_components, "seqmatch_length": seqmatch_length, "index": index}
        if sequence is not None:
            cfg["sequence"] = sequence
        if whiten:
            cfg["whiten"] = True
        return riding(lambda: self._t.json("PUT", "/v1/maps/" + self._q(name), cfg), self.failover, self._t)

    def map_status(self, name: str) -> Json:
        """The map's state, build progress, traverses (with ``frames_crc32``) and configuration."""
        return riding(lambda: self._t.json("GET", "/v1/maps/" + self._q(name)), self.failover, self._t)

    def delete_map(self, name: str) -> Json:
        """Deletes the map and everything in it."""
        return riding(lambda: self._t.json("DELETE", "/v1/maps/" + self._q(name)), self.failover, self._t)

    def wait_ready(self, name: str, timeout: float = 3600.0, poll: float = 0.2,
                   progress: Optional[Callable[[Json], None]] = None) -> Json:
        """Polls the map until it is ready and returns its status.

        Raises DeltamapError (code ``"BuildFailed"``) if the build failed and
        TimeoutError after ``timeout`` seconds. ``progress(status)`` is called
        after each poll.
        """
        t0 = time.monotonic()
        while True:
            s = self.map_status(name)
            if progress:
                progress(s)
            if s["state"] == "ready":
                return s
            if s["state"] == "failed":
                raise DeltamapError(422, "BuildFailed", "map %s failed to build: %s" % (name, s.get("message", "")),
                                    body=s, url=self.base_url + "/v1/maps/" + self._q(name))
            if time.monotonic() - t0 > timeout:
                raise TimeoutError("map %s still %s after %.0f s" % (name, s["state"], timeout))
            time.sleep(poll)

    def _wait_settled(self, name: str, poll: float = 0.2) -> Json:
        """The map's status once no build is running or queued (ready, or
        empty after its last traverse was deleted)."""
        while True:
            s = self.map_status(name)
            if s["state"] in ("ready", "empty", "ingesting") and not s.get("builds_queued"):
                return s
            if s["state"] == "failed":
                raise DeltamapError(422, "BuildFailed", "map %s failed to build: %s" % (name, s.get("message", "")),
                                    body=s, url=self.base_url + "/v1/maps/" + self._q(name))
            time.sleep(poll)

    # -- traverses -------------------------------------------------------
    def upload_traverse(self, map_name: str, traverse: str, frames: FramesLike, chunk_frames: int = 1000,
                        wait: bool = True, positions: Any = None, progress: Optional[Progress] = None,
                        retries: int = 5, replace: bool = False, min_replicas: int = 0) -> Json:
        """Uploads a reference traverse in chunks, commits it and (with
        ``wait``) waits for the build. Returns the map's status.

        Idempotent: if the map already has a traverse of this name with the
        same frames (same count and CRC-32), nothing is sent. Different frames
        raise DeltamapError 409, unless ``replace=True``: then the old
        traverse is deleted first. Frames already staged by an interrupted
        upload are not sent again. ``progress(frames_sent, total)`` is called
        after each chunk.

        Args:
            frames: a ``.npy`` path (str or os.PathLike), NpyFile, numpy array
                or list of rows.
            positions: an N x 2 ``.npy`` path, array or list of (x, y) to store
                with the traverse.
            min_replicas: in a replica group, return once at least this many
                followers serve the new generation (the commit is then
                durable through a failover; docs/scaling.md).

        Rides through a failover (``Client(failover=...)``): a writer that
        goes away mid-upload is followed to the next one, the upload resumes
        from what that writer holds, and a commit the old writer lost is
        sent again.
        """
        f = as_frames(frames)
        deadline = time.monotonic() + self.failover
        attempt = 0
        while True:
            try:
                return self._upload_once(map_name, traverse, f, chunk_frames, wait, positions, progress, retries,
                                         replace, min_replicas, deadline)
            except DeltamapError as e:
                if not transient(e, self._t.answered_once) or time.monotonic() > deadline:
                    raise
                log.warning("upload of %s/%s: %s; resuming", map_name, traverse, e)
            time.sleep(min(4.0, 0.25 * (2 ** attempt)))
            attempt += 1

    def _upload_once(self, map_name: str, traverse: str, f: Any, chunk_frames: int, wait: bool, positions: Any,
                     progress: Optional[Progress], retries: int, replace: bool, min_replicas: int,
                     deadline: float) -> Json:
        st = self.map_status(map_name)
        existing = next((t for t in st.get("traverses", []) if t["name"] == traverse), None)
        if existing is not None:
            if self._same_frames(existing, f):
                log.info("traverse %s/%s already holds these %d frames; nothing sent", map_name, traverse, f.n)
                if positions is not None:
                    self.put_positions(map_name, traverse, positions)
                return self._settle(map_name, traverse, wait, min_replicas, deadline)
            if not replace:
                raise DeltamapError(409, "Conflict", self._differs(map_name, traverse, existing, f),
                                    url=self.base_url + "/v1/maps/%s/traverses/%s" % (self._q(map_name),
                                                                                     self._q(traverse)))
            self.delete_traverse(map_name, traverse)
            st = self._wait_settled(map_name)
        self._send_chunks(map_name, traverse, f, st, chunk_frames, progress, retries)
        self._t.json("POST", "/v1/maps/%s/traverses/%s/commit" % (self._q(map_name), self._q(traverse)))
        status = self._settle(map_name, traverse, wait, min_replicas, deadline)
        if positions is not None:
            self.put_positions(map_name, traverse, positions)
        return status

    def _settle(self, map_name: str, traverse: str, wait: bool, min_replicas: int, deadline: float) -> Json:
        """The map's status after a commit: built (wait), and served by
        min_replicas followers. A commit the writer lost before any follower
        served it is a 503 here, so the upload starts again."""
        if not wait and not min_replicas:
            return self.map_status(map_name)
        while True:
            s = self.wait_ready(map_name)
            if not any(t["name"] == traverse for t in s.get("traverses", [])):
                raise DeltamapError(503, "CommitLost", "the writer lost the commit of %s/%s" % (map_name, traverse),
                                    body=s, url=self.base_url)
            if min_replicas <= 0:
                return s
            if "replicas" not in s:
                raise DeltamapError(400, "NotAGroup", "min_replicas needs a replica group; %s reports no replicas "
                                    "(start deltamapd with --group)" % self.base_url, body=s, url=self.base_url)
            if s["replicas"] >= min_replicas:
                return s
            if time.monotonic() > deadline:
                raise TimeoutError("map %s generation %d has %d replicas, not %d"
                                   % (map_name, s["generation"], s["replicas"], min_replicas))
            time.sleep(0.2)

    @staticmethod
    def _same_frames(existing: Json, f: Any) -> bool:
        return ("frames_crc32" in existing and int(existing["frames"]) == f.n and hasattr(f, "crc32") and
                int(existing["frames_crc32"]) == f.crc32())

    @staticmethod
    def _differs(map_name: str, traverse: str, existing: Json, f: Any) -> str:
        if "frames_crc32" not in existing:
            why = "it was committed before the server kept a checksum, so it cannot be compared"
        else:
            why = "it holds %d frames with CRC-32 %08x, these are %d frames" % (
                existing["frames"], existing["frames_crc32"], f.n)
            if hasattr(f, "crc32"):
                why += " with CRC-32 %08x" % f.crc32()
        return "traverse %s/%s exists and %s; pass replace=True to replace it" % (map_name, traverse, why)

    def _send_chunks(self, map_name: str, traverse: str, f: Any, st: Json, chunk_frames: int,
                     progress: Optional[Progress], retries: int) -> None:
        start = 0
        for s in st.get("staging", []):
            if s["traverse"] == traverse:
                start = min(int(s["contiguous_frames"]), f.n)
        path = "/v1/maps/%s/traverses/%s/chunks" % (self._q(map_name), self._q(traverse))
        off = start
        while off < f.n:
            body, headers = f.raw(off, chunk_frames)
            n = int(headers["X-Shape"].split(",")[0])
            params = {"offset": off}
            with_retries(lambda: self._t.json("POST", path, params=params, body=body, headers=headers), retries)
            off += n
            if progress:
                progress(off, f.n)

    def delete_traverse(self, map_name: str, traverse: str) -> Json:
        """Deletes a committed traverse (the map is rebuilt without it) or a staged one."""
        return self._t.json("DELETE", "/v1/maps/%s/traverses/%s" % (self._q(map_name), self._q(traverse)))

    def put_positions(self, map_name: str, traverse: str, positions: Any) -> Json:
        """Stores N x 2 positions (a ``.npy`` path, an array or a list of (x, y)) for a committed traverse."""
        path = "/v1/maps/%s/traverses/%s/positions" % (self._q(map_name), self._q(traverse))
        if isinstance(positions, (str, bytes)) or hasattr(positions, "__fspath__"):
            with open(positions, "rb") as fh:
                return self._t.json("PUT", path, body=fh.read(), headers={"Content-Type": "application/x-npy"})
        if hasattr(positions, "tolist"):
            positions = positions.tolist()
        return self._t.json("PUT", path, {"positions": [list(map(float, p)) for p in positions]})

    # -- sessions --------------------------------------------------------
    def open_session(self, map_name: str, reopen: bool = True, **options: Any) -> Session:
        """Opens a session on a map and returns it (a context manager).

        Options (docs/api.md): ``sequence``, ``seqmatch_length``,
        ``candidates``, ``max_ratio``, ``search``, ``velocities``, ``lag``, ...
        With ``reopen`` (the default) a lost session is reopened by
        ``Session.post`` (see Session).
        """
        info = self._t.json("POST", "/v1/maps/%s/sessions" % self._q(map_name), options)
        return Session(self, info["session_id"], info, map_name=map_name, options=options, reopen=reopen)

    def post_frames(self, session: Union[Session, str], seq: int, frames: FramesLike, retries: int = 5,
                    backoff: float = 0.1) -> List[Json]:
        """Posts frames ``seq, seq+1, ...`` to a session; returns one answer per frame
        (plus revisions of earlier frames, marked ``"revised": true``, with the filter).

        Retries (lost connection, timeout, 429, 503) resend the same seq: the
        server answers a repeated batch from its record without applying it
        twice, so a retry never skips or duplicates frames. A gap raises
        DeltamapError 409 whose ``body["error"]["expected_seq"]`` says where to resume.
        """
        sid = session.id if isinstance(session, Session) else session
        f = as_frames(frames)
        body, headers = f.raw(0, f.n)
        path = "/v1/sessions/%s/frames" % self._q(sid)
        ans = with_retries(lambda: self._t.json("POST", path, params={"seq": seq}, body=body, headers=headers),
                           retries, backoff)
        return ans["frames"]

    def session_state(self, session_id: str) -> Json:
        """A session's state: next_seq, its options and the map generation it pinned."""
        return self._t.json("GET", "/v1/sessions/" + self._q(session_id))

    def close_session(self, session_id: str) -> Json:
        """Closes a session."""
        return self._t.json("DELETE", "/v1/sessions/" + self._q(session_id))

    # -- batch -----------------------------------------------------------
    def match(self, map_name: str, frames: FramesLike, seqmatch_length: Optional[int] = None,
              candidates: Optional[int] = None, causal: bool = False, ranked: bool = False,
              sequence: Optional[str] = None, as_array: bool = False) -> Any:
        """Matches a whole query traverse in one request.

        Returns one answer per frame (a list of dicts), or with ``as_array``
        an N x 6 float64 numpy array with the columns MATCH_COLUMNS (-1 where
        a frame has no match; a list of rows without numpy).

        Args:
            sequence: ``"filter"`` or ``"seqmatch"`` (default: the map's;
                SeqMatch when one of its own parameters is given).
            seqmatch_length: SeqMatch's Ls (1: single-frame matching).
            causal: SeqMatch diagonals end at the frame, as in a session.
            ranked: add each frame's top-K candidates (``"ranked"``).
        """
        f = as_frames(frames)
        body, headers = f.raw(0, f.n)
        params: Json = {}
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
        path = "/v1/maps/%s/match" % self._q(map_name)
        if as_array:
            return decode_npy(self._t.npy(path, body, headers, params))
        return self._t.json("POST", path, params=params, body=body, headers=headers)["frames"]

    def distances(self, map_name: str, frames: FramesLike, traverse: Optional[str] = None) -> Any:
        """Cosine distances of a query traverse's descriptors to one reference
        traverse (default: the map's first): a query frames x reference frames
        float32 numpy array, NaN at boundary frames (a list of rows without numpy)."""
        f = as_frames(frames)
        body, headers = f.raw(0, f.n)
        params = {"traverse": traverse} if traverse is not None else None
        return decode_npy(self._t.npy("/v1/maps/%s/distances" % self._q(map_name), body, headers, params))

    # -- probes ----------------------------------------------------------
    def ready(self) -> bool:
        """True when the server answers /readyz with 200 (its maps are loaded)."""
        status, _, _ = self._t.request("GET", "/readyz")
        return status == 200

    def version(self) -> Json:
        """The server's /version."""
        return self._t.json("GET", "/version")


def has_numpy() -> bool:
    """True when answers can be numpy arrays."""
    return numpy_available()


__all__: Sequence[str] = ("Client", "MATCH_COLUMNS", "PathLike", "has_numpy")
