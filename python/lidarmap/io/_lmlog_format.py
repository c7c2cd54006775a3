"""The record layout of lidarmap's log (see :mod:`lidarmap.io.lmlog` for the format): the magic,
the chunk framing shared by the writer and the reader, and the checks of a chunk's content
(header, data, END) against it."""

from __future__ import annotations

import gzip
import json
import os
import struct
import zlib
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import numpy as np

from ..errors import LogFormatError
from .recording import STREAMS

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


def _chunk(kind: bytes, payload: bytes) -> bytes:
    head = _CHUNK_HEAD.pack(kind, len(payload))
    return head + payload + _CRC.pack(zlib.crc32(payload, zlib.crc32(head)))


def _schema() -> Dict[str, Any]:
    return {name: {"columns": [[c.name, c.dtype, c.unit] for c in cls.COLUMNS]} for name, cls in STREAMS.items()}


_KINDS = (b"HEAD", b"DATA", b"END ")
_MAX_ABS_TIME = 1e12  # s: a time stamp beyond +-31,700 years is no time on any clock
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


def _end_rows(payload: memoryview) -> Optional[Dict[str, int]]:
    try:
        rows = json.loads(bytes(payload).decode("utf-8")).get("rows")
    except (ValueError, RecursionError, AttributeError):
        return None
    if not isinstance(rows, dict) or not all(isinstance(v, int) and not isinstance(v, bool) for v in rows.values()):
        return None
    return {str(k): int(v) for k, v in rows.items()}
