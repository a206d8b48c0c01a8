"""One keep-alive HTTP(S) connection to a deltamapd, with bounded retries."""

from __future__ import annotations

import http.client
import json
import ssl
import time
import urllib.parse
from typing import Any, Callable, Dict, Optional, Tuple, TypeVar

from .errors import DeltamapConnectionError, DeltamapError

T = TypeVar("T")

RETRY_STATUS = (429, 503)
#: What a writer's restart or a replica group's failover looks like: the
#: proxy cannot reach it (502, 503, 504), the server sheds load (429), or a
#: group member has no writer yet (409 saying so).
FAILOVER_STATUS = (429, 502, 503, 504)


def transient(e: DeltamapError, answered_once: bool = True) -> bool:
    """Whether waiting and sending again can help (a failover in progress).
    A connection failure counts only once some server has answered: before
    that it is a wrong URL or a server that is not up, said at once."""
    return ((e.status == 0 and answered_once) or e.status in FAILOVER_STATUS or
            (e.status == 409 and "no writer is elected" in (e.message or "")))


class Transport:
    """Requests over one connection; reconnects once for a stale keep-alive
    connection and raises DeltamapConnectionError when the server cannot be
    reached (the cause and the URL in the message). A 409 from a replica
    group's member naming its writer (``X-Deltamap-Writer: HOST:PORT``) is
    sent again to that writer, and later requests go there too, until it
    cannot be reached: then back to the base URL."""

    def __init__(self, base_url: str, api_key: Optional[str], timeout: float,
                 ssl_context: Optional[ssl.SSLContext]) -> None:
        u = urllib.parse.urlsplit(base_url if "://" in base_url else "http://" + base_url)
        if u.scheme not in ("http", "https"):
            raise ValueError("only http:// and https:// URLs are supported, got %r" % base_url)
        self.scheme = u.scheme
        self.host = u.hostname or "127.0.0.1"
        self.port = u.port or (443 if u.scheme == "https" else 80)
        self.base_url = "%s://%s:%d" % (self.scheme, self.host, self.port)
        self.base_host, self.base_port = self.host, self.port
        self.api_key = api_key
        self.timeout = timeout
        self.ssl_context = ssl_context
        self._conn: Optional[http.client.HTTPConnection] = None
        self.answered_once = False

    def _connect(self) -> http.client.HTTPConnection:
        if self.scheme == "https":
            return http.client.HTTPSConnection(self.host, self.port, timeout=self.timeout,
                                               context=self.ssl_context or ssl.create_default_context())
        return http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)

    def request(self, method: str, path: str, body: Optional[bytes] = None, headers: Optional[Dict[str, str]] = None,
                params: Optional[Dict[str, Any]] = None,
                accept: str = "application/json") -> Tuple[int, bytes, http.client.HTTPResponse]:
        """(status, body, response) of one request."""
        if params:
            path += "?" + urllib.parse.urlencode(params)
        h = {"Accept": accept}
        if self.api_key:
            h["Authorization"] = "Bearer " + self.api_key
        h.update(headers or {})
        for _hop in range(3):
            try:
                status, data, r = self._request_here(method, path, body, h)
                self.answered_once = True
            except DeltamapConnectionError:
                if (self.host, self.port) != (self.base_host, self.base_port):
                    self.host, self.port = self.base_host, self.base_port  # the writer it followed is gone
                raise
            writer = r.getheader("X-Deltamap-Writer", "") if status == 409 else ""
            host, _, port = writer.rpartition(":")
            if not host or not port.isdigit() or (host, int(port)) == (self.host, self.port):
                return status, data, r
            self.close()
            self.host, self.port = host, int(port)
        return status, data, r

    def _request_here(self, method: str, path: str, body: Optional[bytes],
                      h: Dict[str, str]) -> Tuple[int, bytes, http.client.HTTPResponse]:
        for attempt in (0, 1):
            fresh = self._conn is None
            if fresh:
                self._conn = self._connect()
            try:
                self._conn.request(method, path, body=body, headers=h)
                r = self._conn.getresponse()
                data = r.read()
                if r.getheader("Connection", "").lower() == "close":
                    self.close()
                return r.status, data, r
            except (http.client.HTTPException, OSError) as e:
                self.close()
                if fresh or attempt == 1:
                    raise DeltamapConnectionError("%s://%s:%d%s" % (self.scheme, self.host, self.port, path), e) from e
        raise AssertionError("unreachable")

    def json(self, method: str, path: str, obj: Any = None, params: Optional[Dict[str, Any]] = None,
             body: Optional[bytes] = None, headers: Optional[Dict[str, str]] = None) -> Dict[str, Any]:
        """The JSON answer of a request; DeltamapError for a non-2xx status."""
        if obj is not None:
            body = json.dumps(obj).encode()
            headers = dict(headers or {}, **{"Content-Type": "application/json"})
        status, data, resp = self.request(method, path, body, headers, params)
        if not 200 <= status < 300:
            raise self.error(status, data, resp, path)
        return json.loads(data.decode()) if data else {}

    def npy(self, path: str, body: bytes, headers: Dict[str, str], params: Optional[Dict[str, Any]] = None) -> bytes:
        """The ``.npy`` answer of a POST; DeltamapError for a non-2xx status."""
        status, data, resp = self.request("POST", path, body, headers, params, accept="application/x-npy")
        if not 200 <= status < 300:
            raise self.error(status, data, resp, path)
        return data

    def error(self, status: int, data: bytes, resp: http.client.HTTPResponse, path: str) -> DeltamapError:
        """The DeltamapError of a non-2xx answer (the server's JSON error when it sent one)."""
        url = self.base_url + path
        try:
            whole = json.loads(data.decode())
            e = whole["error"]
            return DeltamapError(status, e.get("code", ""), e.get("message", ""), e.get("request_id"), whole, url)
        except (ValueError, KeyError, TypeError):
            return DeltamapError(status, "", data[:300].decode("latin1"), resp.getheader("X-Request-Id"), url=url)

    def close(self) -> None:
        """Closes the connection (the next request opens a new one)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None


def riding(fn: Callable[[], T], patience: float, transport: Optional["Transport"] = None, backoff: float = 0.1) -> T:
    """fn() sent again through a failover (``transient`` errors) with
    exponential backoff (at most 2 s apart) for up to ``patience`` seconds."""
    deadline = time.monotonic() + patience
    attempt = 0
    while True:
        try:
            return fn()
        except DeltamapError as e:
            if not transient(e, transport is None or transport.answered_once) or time.monotonic() > deadline:
                raise
        time.sleep(min(2.0, backoff * (2 ** attempt)))
        attempt += 1


def with_retries(fn: Callable[[], T], retries: int, backoff: float = 0.1) -> T:
    """fn() retried on 429/503 and on connection failures, with exponential backoff."""
    for attempt in range(retries + 1):
        try:
            return fn()
        except DeltamapError as e:
            if (e.status not in RETRY_STATUS and e.status != 0) or attempt == retries:
                raise
        time.sleep(backoff * (2 ** attempt))
    raise AssertionError("unreachable")
