"""Writing lidarmap's log: :class:`LogWriter` appends a run's streams as checksummed chunks
(the format: :mod:`lidarmap.io.lmlog`)."""

from __future__ import annotations

import gzip
import json
import threading
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional

import numpy as np

from ._lmlog_format import _CHUNK_BYTES, _MAX_ROWS, _ROWS, FORMAT_VERSION, MAGIC, PathLike, _chunk, _schema
from .recording import STREAMS, Recording, _Stream


def _jsonable(value: Any) -> Any:
    """NumPy scalars and arrays to plain Python, for the JSON header."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


class LogWriter:
    """Append the streams of a run to a log file as they arrive.

    Parameters
    ----------
    path : the file to create. Ending in ``.gz`` compresses it (unless ``compress`` says).
    meta : JSON-compatible metadata for the header (NumPy values are converted).
    compress : gzip the file; default: whether ``path`` ends in ``.gz``.
    flush_interval : s. Data written is flushed to the operating system no later than this
        after it was written (a timer thread flushes when no further write comes), so a
        crash of the program loses at most the last ``flush_interval`` of data. 0 flushes
        at every write.
    overwrite : replace an existing file; by default an existing file raises
        FileExistsError rather than being lost.

    The writer is thread-safe and a context manager; :meth:`close` writes the ``END``
    chunk. See the module docstring for the format.
    """

    def __init__(
        self,
        path: PathLike,
        meta: Optional[Mapping[str, Any]] = None,
        *,
        compress: Optional[bool] = None,
        flush_interval: float = 1.0,
        overwrite: bool = False,
    ):
        if not (isinstance(flush_interval, (int, float)) and flush_interval >= 0 and np.isfinite(flush_interval)):
            raise ValueError(f"flush_interval must be a finite number of seconds >= 0, got {flush_interval!r}")
        self.path = Path(path)
        header = {
            "format": "lidarmap-log",
            "version": FORMAT_VERSION,
            "streams": _schema(),
            "meta": _jsonable(dict(meta or {})),
        }
        try:
            head_payload = json.dumps(header, allow_nan=False, separators=(",", ":")).encode("utf-8")
        except (TypeError, ValueError) as exc:
            raise ValueError(f"meta must be JSON-compatible (no NaN): {exc}") from exc
        try:
            self._raw = open(self.path, "wb" if overwrite else "xb")
        except FileExistsError:
            raise FileExistsError(
                f"{self.path}: the log exists already; remove it, choose another name or pass overwrite=True"
            ) from None
        compress = self.path.suffix == ".gz" if compress is None else bool(compress)
        self._out = gzip.GzipFile(fileobj=self._raw, mode="wb", mtime=0) if compress else self._raw
        self._flush_interval = float(flush_interval)
        self._lock = threading.Lock()
        self._timer: Optional[threading.Timer] = None
        self._rows = {name: 0 for name in STREAMS}
        self._closed = False
        self._out.write(MAGIC + _chunk(b"HEAD", head_payload))
        self._flush_locked()

    # -- writing -----------------------------------------------------------------------
    def write(self, recording: Recording) -> None:
        """Append every non-empty stream of ``recording``."""
        if not isinstance(recording, Recording):
            raise TypeError(f"recording must be a Recording, got {type(recording).__name__}")
        for stream in recording.streams().values():
            if len(stream):
                self.write_stream(stream)

    def write_stream(self, stream: _Stream) -> None:
        """Append the rows of one stream (a LidarSamples, GyroReadings, ... instance)."""
        if not isinstance(stream, tuple(STREAMS.values())):
            raise TypeError(
                f"stream must be one of {', '.join(c.__name__ for c in STREAMS.values())}, got {type(stream).__name__}"
            )
        name = stream.NAME.encode("ascii")
        n = len(stream)
        if n == 0:
            return
        parts: List[bytes] = []
        # Large streams are split so that a chunk's length fits its u32 field.
        step = max(1, min(_MAX_ROWS, _CHUNK_BYTES // sum(np.dtype(c.dtype).itemsize for c in stream.COLUMNS)))
        for i in range(0, n, step):
            cols = [getattr(stream, c.name)[i : i + step] for c in stream.COLUMNS]
            payload = (
                bytes([len(name)])
                + name
                + _ROWS.pack(len(cols[0]))
                + b"".join(
                    np.ascontiguousarray(c, dtype=np.dtype(col.dtype)).tobytes() for c, col in zip(cols, stream.COLUMNS)
                )
            )
            parts.append(_chunk(b"DATA", payload))
        with self._lock:
            self._check_open()
            for p in parts:
                self._out.write(p)
            self._rows[stream.NAME] += n
            self._schedule_flush_locked()

    # -- flushing ----------------------------------------------------------------------
    def _schedule_flush_locked(self) -> None:
        if self._flush_interval == 0:
            self._flush_locked()
        elif self._timer is None:
            self._timer = threading.Timer(self._flush_interval, self._timed_flush)
            self._timer.daemon = True
            self._timer.start()

    def _timed_flush(self) -> None:
        with self._lock:
            self._timer = None
            if not self._closed:
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._out.flush()  # GzipFile.flush ends the deflate block (Z_SYNC_FLUSH)
        if self._out is not self._raw:
            self._raw.flush()

    def flush(self) -> None:
        """Flush what was written to the operating system now."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"log {self.path} is closed")

    @property
    def rows(self) -> Dict[str, int]:
        """Rows written so far, per stream."""
        with self._lock:
            return dict(self._rows)

    def close(self) -> None:
        """Write the END chunk, flush and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            self._out.write(_chunk(b"END ", json.dumps({"rows": self._rows}).encode("utf-8")))
            self._closed = True
            if self._out is not self._raw:
                self._out.close()
            self._raw.close()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # a writer dropped without close() still leaves a readable file
        try:
            self.close()
        except Exception:
            pass


def write_log(path: PathLike, recording: Recording, **kwargs: Any) -> Path:
    """Write a whole recording to ``path`` (its ``meta`` as the header's); returns the path.
    Keyword arguments go to :class:`LogWriter`."""
    with LogWriter(path, recording.meta, **kwargs) as w:
        w.write(recording)
    return w.path
