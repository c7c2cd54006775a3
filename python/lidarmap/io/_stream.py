"""Streamed, bounded reading of log files: every reader goes through here.

A log is read as a stream of bytes, decompressed on the fly when it starts with the gzip
magic (several gzip members are read one after the other), never inflated whole in memory.
Three limits (:class:`ReadLimits`) stop a damaged or hostile file (a "zip bomb", a 3 GB
line) with a :class:`~lidarmap.errors.LogLimitError` naming the file and the limit, instead
of a MemoryError:

* ``max_line_bytes`` -- one line of a text log (CARMEN, BreezySLAM, X4, TUM, relations);
* ``max_chunk_bytes`` -- one chunk of a lidarmap log (``.lmlog``);
* ``max_total_bytes`` -- everything read from one file, after decompression.

Raise them for a genuine larger file with ``limits=ReadLimits(...)`` where a reader takes
it, for a whole block of code with ``with lidarmap.io.read_limits(max_total_bytes=...):``,
or on the command line (``lidarmap replay --max-log-bytes 16G``).

Only regular files are read: a directory, a FIFO or a device raises OSError at once (a
FIFO would otherwise block the reader until something writes to it).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import errno
import io
import os
import stat
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional, Union

from ..errors import ArgumentError, ArgumentTypeError, LogFormatError, LogLimitError

__all__ = ["ReadLimits", "read_limits", "current_limits", "open_regular", "ByteSource", "parse_size"]

_GZIP_MAGIC = b"\x1f\x8b"
_BLOCK = 1 << 16


@dataclass(frozen=True)
class ReadLimits:
    """Limits on what one log file may make a reader hold, in bytes (after decompression).

    max_line_bytes : longest line of a text log (default 16 MiB; a CARMEN line of 361
        beams is about 4 kB, an X4 line of 3600 ranges about 30 kB).
    max_chunk_bytes : largest chunk of a lidarmap log (default 512 MiB; lidarmap's
        writer makes chunks of at most 64 MiB).
    max_total_bytes : everything one file decompresses to (default 8 GiB).
    """

    max_line_bytes: int = 16 << 20
    max_chunk_bytes: int = 512 << 20
    max_total_bytes: int = 8 << 30

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ArgumentTypeError(f"ReadLimits.{f.name} must be a whole number of bytes, got {v!r}")
            if v < 1:
                raise ArgumentError(f"ReadLimits.{f.name} must be >= 1 byte, got {v}")


_LIMITS: contextvars.ContextVar[ReadLimits] = contextvars.ContextVar("lidarmap_read_limits", default=ReadLimits())


def current_limits(limits: Optional[ReadLimits] = None) -> ReadLimits:
    """``limits`` if given, else the limits in force (see :func:`read_limits`)."""
    if limits is None:
        return _LIMITS.get()
    if not isinstance(limits, ReadLimits):
        raise ArgumentTypeError(f"limits must be a lidarmap.io.ReadLimits, got {type(limits).__name__}")
    return limits


@contextlib.contextmanager
def read_limits(**changes: int) -> Iterator[ReadLimits]:
    """Change the reading limits for the code inside ``with`` (this thread or task only)::

    with lidarmap.io.read_limits(max_total_bytes=32 << 30):
        log = lidarmap.io.read_log("huge.clf.gz")
    """
    unknown = set(changes) - {f.name for f in dataclasses.fields(ReadLimits)}
    if unknown:
        raise ArgumentError(
            f"unknown reading limit(s) {sorted(unknown)}; known: {[f.name for f in dataclasses.fields(ReadLimits)]}"
        )
    token = _LIMITS.set(dataclasses.replace(_LIMITS.get(), **changes))
    try:
        yield _LIMITS.get()
    finally:
        _LIMITS.reset(token)


_SIZE_SUFFIXES = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def parse_size(text: str) -> int:
    """A byte count from ``"4096"``, ``"512K"``, ``"64M"``, ``"16G"`` (binary units; a
    trailing ``B``/``iB`` is allowed). Raises ArgumentError."""
    s = str(text).strip().upper().replace("IB", "").rstrip("B")
    unit = s[-1:] if s[-1:] in _SIZE_SUFFIXES and s[-1:] != "" and not s[-1:].isdigit() else ""
    number = s[: len(s) - len(unit)]
    try:
        value = float(number)
    except ValueError:
        raise ArgumentError(f"not a size in bytes: {text!r} (e.g. 4096, 512K, 64M, 16G)") from None
    if not (value >= 1) or value != value or value == float("inf"):
        raise ArgumentError(f"a size must be at least 1 byte, got {text!r}")
    return int(value * _SIZE_SUFFIXES[unit])


def open_regular(path: Union[str, "os.PathLike[str]"], what: str = "log file"):
    """Open ``path`` for binary reading if it is a regular file; a missing file raises
    FileNotFoundError, a directory IsADirectoryError, a FIFO, socket or device OSError --
    each naming the path -- before anything could block."""
    p = Path(os.fspath(path))
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, f"{what} not found", str(p)) from None
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, f"{what} is a directory, not a file", str(p))
    if not stat.S_ISREG(st.st_mode):
        raise OSError(errno.EINVAL, f"{what} is not a regular file (a FIFO, socket or device)", str(p))
    return open(p, "rb")


class ByteSource:
    """The bytes of a file, decompressed on the fly if it is gzip, with the total limit.

    ``read(n)`` returns up to n bytes, b"" at the end. A gzip stream that stops inside a
    member (a file cut short, e.g. by a crash) ends the data quietly and sets
    ``truncated``; corrupt gzip data raises LogFormatError, or with ``tolerate_corrupt``
    ends the data and keeps the message in ``corrupt``.
    """

    def __init__(
        self, path, limits: Optional[ReadLimits] = None, *, what: str = "log file", tolerate_corrupt: bool = False
    ):
        self.path = Path(os.fspath(path))
        self.limits = current_limits(limits)
        self._fh = open_regular(self.path, what)
        head = self._fh.read(2)
        self._fh.seek(0)
        self.gzip = head == _GZIP_MAGIC
        self._d = zlib.decompressobj(wbits=31) if self.gzip else None
        self._pending = b""  # compressed input not yet given to the decompressor
        self._member_started = False
        self.total = 0  # bytes delivered
        self.truncated = False
        self.corrupt: Optional[str] = None
        self._tolerate = tolerate_corrupt
        self._eof = False

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "ByteSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _deliver(self, data: bytes) -> bytes:
        if self.total + len(data) > self.limits.max_total_bytes:
            raise LogLimitError(
                self.path,
                None,
                f"holds more than {self.limits.max_total_bytes} bytes{' once decompressed' if self.gzip else ''} "
                f"(the limit max_total_bytes): a damaged or hostile file, or raise the limit if it is genuine "
                f"(lidarmap.io.read_limits(max_total_bytes=...), or --max-log-bytes on the command line)",
            )
        self.total += len(data)
        return data

    def read(self, n: int) -> bytes:
        if self._eof or n <= 0:
            return b""
        if not self.gzip:
            data = self._fh.read(n)
            if not data:
                self._eof = True
            return self._deliver(data)
        while True:
            if self._d.eof:  # a member ended: another may follow
                rest = self._d.unused_data + self._pending
                self._pending = b""
                if not rest:
                    rest = self._fh.read(_BLOCK)
                    if not rest:
                        self._eof = True
                        return b""
                self._d = zlib.decompressobj(wbits=31)
                self._member_started = False
                self._pending = rest
            if not self._pending:
                self._pending = self._fh.read(_BLOCK)
                if not self._pending:  # the file ends inside a member: cut short
                    self.truncated = self._member_started or self.total > 0
                    self._eof = True
                    return b""
            try:
                out = self._d.decompress(self._pending, n)
            except zlib.error as exc:
                msg = f"corrupt gzip data after {self.total} decompressed bytes ({exc})"
                if self._tolerate:
                    self.corrupt = msg
                    self._eof = True
                    return b""
                raise LogFormatError(self.path, None, msg) from exc
            self._member_started = True
            self._pending = self._d.unconsumed_tail
            if out:
                return self._deliver(out)


class _Raw(io.RawIOBase):
    """A ByteSource as a raw stream, so that io.BufferedReader can split lines in C."""

    def __init__(self, src: ByteSource):
        self._src = src

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        data = self._src.read(len(b))
        b[: len(data)] = data
        return len(data)


def iter_lines(path, limits: Optional[ReadLimits] = None, what: str = "log file") -> Iterator[tuple[int, bytes]]:
    """``(line_number, raw_line)`` for every line (without its end of line), streamed.

    A line longer than ``max_line_bytes`` raises LogLimitError with its line number; a
    gzip stream cut short raises LogFormatError naming the first line not read.
    """
    with ByteSource(path, limits, what=what) as src:
        cap = src.limits.max_line_bytes
        reader = io.BufferedReader(_Raw(src), buffer_size=_BLOCK)
        lineno = 0
        while True:
            raw = reader.readline(cap + 2)  # the line, its \r\n, and one byte to see it is too long
            if not raw:
                break
            ended = raw.endswith(b"\n")
            body = raw.rstrip(b"\r\n") if ended else raw
            if len(body) > cap:
                raise LogLimitError(
                    src.path,
                    lineno + 1,
                    f"line longer than {cap} bytes (the limit max_line_bytes): a damaged file, or "
                    "raise the limit if it is genuine (lidarmap.io.read_limits(max_line_bytes=...), "
                    "or --max-line-bytes on the command line)",
                )
            if not ended and src.truncated:
                break  # a partial last line of a cut gzip stream: reported below
            lineno += 1
            yield lineno, body
        if src.truncated:
            raise LogFormatError(src.path, lineno + 1, "truncated or corrupt gzip data: the file is cut short")
