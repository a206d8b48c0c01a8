"""deltamap_client: the Python client of deltamapd (visual place recognition
with delta descriptors).

Standard library only; numpy is used when it is installed (arrays in, and
answers as arrays with ``as_array=True`` and ``distances()``), never
required. Frames may be a ``.npy`` path (str or os.PathLike), an NpyFile
(sliced lazily), a numpy array or a list of rows::

    from deltamap_client import Client, NpyFile
    with Client("http://127.0.0.1:8080") as c:
        c.create_map("nordland", dim=2048, delta_length=4)
        c.upload_traverse("nordland", "summer", "summer_pixels_u8.npy")  # resumable, idempotent, waits for the build
        winter = NpyFile("winter_pixels_u8.npy")
        with c.open_session("nordland") as s:
            for seq in range(0, len(winter), 10):
                for frame in s.post(winter.slice(seq, 10)):  # retried with the same seq if the link drops
                    print(frame["seq"], frame["status"], frame["match"])

Every failed request raises DeltamapError (``status``, ``code``,
``message``, ``url``); an unreachable server raises its subclass
DeltamapConnectionError (status 0, the cause chained).
"""

from .client import MATCH_COLUMNS, Client, has_numpy
from .errors import DeltamapConnectionError, DeltamapError
from .npy import FrameSlice, NpyFile, read_npy_header
from .session import Session

__all__ = ["Client", "DeltamapConnectionError", "DeltamapError", "FrameSlice", "MATCH_COLUMNS", "NpyFile",
           "Session", "has_numpy", "read_npy_header", "__version__"]
__version__ = "0.2.0"
