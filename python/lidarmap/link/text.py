"""The thesis's text protocol (``firmware/PROTOCOL.md``, part A) and the X4's angle convention.

Robot -> PC: one line per LiDAR sample, ``angle_deg,distance_mm,gyro_yaw_deg\\n``, each
value with 5 decimals (Arduino ``String(value, 5)``); PC -> robot: one command digit per
line, ``0`` stop .. ``4`` right.

Angles: the X4 turns clockwise seen from above and numbers its degrees that way (the
YDLidar library's angles, which both the text lines and the framed protocol carry), while
a :class:`~lidarmap.recording.LidarSamples` bearing is counter-clockwise from the sensor's
forward axis. :func:`x4_to_bearing` and :func:`bearing_to_x4` convert between the two:
bearing = -angle (mod 2 pi).
"""

from __future__ import annotations

from typing import List, Tuple

import numpy as np

from .. import _core
from ..sim.sensors import wrap_2pi
from ._wire_table import _COMMAND_CHOICES, MAX_DISCRETE_COMMAND

__all__ = [
    "MAX_LINE",
    "TEXT_MAX_DISTANCE_MM",
    "TextLineParser",
    "bearing_to_x4",
    "command_code",
    "command_line",
    "format_sample_lines",
    "x4_to_bearing",
]

#: Longest sample line accepted, bytes without the newline; the longest valid one,
#: "359.98438,16383.75000,360.00000", has 31.
MAX_LINE = 64
#: The thesis's ESP32 sends only samples at most this far, mm (0 = no return included): the
#: firmware's BridgeParams::text_max_distance_mm.
TEXT_MAX_DISTANCE_MM: float = _core.ROBOT_DEFAULTS["text_max_distance"] * 1000.0
_MAX_DISTANCE_MM = 65535 / 4.0  # the X4's distance field ends here
_SAMPLE_LINE = "%.5f,%.5f,%.5f\n"


def x4_to_bearing(angle: np.ndarray) -> np.ndarray:
    """The X4's clockwise angle (rad) as a counter-clockwise bearing in [0, 2 pi) (rad)."""
    return wrap_2pi(-np.asarray(angle, dtype=np.float64))


def bearing_to_x4(bearing: np.ndarray) -> np.ndarray:
    """A counter-clockwise bearing (rad) as the X4's clockwise angle in [0, 2 pi) (rad)."""
    return wrap_2pi(-np.asarray(bearing, dtype=np.float64))


def command_code(code: int) -> int:
    """``code`` as a thesis command 0..4 (int); a ValueError naming it otherwise."""
    if isinstance(code, bool) or not isinstance(code, (int, np.integer)) or not 0 <= int(code) <= MAX_DISCRETE_COMMAND:
        raise ValueError(f"code must be {_COMMAND_CHOICES}, got {code!r}")
    return int(code)


def command_line(code: int) -> bytes:
    """The text command line of a thesis command 0..4, as the original PC program sends it."""
    return b"%d\n" % command_code(code)


def format_sample_lines(
    angle_deg: np.ndarray, distance_mm: np.ndarray, yaw_deg: np.ndarray, *, truncate_angle: bool = True
) -> bytes:
    """Sample lines as the thesis's ESP32 writes them: samples farther than 1000 mm are left
    out (0 mm, no return, is kept), 5 decimals, the yaw wrapped into (0, 360] (exactly 0 is
    written as 360, as its ``if (a <= 0) a += 360``).

    angle_deg : the X4's clockwise angle, degrees in [0, 360); ``truncate_angle`` truncates
        it to 1/64 degree as the YDLidar library does (lidarmap's ESP32 does not).
    distance_mm : mm (a wire unit). yaw_deg : integrated gyro yaw, degrees.
    """
    a = np.asarray(angle_deg, dtype=np.float64)
    d = np.asarray(distance_mm, dtype=np.float64)
    y = np.mod(np.asarray(yaw_deg, dtype=np.float64), 360.0)
    y = np.where(y <= 0.0, y + 360.0, y)
    if truncate_angle:
        a = np.floor(a * 64.0) / 64.0
    keep = d <= TEXT_MAX_DISTANCE_MM
    rows = np.column_stack([a[keep], d[keep], y[keep]])
    # one %-format over all values: no Python loop per sample
    return (_SAMPLE_LINE * len(rows) % tuple(rows.ravel().tolist())).encode("ascii")


class TextLineParser:
    """Incremental parser of the robot's sample lines; tolerant of garbage.

    :meth:`feed` takes bytes in any chunks and returns the complete, valid lines as
    arrays; a line that is not three finite numbers in range (angle 0-360 deg, distance
    0-16383.75 mm, yaw 0-360 deg), holds non-ASCII bytes or runs longer than
    :data:`MAX_LINE` is dropped and counted; a ``\\r`` before the newline is accepted.
    A partial line is held until its newline arrives (:meth:`reset` drops it, counted).

    Counters: ``lines`` (valid), ``bad_lines``, ``dropped_bytes`` (bytes of bad or cut
    lines, newline included).
    """

    def __init__(self) -> None:
        self._partial = bytearray()
        self._overflow = False
        self.lines = 0
        self.bad_lines = 0
        self.dropped_bytes = 0

    @property
    def pending_bytes(self) -> int:
        """Bytes of a line still waiting for its newline."""
        return len(self._partial)

    def reset(self) -> None:
        """Drop a partial line (the connection it came on is gone), counting it."""
        if self._partial or self._overflow:
            self.bad_lines += 1
            self.dropped_bytes += len(self._partial)
        self._partial.clear()
        self._overflow = False

    def feed(self, data: bytes) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Parse ``data``; returns (angle_deg, distance_mm, yaw_deg) of the valid lines it
        completed, as float64 arrays in wire units (the X4's clockwise degrees, mm)."""
        rows: List[Tuple[float, float, float]] = []
        start = 0
        n = len(data)
        while start < n:
            end = data.find(b"\n", start)
            if end < 0:
                self._hold(data[start:])
                break
            piece = data[start:end]
            start = end + 1
            if self._overflow:  # the end of a line already being discarded
                self._drop(len(piece) + 1)
                continue
            line = bytes(self._partial) + piece if self._partial else piece
            self._partial.clear()
            row = self._parse(line) if len(line) <= MAX_LINE else None
            if row is None:
                self._drop(len(line) + 1)
            else:
                rows.append(row)
        self.lines += len(rows)
        if not rows:
            empty = np.empty(0)
            return empty, empty.copy(), empty.copy()
        arr = np.array(rows, dtype=np.float64)
        return arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy()

    def _hold(self, rest: bytes) -> None:
        if self._overflow:
            self.dropped_bytes += len(rest)
            return
        self._partial += rest
        if len(self._partial) > MAX_LINE:  # cannot become a valid line: drop until the newline
            self.dropped_bytes += len(self._partial)
            self._partial.clear()
            self._overflow = True

    def _drop(self, nbytes: int) -> None:
        self.bad_lines += 1
        self.dropped_bytes += nbytes
        self._overflow = False

    @staticmethod
    def _parse(line: bytes):
        if line.endswith(b"\r"):
            line = line[:-1]
        parts = line.split(b",")
        if len(parts) != 3:
            return None
        try:
            a, d, y = (float(p.decode("ascii")) for p in parts)
        except (UnicodeDecodeError, ValueError):
            return None
        if not (0.0 <= a <= 360.0 and 0.0 <= d <= _MAX_DISTANCE_MM and 0.0 <= y <= 360.0):
            return None  # also catches NaN; inf fails the bounds
        return a, d, y
