"""lidarmap's own log format: one file per run, self-describing, streamable, crash-safe.

A log holds the streams of a :class:`~lidarmap.recording.Recording` (LiDAR samples, gyro
readings, encoder counts, commands and, for simulated runs, the ground truth) as raw
little-endian NumPy columns in a sequence of checksummed chunks. A writer appends chunks
as data arrives; a reader takes every complete chunk, so a file cut short by a crash
still reads up to its last complete chunk.

Layout (format version 1)
-------------------------
::

    file    = MAGIC chunk*                 (the whole file may be gzip-compressed)
    MAGIC   = 89 4C 4D 4C 4F 47 0D 0A      (the 8 bytes "\\x89LMLOG\\r\\n")
    chunk   = kind:4  length:u32  payload:length  crc:u32
              kind    4 ASCII bytes: b"HEAD", b"DATA" or b"END "
              length  bytes of payload, unsigned 32-bit little-endian
              crc     CRC-32 (zlib.crc32) of kind + length + payload, u32 little-endian

``HEAD`` -- exactly one, the first chunk. Payload: a UTF-8 JSON object ::

    {"format": "lidarmap-log", "version": 1,
     "streams": {"lidar": {"columns": [["t", "<f8", "s"], ["angle", "<f8", "rad"], ...]}, ...},
     "meta": {...}}

  ``streams`` declares every stream the file may hold and its columns in order, each as
  [name, NumPy dtype string, unit]. ``meta`` is free JSON: for a simulated run the
  scenario, the seed, the robot and sensor parameters (SI units) and the world.

``DATA`` -- any number, in time order per stream. Payload::

    name_length:u8  name:name_length ASCII  rows:u32  column_1 ... column_k

  ``name`` is a stream declared in the header; the columns follow in the header's order,
  each ``rows`` values of its dtype (little-endian) back to back. A stream's rows are the
  concatenation of its chunks.

``END `` -- optional, last. Payload: JSON ``{"rows": {stream: total rows}}``. Written by
  :meth:`LogWriter.close`; a file without it was not closed (the program stopped).

Streams and units (version 1; see :mod:`lidarmap.recording`): ``lidar`` t s, angle rad
(sensor frame, counter-clockwise, [0, 2 pi)), range m (0 = no distance), quality 0-255;
``gyro`` t s, rate rad/s, yaw rad ([0, 2 pi)); ``encoders`` t s, left and right
cumulative pulses (int64); ``commands`` t s, code (0-4, -1 = velocity), v m/s, omega
rad/s; ``truth`` t s, x m, y m, theta rad, v m/s, omega rad/s, wheel_left rad,
wheel_right rad. Every time is seconds on the robot's clock from the start of the run.

Reading rules (docs/log-format.md): the file is streamed within reading limits
(:class:`lidarmap.io.ReadLimits`). A bad magic, a bad header, a damaged chunk the file goes
on past, a data chunk of an undeclared stream or of the wrong size, or a time stamp that is
not finite raises :class:`LogFormatError` naming the file and the byte offset; with
``salvage=True`` a damaged chunk is skipped, the later intact chunks are read and the rows
lost are reported. A last chunk cut short (the writer stopped mid-chunk) is dropped with a
warning and ``meta["log_complete"]`` is False. A reader refuses a newer major version.
"""

from __future__ import annotations

import contextlib
import contextvars
import gzip
import json
import os
import struct
import threading
import warnings
import zlib
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Union

import numpy as np

from ..errors import LogFormatError, LogLimitError
from .recording import STREAMS, Recording, _Stream

__all__ = ["FORMAT_VERSION", "LogFormatError", "LogWriter", "MAGIC", "read_log", "salvaging", "write_log"]

MAGIC = b"\x89LMLOG\r\n"


def is_lmlog(path) -> bool:
    """True when the file ``path`` starts with lidarmap's log magic (plain or gzip-compressed)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as g:
                head = g.read(len(MAGIC))
        except OSError:
            return False
    return head == MAGIC


FORMAT_VERSION = 1
_CHUNK_HEAD = struct.Struct("<4sI")
_CRC = struct.Struct("<I")
_ROWS = struct.Struct("<I")
_MAX_ROWS = 0xFFFFFFFF
_CHUNK_BYTES = 64 << 20  # a writer's largest chunk payload, well inside the reader's max_chunk_bytes

PathLike = Union[str, "os.PathLike[str]"]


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


def _chunk(kind: bytes, payload: bytes) -> bytes:
    head = _CHUNK_HEAD.pack(kind, len(payload))
    return head + payload + _CRC.pack(zlib.crc32(payload, zlib.crc32(head)))


def _schema() -> Dict[str, Any]:
    return {name: {"columns": [[c.name, c.dtype, c.unit] for c in cls.COLUMNS]} for name, cls in STREAMS.items()}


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


_KINDS = (b"HEAD", b"DATA", b"END ")
_MAX_ABS_TIME = 1e12  # s: a time stamp beyond +-31,700 years is no time on any clock
_SALVAGE: "contextvars.ContextVar[bool]" = contextvars.ContextVar("lidarmap_log_salvage", default=False)


@contextlib.contextmanager
def salvaging(enabled: bool = True) -> Iterator[None]:
    """Within ``with salvaging():`` :func:`read_log` calls that do not say ``salvage=``
    salvage damaged logs (as ``lidarmap replay --salvage`` does)."""
    token = _SALVAGE.set(bool(enabled))
    try:
        yield
    finally:
        _SALVAGE.reset(token)


class _Buffer:
    """A window on a ByteSource: peek ahead, consume, absolute byte offsets."""

    def __init__(self, src):
        self.src = src
        self.buf = bytearray()
        self.start = 0  # index in buf of the current position
        self.pos = 0  # absolute offset (decompressed) of the current position
        self.eof = False

    def peek(self, n: int) -> bytes:
        """A copy of up to n bytes from the current position (fewer only at the end of the
        data). A copy, so that no view pins the buffer while it grows or shrinks."""
        while len(self.buf) - self.start < n and not self.eof:
            want = max(n - (len(self.buf) - self.start), 1 << 16)
            data = self.src.read(want)
            if not data:
                self.eof = True
                break
            self.buf += data
        view = memoryview(self.buf)
        try:
            return view[self.start : self.start + n].tobytes()
        finally:
            view.release()

    def consume(self, n: int) -> None:
        self.start += n
        self.pos += n
        if self.start > (1 << 20) and self.start > len(self.buf) // 2:
            del self.buf[: self.start]
            self.start = 0


class _Reader:
    """One pass over a lidarmap log (see read_log)."""

    def __init__(self, p: Path, limits, salvage: bool):
        from ..io._stream import ByteSource

        self.p = p
        self.limits = limits
        self.salvage = salvage
        self.src = ByteSource(p, limits, tolerate_corrupt=salvage)
        self.b = _Buffer(self.src)
        self.header: Optional[Dict[str, Any]] = None
        self.columns: Dict[str, List[tuple]] = {}
        self.parts: Dict[str, List[Dict[str, np.ndarray]]] = {}
        self.complete = False
        self.end_rows: Optional[Dict[str, int]] = None
        self.chunks = 0
        self.damaged: List[Dict[str, Any]] = []  # salvage: {"byte", "bytes", "rows": {stream: n} or None, "why"}
        self.non_finite: Dict[str, int] = {}

    # -- chunk framing ---------------------------------------------------------------
    def _complete_chunk_at_start(self) -> Optional[tuple]:
        """(kind, length) if a complete chunk with a valid checksum starts at the current
        position, else None (reads ahead at most max_chunk_bytes)."""
        head = self.b.peek(_CHUNK_HEAD.size)
        if len(head) < _CHUNK_HEAD.size:
            return None
        kind, length = _CHUNK_HEAD.unpack_from(head)
        if kind not in _KINDS or length > self.limits.max_chunk_bytes:
            return None
        data = self.b.peek(_CHUNK_HEAD.size + length + _CRC.size)
        if len(data) < _CHUNK_HEAD.size + length + _CRC.size:
            return None
        (crc,) = _CRC.unpack_from(data, _CHUNK_HEAD.size + length)
        if zlib.crc32(memoryview(data)[: _CHUNK_HEAD.size + length]) != crc:
            return None
        return kind, length

    @staticmethod
    def _valid_chunk_inside(raw: bytes, limit: int) -> bool:
        """Whether a complete, checksummed chunk starts anywhere in raw after byte 0."""
        for kind in (b"DATA", b"END "):
            q = raw.find(kind, 1)
            while q >= 0:
                if q + 12 <= len(raw):
                    (length,) = _ROWS.unpack_from(raw, q + 4)
                    end = q + 8 + length
                    if length <= limit and end + 4 <= len(raw):
                        (crc,) = _CRC.unpack_from(raw, end)
                        if zlib.crc32(raw[q:end]) == crc:
                            return True
                q = raw.find(kind, q + 1)
        return False

    def _declared_rows(self, data: bytes) -> Optional[Dict[str, int]]:
        """The rows a damaged DATA chunk says it holds, if its fields are consistent."""
        if len(data) < 8 + 1:
            return None
        kind, length = _CHUNK_HEAD.unpack_from(data)
        payload = data[8 : 8 + min(length, 512)]  # the name and row count are at the start
        if kind != b"DATA" or len(payload) < 1:
            return None
        k = payload[0]
        name = bytes(payload[1 : 1 + k]).decode("ascii", errors="replace")
        if name not in self.columns or len(payload) < 1 + k + _ROWS.size:
            return None
        (rows,) = _ROWS.unpack_from(payload, 1 + k)
        need = 1 + k + _ROWS.size + rows * sum(dt.itemsize for _, dt in self.columns[name])
        return {name: int(rows)} if need == length else None

    def _damage(self, pos: int, why: str, rows: Optional[Dict[str, int]]) -> None:
        """A damaged chunk at the current position: raise, or (salvage) skip to the next
        complete, checksummed chunk and record what was skipped."""
        if not self.salvage:
            raise LogFormatError(
                self.p,
                None,
                f"{why} in the chunk at byte {pos} (chunk {self.chunks + 1} of the file), which the file goes on "
                "past: the log is damaged, not cut short; read_log(..., salvage=True) (`lidarmap replay "
                "--salvage`) recovers every intact chunk after it and reports the rows lost",
            )
        start = self.b.pos
        self.b.consume(1)
        while True:
            window = self.b.peek(1 << 20)
            if len(window) < _CHUNK_HEAD.size + _CRC.size:
                self.b.consume(len(window))
                break
            raw = window
            hits = [q for q in (raw.find(b"DATA"), raw.find(b"END ")) if q >= 0]
            if not hits:
                self.b.consume(len(raw) - 3)
                continue
            self.b.consume(min(hits))
            if self._complete_chunk_at_start() is not None:
                break
            self.b.consume(1)
        self.damaged.append({"byte": pos, "bytes": self.b.pos - start, "rows": rows, "why": why})

    # -- the pass --------------------------------------------------------------------
    def run(self) -> Recording:
        p = self.p
        magic = bytes(self.b.peek(len(MAGIC)))
        if magic != MAGIC:
            if self.src.corrupt:
                raise LogFormatError(p, None, self.src.corrupt)
            raise LogFormatError(p, None, "not a lidarmap log (the file does not start with the log magic bytes)")
        self.b.consume(len(MAGIC))
        while True:
            pos = self.b.pos
            head = self.b.peek(_CHUNK_HEAD.size)
            if len(head) == 0:
                break
            if len(head) < _CHUNK_HEAD.size:
                self._cut_short(pos)
                break
            kind, length = _CHUNK_HEAD.unpack_from(head)
            if kind not in _KINDS:
                tail = self.b.peek(1 << 20)
                if len(tail) < (1 << 20) and not tail.strip(b"\0"):  # a zero-filled tail (a crash)
                    self._cut_short(pos)
                    break
                self._damage(pos, f"unknown chunk kind {bytes(kind)!r}", None)
                continue
            if length > self.limits.max_chunk_bytes:
                if self.salvage:
                    self._damage(pos, f"a length of {length} bytes, beyond max_chunk_bytes", None)
                    continue
                raise LogLimitError(
                    p,
                    None,
                    f"the {bytes(kind).decode().strip()} chunk at byte {pos} declares {length} bytes, more than "
                    f"{self.limits.max_chunk_bytes} (the limit max_chunk_bytes): a damaged length field "
                    "(read_log(..., salvage=True), --salvage on the command line, skips it), or raise the limit if the file is genuine "
                    "(lidarmap.io.read_limits(max_chunk_bytes=...), --max-chunk-bytes on the command line)",
                )
            total = _CHUNK_HEAD.size + length + _CRC.size
            data = self.b.peek(total)
            if len(data) < total:
                # Past the end of the data: the writer stopped mid-chunk -- unless a complete
                # chunk follows inside what is left, when the length field itself is damaged.
                if self._valid_chunk_inside(data, self.limits.max_chunk_bytes):
                    self._damage(
                        pos, "a damaged length field (it runs past the chunks that follow)", self._declared_rows(data)
                    )
                    continue
                self._cut_short(pos)
                break
            (crc,) = _CRC.unpack_from(data, _CHUNK_HEAD.size + length)
            if zlib.crc32(memoryview(data)[: _CHUNK_HEAD.size + length]) != crc:
                self._damage(pos, "checksum mismatch", self._declared_rows(data))
                continue
            payload = memoryview(data)[_CHUNK_HEAD.size : _CHUNK_HEAD.size + length]
            if self.header is None:
                if kind != b"HEAD":
                    raise LogFormatError(p, None, f"the first chunk (byte {pos}) must be HEAD, got {bytes(kind)!r}")
                self.header = _parse_header(p, bytes(payload), pos)
                self.columns = {
                    n: [(c[0], np.dtype(c[1])) for c in s["columns"]] for n, s in self.header["streams"].items()
                }
                self.parts = {n: [] for n in self.columns}
            elif kind == b"HEAD":
                self._bad_chunk(pos, "a second HEAD chunk", None)
            elif kind == b"DATA":
                try:
                    name, cols = _parse_data(p, payload, pos, self.columns)
                except LogFormatError as exc:
                    self._bad_chunk(pos, exc.message, self._declared_rows(data), exc)
                else:
                    self._count_non_finite(name, cols)
                    self.parts[name].append(cols)
            else:  # END
                self.complete = True
                self.end_rows = _end_rows(payload)
                self.b.consume(total)
                self.chunks += 1
                rest = self.b.peek(1)
                if len(rest):
                    if not self.salvage:
                        raise LogFormatError(p, None, f"data after the END chunk at byte {self.b.pos}")
                    warnings.warn(
                        f"{p}: data after the END chunk at byte {self.b.pos} is not read", RuntimeWarning, stacklevel=3
                    )
                break
            self.b.consume(total)
            self.chunks += 1
        if self.src.corrupt:
            self.damaged.append(
                {
                    "byte": self.b.pos,
                    "bytes": None,
                    "rows": None,
                    "why": self.src.corrupt + "; the rest of the file cannot be decompressed",
                }
            )
        if self.header is None:
            raise LogFormatError(p, None, "no header chunk")
        return self._recording()

    def _bad_chunk(self, pos: int, why: str, rows, exc: Optional[Exception] = None) -> None:
        """An intact chunk whose content is wrong: an error, or (salvage) skipped and counted."""
        if not self.salvage:
            if exc is not None:
                raise exc
            raise LogFormatError(self.p, None, f"{why} at byte {pos}")
        length = _CHUNK_HEAD.unpack_from(self.b.peek(_CHUNK_HEAD.size))[1]
        self.damaged.append({"byte": pos, "bytes": _CHUNK_HEAD.size + length + _CRC.size, "rows": rows, "why": why})

    def _cut_short(self, pos: int) -> None:
        what = "a cut gzip stream" if self.src.truncated else "the writer stopped"
        warnings.warn(
            f"{self.p}: the last chunk (byte {pos}) is cut short ({what}); read the "
            f"{self.chunks} complete chunks before it",
            RuntimeWarning,
            stacklevel=4,
        )

    def _count_non_finite(self, name: str, cols: Dict[str, np.ndarray]) -> None:
        for col, arr in cols.items():
            if col != "t" and arr.dtype.kind == "f":
                bad = int(np.count_nonzero(~np.isfinite(arr)))
                if bad:
                    self.non_finite[name] = self.non_finite.get(name, 0) + bad

    def _recording(self) -> Recording:
        p, columns, parts = self.p, self.columns, self.parts
        for name in columns.keys() - STREAMS.keys():
            if parts[name]:
                warnings.warn(
                    f"{p}: stream {name!r} is not known to this version of lidarmap; its "
                    f"{sum(len(next(iter(c.values()))) for c in parts[name])} rows are not read",
                    RuntimeWarning,
                    stacklevel=3,
                )
        meta = dict(self.header.get("meta") or {})
        meta["log_complete"] = self.complete and not self.damaged
        if self.non_finite:
            meta["non_finite_values"] = dict(self.non_finite)
        streams = {}
        for name, cls in STREAMS.items():
            if name not in columns or not parts[name]:
                streams[name] = cls.empty()
                continue
            try:
                streams[name] = cls(
                    **{col: np.concatenate([pt[col] for pt in parts[name]]) for col, _ in columns[name]}
                )
            except (TypeError, ValueError) as exc:
                raise LogFormatError(p, None, f"stream {name!r}: {exc}") from exc
        if self.damaged:
            meta["salvage"] = self._salvage_report(streams)
        return Recording(meta=meta, **streams)

    def _salvage_report(self, streams: Dict[str, Any]) -> Dict[str, Any]:
        read = {name: len(s) for name, s in streams.items()}
        if self.end_rows is not None:
            lost = {n: max(0, int(self.end_rows.get(n, 0)) - read.get(n, 0)) for n in self.end_rows}
            exact = True
        else:
            lost = {}
            for d in self.damaged:
                for n, r in (d["rows"] or {}).items():
                    lost[n] = lost.get(n, 0) + r
            exact = all(d["rows"] is not None for d in self.damaged)
        lost = {n: r for n, r in lost.items() if r}
        report = {
            "damaged_chunks": len(self.damaged),
            "damaged": [{k: v for k, v in d.items()} for d in self.damaged],
            "lost_rows": lost,
            "lost_rows_exact": exact,
            "rows_read": read,
        }
        how = (
            "counted against the END chunk's totals"
            if self.end_rows is not None
            else (
                "from the damaged chunks' own headers"
                if exact
                else "from the damaged chunks' headers where readable: a lower bound"
            )
        )
        rows = ", ".join(f"{r} {n}" for n, r in lost.items()) or "none known"
        warnings.warn(
            f"{self.p}: salvaged: skipped {len(self.damaged)} damaged part(s) (first at byte "
            f"{self.damaged[0]['byte']}: {self.damaged[0]['why']}); rows lost: {rows} ({how})",
            RuntimeWarning,
            stacklevel=4,
        )
        return report


def _end_rows(payload: memoryview) -> Optional[Dict[str, int]]:
    try:
        rows = json.loads(bytes(payload).decode("utf-8")).get("rows")
    except (ValueError, RecursionError, AttributeError):
        return None
    if not isinstance(rows, dict) or not all(isinstance(v, int) and not isinstance(v, bool) for v in rows.values()):
        return None
    return {str(k): int(v) for k, v in rows.items()}


def read_log(path: PathLike, *, salvage: Optional[bool] = None, limits=None) -> Recording:
    """Read a lidarmap log (plain or gzip) into a :class:`~lidarmap.recording.Recording`.

    The file is streamed: it is never decompressed whole in memory, and the reading limits
    (:class:`lidarmap.io.ReadLimits`: the largest chunk, the total decompressed size) stop a
    damaged or hostile file with :class:`~lidarmap.errors.LogLimitError`.

    The header's ``meta`` becomes ``recording.meta``, with ``meta["log_complete"]`` set to
    whether the file ended with its END chunk (and nothing was skipped). A chunk cut short
    at the end of the file (the writer stopped) is dropped with a RuntimeWarning. A damaged
    chunk that the file continues past raises :class:`~lidarmap.errors.LogFormatError`
    naming the file, the chunk and its byte offset -- or, with ``salvage=True``, is
    skipped: every later intact chunk is read, a RuntimeWarning says how many rows were
    lost and ``meta["salvage"]`` holds the details (``lost_rows`` per stream, exact when
    the file has its END chunk). ``salvage=None`` takes the setting of :func:`salvaging`.
    A time stamp that is not finite or beyond +-1e12 s is an error (salvage: its chunk is
    skipped); non-finite readings are kept and counted in ``meta["non_finite_values"]``.
    Raises FileNotFoundError for a missing file, OSError for a directory or FIFO.
    """
    from ..io._stream import current_limits  # here: `import lidarmap` keeps lidarmap.io unloaded

    p = Path(path)
    salvage = _SALVAGE.get() if salvage is None else bool(salvage)
    reader = _Reader(p, current_limits(limits), salvage)
    try:
        return reader.run()
    finally:
        reader.src.close()


_DTYPE_KINDS = "biuf"  # numeric columns only: no objects, strings, records or sub-arrays


def _parse_header(p: Path, payload: bytes, pos: int) -> Dict[str, Any]:
    try:
        header = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise LogFormatError(p, None, f"the header at byte {pos} is not UTF-8 JSON: {exc}") from None
    if not isinstance(header, dict) or header.get("format") != "lidarmap-log":
        raise LogFormatError(p, None, f"the header at byte {pos} is not a lidarmap-log header")
    version = header.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise LogFormatError(p, None, f"bad format version {version!r}")
    if version > FORMAT_VERSION:
        raise LogFormatError(
            p, None, f"format version {version} is newer than this reader's ({FORMAT_VERSION}); upgrade lidarmap"
        )
    if not isinstance(header.get("meta", {}), dict):
        raise LogFormatError(p, None, f"the header's meta must be a JSON object, got {type(header['meta']).__name__}")
    streams = header.get("streams")
    if not isinstance(streams, dict):
        raise LogFormatError(p, None, "the header has no stream declarations")
    for name, decl in streams.items():
        if not (0 < len(name) < 256 and name.isascii()):
            raise LogFormatError(p, None, f"bad stream name {name[:40]!r} (1-255 ASCII characters)")
        cols = decl.get("columns") if isinstance(decl, dict) else None
        if not isinstance(cols, list) or not cols:
            raise LogFormatError(p, None, f"stream {name!r}: 'columns' must be a non-empty list")
        parsed = []
        for c in cols:
            if not (isinstance(c, list) and len(c) >= 2 and isinstance(c[0], str) and isinstance(c[1], str)):
                raise LogFormatError(p, None, f"stream {name!r}: a column must be [name, dtype, unit], got {c!r:.80}")
            try:
                dt = np.dtype(c[1])
            except Exception:  # numpy raises TypeError, ValueError or SyntaxError for odd strings
                raise LogFormatError(
                    p, None, f"stream {name!r}, column {c[0]!r}: {c[1]!r:.40} is not a dtype"
                ) from None
            if dt.kind not in _DTYPE_KINDS or dt.subdtype is not None or dt.names is not None or dt.byteorder == ">":
                raise LogFormatError(
                    p,
                    None,
                    f"stream {name!r}, column {c[0]!r}: dtype {c[1]!r:.40} is not a "
                    "little-endian number (bool, int, uint or float)",
                )
            parsed.append((c[0], dt))
        if len({c for c, _ in parsed}) != len(parsed):
            raise LogFormatError(p, None, f"stream {name!r} declares a column twice")
        if name in STREAMS:
            expected = [(c.name, np.dtype(c.dtype)) for c in STREAMS[name].COLUMNS]
            if parsed != expected:
                raise LogFormatError(p, None, f"stream {name!r} declares columns {parsed}, expected {expected}")
    return header


def _parse_data(p: Path, payload: memoryview, pos: int, columns: Dict[str, List[tuple]]):
    if len(payload) < 1:
        raise LogFormatError(p, None, f"empty DATA chunk at byte {pos}")
    k = payload[0]
    name = bytes(payload[1 : 1 + k]).decode("ascii", errors="replace")
    if name not in columns:
        raise LogFormatError(p, None, f"DATA chunk at byte {pos} is for the undeclared stream {name!r}")
    if len(payload) < 1 + k + _ROWS.size:
        raise LogFormatError(p, None, f"DATA chunk at byte {pos} is too short")
    (rows,) = _ROWS.unpack_from(payload, 1 + k)
    off = 1 + k + _ROWS.size
    need = off + rows * sum(dt.itemsize for _, dt in columns[name])
    if need != len(payload):
        raise LogFormatError(
            p, None, f"DATA chunk at byte {pos} ({name}, {rows} rows) has {len(payload)} bytes, expected {need}"
        )
    cols = {}
    for col, dt in columns[name]:
        cols[col] = np.frombuffer(payload, dtype=dt, count=rows, offset=off).copy()
        off += rows * dt.itemsize
    t = cols.get("t")
    if t is not None and t.dtype.kind == "f":
        bad = ~(np.abs(t) <= _MAX_ABS_TIME)  # NaN fails the comparison too
        if bad.any():
            r = int(np.argmax(bad))
            raise LogFormatError(
                p,
                None,
                f"DATA chunk at byte {pos} ({name}): row {r} has the time stamp "
                f"t = {t[r]!r} s, not a finite time within +-1e12 s",
            )
    return name, cols
