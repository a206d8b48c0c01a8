"""A vehicle's session: numbered batches of frames, answered as they arrive."""

from __future__ import annotations

import logging
from types import TracebackType
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Type

from .errors import DeltamapError
from .npy import FramesLike, as_frames

if TYPE_CHECKING:  # pragma: no cover - the import would be circular at run time
    from .client import Client

#: Statuses on which a session is reopened (docs/scaling.md, "Client
#: contract"): the session is gone (404: its node restarted, or it expired;
#: 410: it was closed or evicted), or the proxy cannot reach its node (502,
#: 503, 504).
REOPEN_STATUS = (404, 410, 502, 503, 504)

log = logging.getLogger("deltamap_client")


class Session:
    """An open session on a map (``Client.open_session``).

    ``post()`` numbers the batches itself (``next_seq``). As a context
    manager the session is closed on exit::

        with client.open_session("nordland") as s:
            for seq in range(0, len(winter), 10):
                answers = s.post(winter.slice(seq, 10))

    When the session is lost (404, or 502/503/504 once retries are spent:
    its node restarted or is gone behind a proxy), ``post()`` opens a new
    session on the same map with the same options, resends the batch there
    from seq 0 and logs a warning on the ``deltamap_client`` logger. The
    answers keep this object's numbering (``seq`` and ``centre`` count from
    the first frame ever posted); the new session warms up again (its first
    L - 1 frames answer ``warming_up``). ``reopens`` counts how often.
    """

    def __init__(self, client: "Client", session_id: str, info: Dict[str, Any],
                 map_name: Optional[str] = None, options: Optional[Dict[str, Any]] = None,
                 reopen: bool = True) -> None:
        self.client = client
        self.id: str = session_id
        self.info: Dict[str, Any] = info
        self.next_seq: int = 0
        self.map: Optional[str] = map_name if map_name is not None else info.get("map")
        self.options: Dict[str, Any] = dict(options or {})
        self.reopen: bool = reopen
        self.reopens: int = 0
        self._base: int = 0  # this object's seq of the current server session's seq 0

    def post(self, frames: FramesLike, retries: int = 5) -> List[Dict[str, Any]]:
        """Posts the next batch; returns its frames' answers (see Client.post_frames)."""
        f = as_frames(frames)
        try:
            out = self.client.post_frames(self.id, self.next_seq - self._base, f, retries=retries)
        except DeltamapError as e:
            if not self.reopen or self.map is None or e.status not in REOPEN_STATUS:
                raise
            self._reopen(e)
            out = self.client.post_frames(self.id, 0, f, retries=retries)
        self.next_seq += f.n
        return [self._shift(a) for a in out] if self._base else out

    def _reopen(self, cause: DeltamapError) -> None:
        old = self.id
        fresh = self.client.open_session(self.map or "", reopen=False, **self.options)
        self.id, self.info = fresh.id, fresh.info
        self._base = self.next_seq
        self.reopens += 1
        log.warning("session %s answered %d (%s); reopened as %s on map %s, resending from frame %d",
                    old, cause.status, cause, self.id, self.map, self.next_seq)

    def _shift(self, answer: Dict[str, Any]) -> Dict[str, Any]:
        a = dict(answer)
        a["seq"] = a["seq"] + self._base
        if a.get("centre", -1) >= 0:
            a["centre"] = a["centre"] + self._base
        return a

    def state(self) -> Dict[str, Any]:
        """The session's state on the server (next_seq, options, ...)."""
        return self.client.session_state(self.id)

    def close(self) -> None:
        """Closes the session on the server."""
        self.client.close_session(self.id)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]], exc: Optional[BaseException],
                 tb: Optional[TracebackType]) -> None:
        """Closes the session; a session already gone (404) is fine, and a
        failure to close never hides the exception that ended the block."""
        try:
            self.close()
        except DeltamapError as e:
            if e.status != 404 and exc_type is None:
                raise
