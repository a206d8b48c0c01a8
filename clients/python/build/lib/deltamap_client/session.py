"""A vehicle's session: numbered batches of frames, answered as they arrive."""

from __future__ import annotations

from types import TracebackType
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Type

from .errors import DeltamapError
from .npy import FramesLike, as_frames

if TYPE_CHECKING:  # pragma: no cover - the import would be circular at run time
    from .client import Client


class Session:
    """An open session on a map (``Client.open_session``).

    ``post()`` numbers the batches itself (``next_seq``). As a context
    manager the session is closed on exit::

        with client.open_session("nordland") as s:
            for seq in range(0, len(winter), 10):
                answers = s.post(winter.slice(seq, 10))
    """

    def __init__(self, client: "Client", session_id: str, info: Dict[str, Any]) -> None:
        self.client = client
        self.id: str = session_id
        self.info: Dict[str, Any] = info
        self.next_seq: int = 0

    def post(self, frames: FramesLike, retries: int = 5) -> List[Dict[str, Any]]:
        """Posts the next batch; returns its frames' answers (see Client.post_frames)."""
        f = as_frames(frames)
        out = self.client.post_frames(self.id, self.next_seq, f, retries=retries)
        self.next_seq += f.n
        return out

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
