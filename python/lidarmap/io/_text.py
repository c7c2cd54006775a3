"""Line-oriented reading of text logs, plain or gzip-compressed, with errors that name file and line."""
from __future__ import annotations

import gzip
import os
import zlib
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

__all__ = ["LogFormatError", "is_gzip", "numbers", "read_lines"]

_GZIP_MAGIC = b"\x1f\x8b"


class LogFormatError(ValueError):
    """A log or trajectory file that does not follow its format.

    ``str(error)`` reads ``path:line: message``; the attributes ``path`` and ``line``
    (1-based, or None for a whole-file problem such as an empty file) keep the location.
    """

    def __init__(self, path, line: int | None, message: str):
        self.path = str(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def is_gzip(path) -> bool:
    """True when the file starts with the gzip magic bytes 1f 8b (whatever its name)."""
    with open(path, "rb") as fh:
        return fh.read(2) == _GZIP_MAGIC


def read_lines(path) -> Iterator[tuple[int, str]]:
    """Yield ``(line_number, text)`` for every line of a text file, gzip or not.

    Compression is detected by the magic bytes, not the name. A truncated or corrupt
    gzip stream raises LogFormatError naming the last line read; undecodable bytes are
    replaced (U+FFFD) so that they fail later as a non-numeric token with a line number.
    """
    path = Path(os.fspath(path))
    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    opener = gzip.open if is_gzip(path) else open
    lineno = 0
    try:
        with opener(path, "rb") as fh:
            for raw in fh:
                lineno += 1
                yield lineno, raw.decode("utf-8", errors="replace").rstrip("\r\n")
    except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
        raise LogFormatError(path, lineno + 1, f"truncated or corrupt gzip data ({exc})") from exc


def numbers(tokens: Sequence[str], path, lineno: int, what: str) -> np.ndarray:
    """Parse tokens as finite float64 numbers, or raise LogFormatError naming the bad token."""
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        for k, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise LogFormatError(path, lineno, f"{what}: token {k + 1} ({tok!r}) is not a number") from None
        raise  # pragma: no cover - numpy refused a list that float() accepts
    if not np.isfinite(values).all():
        k = int(np.argmax(~np.isfinite(values)))
        raise LogFormatError(path, lineno, f"{what}: token {k + 1} ({tokens[k]!r}) is not finite")
    return values
