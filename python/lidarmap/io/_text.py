"""Line-oriented reading of text logs, plain or gzip-compressed, with errors that name file and line."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from ..errors import LogFormatError
from ._stream import ReadLimits, iter_lines, open_regular

__all__ = [
    "LogFormatError",
    "MAX_ABS_COORDINATE",
    "MAX_ABS_TIME",
    "check_coordinates",
    "check_stamp",
    "is_gzip",
    "numbers",
    "read_lines",
    "readings",
]

MAX_ABS_TIME = 1e12  # s: beyond +-31,700 years a stamp is no time on any clock
MAX_ABS_COORDINATE = 1e9  # m (and rad): no pose of a robot is farther out
MAX_READING = 1e6  # m: no range sensor reports more; larger readings are no-returns

_GZIP_MAGIC = b"\x1f\x8b"


def is_gzip(path) -> bool:
    """True when the file starts with the gzip magic bytes 1f 8b (whatever its name)."""
    with open_regular(path) as fh:
        return fh.read(2) == _GZIP_MAGIC


def read_lines(path, limits: ReadLimits | None = None) -> Iterator[tuple[int, str]]:
    """Yield ``(line_number, text)`` for every line of a text file, gzip or not, streamed.

    Compression is detected by the magic bytes, not the name. A truncated or corrupt
    gzip stream raises LogFormatError naming the last line read; a line or a file beyond
    the reading limits (:class:`~lidarmap.io.ReadLimits`) raises LogLimitError; undecodable
    bytes are replaced (U+FFFD) so that they fail later as a non-numeric token with a line
    number. A missing file raises FileNotFoundError, a directory or FIFO OSError.
    """
    for lineno, raw in iter_lines(Path(os.fspath(path)), limits):
        yield lineno, raw.decode("utf-8", errors="replace")


def numbers(tokens: Sequence[str], path, lineno: int, what: str, first: int = 1) -> np.ndarray:
    """Parse tokens as finite float64 numbers, or raise LogFormatError naming the bad token
    (numbered from ``first``)."""
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        for k, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise LogFormatError(path, lineno, f"{what}: token {k + first} ({tok!r}) is not a number") from None
        raise  # pragma: no cover - numpy refused a list that float() accepts
    if not np.isfinite(values).all():
        k = int(np.argmax(~np.isfinite(values)))
        raise LogFormatError(path, lineno, f"{what}: token {k + first} ({tokens[k]!r}) is not finite")
    return values


def check_stamp(t: float, path, lineno: int, what: str) -> float:
    """A time stamp (s) that must be finite and within +-MAX_ABS_TIME, else LogFormatError."""
    if not (abs(t) <= MAX_ABS_TIME):
        raise LogFormatError(path, lineno, f"{what}: the time stamp {t!r} s is not a finite time within +-1e12 s")
    return t


def check_coordinates(v: np.ndarray, path, lineno: int, what: str) -> np.ndarray:
    """Pose values (m, rad) that must lie within +-MAX_ABS_COORDINATE, else LogFormatError."""
    bad = ~(np.abs(v) <= MAX_ABS_COORDINATE)
    if bad.any():
        k = int(np.argmax(bad))
        raise LogFormatError(path, lineno, f"{what}: pose value {k + 1} ({v[k]!r}) is beyond +-1e9 (m or rad)")
    return v


def readings(tokens: Sequence[str], path, lineno: int, what: str, first: int = 1) -> tuple[np.ndarray, int]:
    """Range readings (m): numbers, of which the non-finite ones and those above
    MAX_READING become no-returns (0.0); returns the array and how many were so replaced.
    A token that is not a number at all raises LogFormatError."""
    try:
        r = np.array(tokens, dtype=np.float64)
    except ValueError:
        numbers(tokens, path, lineno, what, first)  # names the bad token
        raise  # pragma: no cover
    bad = ~(r <= MAX_READING) & ~(r < 0)  # NaN, +inf and absurd values; negatives are the caller's
    n = int(np.count_nonzero(bad))
    if n:
        r[bad] = 0.0
    return r, n
