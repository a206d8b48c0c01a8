"""The exceptions the client raises."""

from __future__ import annotations

from typing import Any, Dict, Optional


class DeltamapError(Exception):
    """A request that failed: a non-2xx answer, or no answer at all.

    Attributes:
        status: the HTTP status (0 when the server could not be reached).
        code: the server's error code, e.g. ``"NotFound"``, ``"Unprocessable"``
            (``"Unreachable"`` when there was no answer).
        message: what was wrong, in the server's words.
        request_id: the server's request id, for its log (None if unknown).
        body: the whole JSON error body (``body["error"]`` may carry more,
            e.g. ``expected_seq`` for a 409 on a session).
        url: the URL of the request.
    """

    def __init__(self, status: int, code: str, message: str, request_id: Optional[str] = None,
                 body: Optional[Dict[str, Any]] = None, url: str = "") -> None:
        where = " (%s)" % url if url else ""
        super().__init__("HTTP %d %s: %s%s" % (status, code, message, where) if status else
                         "%s: %s%s" % (code, message, where))
        self.status = status
        self.code = code
        self.message = message
        self.request_id = request_id
        self.body = body or {}
        self.url = url


class DeltamapConnectionError(DeltamapError, ConnectionError):
    """The server could not be reached or the connection broke (status 0).

    The underlying ``OSError`` or ``http.client.HTTPException`` is the
    exception's ``__cause__``; ``url`` names what was being requested.
    """

    def __init__(self, url: str, cause: BaseException) -> None:
        super().__init__(0, "Unreachable", "%s: %s" % (type(cause).__name__, cause), url=url)
