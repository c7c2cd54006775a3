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

from ..errors import LogFormatError
from ._lmlog_format import FORMAT_VERSION, MAGIC
from ._lmlog_format import PathLike, is_lmlog  # noqa: F401  (public too, outside __all__ as before)
from ._lmlog_read import read_log, salvaging
from ._lmlog_write import LogWriter, write_log

# The writer (_lmlog_write) and the reader (_lmlog_read) share the record layout
# (_lmlog_format), which also holds the reader's checks of a chunk's content; this module
# documents the format and gathers the public names.
__all__ = ["FORMAT_VERSION", "LogFormatError", "LogWriter", "MAGIC", "read_log", "salvaging", "write_log"]
