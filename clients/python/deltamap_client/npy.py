"""Frames in and arrays out: ``.npy`` files read lazily without numpy, frame
sources sliced into request bodies, and ``.npy`` answers decoded."""

from __future__ import annotations

import array
import ast
import io
import os
import struct
import sys
import zlib
from typing import Any, List, Optional, Sequence, Tuple, Union

try:  # optional: arrays in and out when it is installed
    import numpy as _np
except ImportError:  # pragma: no cover - exercised when numpy is absent
    _np = None

PathLike = Union[str, os.PathLike]
Headers = dict

_ITEM_SIZE = {"u1": 1, "i1": 1, "f2": 2, "f4": 4, "f8": 8}


def _read_header(f: Any, what: str) -> Tuple[dict, int]:
    """The header dict of the ``.npy`` read from ``f`` and its data offset."""
    magic = f.read(8)
    if magic[:6] != b"\x93NUMPY":
        raise ValueError("%s is not a .npy file" % what)
    if magic[6] == 1:
        (hlen,) = struct.unpack("<H", f.read(2))
        offset = 10 + hlen
    else:
        (hlen,) = struct.unpack("<I", f.read(4))
        offset = 12 + hlen
    return ast.literal_eval(f.read(hlen).decode("latin1")), offset


def read_npy_header(path: PathLike) -> Tuple[str, Tuple[int, ...], int]:
    """Reads a ``.npy`` file's header without numpy.

    Returns ``(descr, shape, data_offset)``, e.g. ``("<f4", (3576, 2048), 128)``.
    Raises ValueError for a file that is not a 2-D, C-order ``.npy``.
    """
    with open(path, "rb") as f:
        header, offset = _read_header(f, os.fspath(path))
    if header.get("fortran_order"):
        raise ValueError("%s: fortran-order arrays are not supported" % os.fspath(path))
    shape = tuple(header["shape"])
    if len(shape) != 2:
        raise ValueError("%s: expected a 2-D array (frames, dim), got shape %r" % (os.fspath(path), shape))
    return header["descr"], shape, offset


def _as_float32_bytes(raw: bytes, descr: str) -> bytes:
    """Little-endian float32 bytes of raw values of dtype ``descr`` (no numpy)."""
    kind = descr[1:]
    swap = descr[0] == ">" or (descr[0] == "=" and sys.byteorder == "big")
    if kind == "f4" and not swap and sys.byteorder == "little":
        return raw
    if kind in ("u1", "i1"):
        vals: Any = array.array("f", array.array("B" if kind == "u1" else "b", raw))
    elif kind == "f2":
        vals = array.array("f", struct.unpack("%s%de" % (">" if swap else "<", len(raw) // 2), raw))
        swap = False
    else:
        src = array.array("f" if kind == "f4" else "d", raw)
        if swap:
            src.byteswap()
            swap = False
        vals = array.array("f", src)
    if sys.byteorder == "big":
        vals.byteswap()
    return vals.tobytes()


class Frames:
    """Frames from a ``.npy`` path, a numpy array or a list of rows.

    ``raw(start, count)`` gives the body and headers of a request carrying
    rows ``[start, start + count)``; ``crc32()`` the CRC-32 of all rows as
    float32 little-endian, as the server keeps it (``frames_crc32``).
    """

    def __init__(self, frames: Any) -> None:
        self._path: Optional[str] = None
        self._array: Any = None
        self._rows: Optional[List[List[float]]] = None
        if isinstance(frames, (str, os.PathLike)):
            self._path = os.fspath(frames)
            self.descr, shape, self._offset = read_npy_header(self._path)
            self.n, self.dim = shape
            item = _ITEM_SIZE.get(self.descr[1:])
            if item is None:
                raise ValueError("%s: unsupported dtype %s" % (self._path, self.descr))
            self._item = item
        elif _np is not None and isinstance(frames, _np.ndarray):
            if frames.ndim != 2:
                raise ValueError("frames must be 2-D (frames, dim), got shape %r" % (frames.shape,))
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

    def _bytes(self, start: int, count: int) -> bytes:
        if self._path is not None:
            with open(self._path, "rb") as f:
                f.seek(self._offset + start * self.dim * self._item)
                return f.read(count * self.dim * self._item)
        if self._array is not None:
            return self._array[start:start + count].tobytes()
        assert self._rows is not None
        flat = [v for r in self._rows[start:start + count] for v in r]
        return struct.pack("<%df" % len(flat), *flat)

    def raw(self, start: int, count: int) -> Tuple[bytes, Headers]:
        """(body, headers) of a request carrying rows ``[start, start + count)``."""
        count = max(0, min(count, self.n - start))
        body = self._bytes(start, count)
        return body, {"X-Shape": "%d,%d" % (count, self.dim), "X-Dtype": self.descr,
                      "Content-Type": "application/octet-stream"}

    def crc32(self, block_rows: int = 4096) -> int:
        """CRC-32 of every row as float32 little-endian (the server's ``frames_crc32``)."""
        crc = 0
        for start in range(0, self.n, block_rows):
            count = min(block_rows, self.n - start)
            if self._array is not None:
                block = _np.ascontiguousarray(self._array[start:start + count], dtype="<f4").tobytes()
            else:
                block = _as_float32_bytes(self._bytes(start, count), self.descr)
            crc = zlib.crc32(block, crc)
        return crc & 0xFFFFFFFF


class FrameSlice:
    """Rows ``[start, start + count)`` of another frame source (see NpyFile.slice)."""

    def __init__(self, src: Frames, start: int, count: int) -> None:
        self._src = src
        self.start = start
        self.n = max(0, min(count, src.n - start))
        self.dim = src.dim
        self.descr = src.descr

    def raw(self, start: int, count: int) -> Tuple[bytes, Headers]:
        """(body, headers) of rows ``[start, start + count)`` of the slice."""
        return self._src.raw(self.start + start, max(0, min(count, self.n - start)))


class NpyFile:
    """A ``.npy`` file of frames, read lazily in slices, without numpy::

        winter = NpyFile("winter.npy")
        for seq in range(0, len(winter), 10):
            session.post(winter.slice(seq, 10))
    """

    def __init__(self, path: PathLike) -> None:
        self._f = Frames(path)
        self.path = os.fspath(path)
        self.dim: int = self._f.dim
        self.dtype: str = self._f.descr

    def __len__(self) -> int:
        return self._f.n

    def slice(self, start: int, count: int) -> FrameSlice:
        """Rows ``[start, start + count)`` (fewer at the end of the file)."""
        return FrameSlice(self._f, start, count)

    def frames(self) -> Frames:
        """The whole file as a frame source."""
        return self._f


FramesLike = Union[PathLike, NpyFile, FrameSlice, Frames, Sequence[Sequence[float]], Any]


def as_frames(frames: FramesLike) -> Union[Frames, FrameSlice]:
    """Any accepted frames argument as a source with ``raw()`` and ``n``."""
    if isinstance(frames, NpyFile):
        return frames.frames()
    if isinstance(frames, (Frames, FrameSlice)):
        return frames
    return Frames(frames)


def decode_npy(data: bytes) -> Any:
    """A ``.npy`` answer as a numpy array, or, without numpy, as a list of rows."""
    if _np is not None:
        return _np.load(io.BytesIO(data), allow_pickle=False)
    header, offset = _read_header(io.BytesIO(data), "the answer")
    rows, cols = header["shape"]
    code = {"<f4": "f", "<f8": "d"}[header["descr"]]
    vals = array.array(code, data[offset:offset + rows * cols * array.array(code).itemsize])
    if sys.byteorder == "big":
        vals.byteswap()
    return [list(vals[r * cols:(r + 1) * cols]) for r in range(rows)]


def numpy_available() -> bool:
    """True when numpy is installed (answers can be arrays)."""
    return _np is not None
