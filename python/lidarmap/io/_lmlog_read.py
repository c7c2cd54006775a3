"""Reading lidarmap's log: one streamed pass that takes every complete chunk, reports a cut
end and, with salvage, skips damaged chunks (the format: :mod:`lidarmap.io.lmlog`)."""

from __future__ import annotations

import contextlib
import contextvars
import warnings
import zlib
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional

import numpy as np

from ..errors import LogFormatError, LogLimitError
from ._lmlog_format import _CHUNK_HEAD, _CRC, _KINDS, _ROWS, MAGIC, PathLike, _end_rows, _parse_data, _parse_header
from .recording import STREAMS, Recording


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
