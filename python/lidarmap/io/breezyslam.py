"""BreezySLAM / CoreSLAM ``.dat`` logs (the Paris Mines Tech rover, Hokuyo URG-04LX).

One scan per line, whitespace-separated numbers, 24 + n + 1 tokens (n = 682)::

    token 0        timestamp, microseconds
    tokens 2, 3    cumulative left / right wheel encoder ticks
    tokens 24..705 the n ranges, millimetres
    last token     not a range (BreezySLAM's loader drops it too)
    other tokens   other sensors' values, unused

The tokens used must be whole numbers.
Units become SI: times in s, ranges in m. URG-04LX readings below 20 mm are its error codes
(0 = no echo, 1..19 = errors) and are stored as 0.0 (``lidarmap.io.NO_RETURN``).

Beam angles follow BreezySLAM's scan model (``scan_update_xy`` in its ``coreslam.c``): beam i
at -120 deg + i * 240 deg / (n - 1), counter-clockwise.

Odometry, BreezySLAM's rover model (``examples/mines.py``, ``WheeledVehicle``): each wheel
turns 2 pi * dticks / ticks_per_revolution rad between scans (ticks increase when the
robot drives forward, on both wheels), so with wheel radius r and half axle h

    d = r (phi_left + phi_right) / 2,        dtheta = r (phi_right - phi_left) / (2 h)

(counter-clockwise positive). The poses integrate these steps with the discrete unicycle
of thesis eq. 6 (move d along the previous heading, then turn), starting at (0, 0, 0). On
``exp2.dat`` ICP between consecutive scans agrees with the sign of dtheta in 84 % of the
249 turning steps (|dtheta| > 0.02 rad) and with d (correlation 0.77).

The laser sits 145 mm ahead of the wheel axle (BreezySLAM's ``MinesLaser`` offset):
``sensor.mount``. BreezySLAM also ignores 70 beams at each end of the scan (its detection
margin); they are kept here and the margin is reported in ``metadata``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import _poses
from ..core._validate import positive
from ._log import LaserLog, SensorInfo
from ._text import LogFormatError, numbers, read_lines

__all__ = ["read_breezyslam", "wheel_odometry"]

_URG_ERROR_BELOW_MM = 20  # URG-04LX: readings 0..19 are error codes, not distances
_RANGE_START = 24


def wheel_odometry(
    left_ticks,
    right_ticks,
    *,
    wheel_radius: float = 0.077,
    half_axle: float = 0.165,
    ticks_per_revolution: float = 2000.0,
) -> np.ndarray:
    """Poses (N, 3) (x m, y m, theta rad) from cumulative wheel ticks (N,) of a differential drive.

    wheel_radius and half_axle in m; the first pose is (0, 0, 0). See the module docstring.
    """
    r = positive(wheel_radius, "wheel_radius", "m")
    h = positive(half_axle, "half_axle", "m")
    tpr = positive(ticks_per_revolution, "ticks_per_revolution", "ticks")
    left = np.asarray(left_ticks, dtype=np.float64)
    right = np.asarray(right_ticks, dtype=np.float64)
    if left.ndim != 1 or left.shape != right.shape or left.size == 0:
        raise ValueError(
            f"left_ticks and right_ticks must be non-empty 1-D arrays of equal length, "
            f"got shapes {left.shape} and {right.shape}"
        )
    phi_l = 2.0 * np.pi * np.diff(left) / tpr
    phi_r = 2.0 * np.pi * np.diff(right) / tpr
    d = r * (phi_l + phi_r) / 2.0
    dtheta = r * (phi_r - phi_l) / (2.0 * h)
    return _poses.chain(np.zeros(3), np.column_stack([d, np.zeros_like(d), dtheta]))


def read_breezyslam(
    path,
    *,
    scan_size: int = 682,
    fov_deg: float = 240.0,
    wheel_radius: float = 0.077,
    half_axle: float = 0.165,
    ticks_per_revolution: float = 2000.0,
    sensor_offset: float = 0.145,
) -> LaserLog:
    """Read a BreezySLAM ``.dat`` log (gzip or not) into a LaserLog (m, rad, s).

    Parameters
    ----------
    scan_size : beams per scan (682 for the URG-04LX).
    fov_deg : field of view, degrees (240 for the URG-04LX), spread over the beams.
    wheel_radius, half_axle : m; ticks_per_revolution : encoder ticks per wheel turn.
    sensor_offset : distance of the laser ahead of the wheel axle, m.

    Raises
    ------
    LogFormatError : a line with the wrong token count or a non-integer token (with the file
        and line number), or a file without scans.
    """
    if isinstance(scan_size, bool) or int(scan_size) != scan_size or scan_size < 2:
        raise ValueError(f"scan_size must be a whole number >= 2, got {scan_size}")
    n = int(scan_size)
    fov = np.radians(positive(fov_deg, "fov_deg", "deg"))
    if not np.isfinite(sensor_offset):
        raise ValueError(f"sensor_offset must be a finite distance in m, got {sensor_offset}")
    expected = _RANGE_START + n + 1
    stamps, ticks, rows = [], [], []
    for lineno, text in read_lines(path):
        toks = text.split()
        if not toks:
            continue
        if len(toks) != expected:
            raise LogFormatError(
                path,
                lineno,
                f"a scan line needs {expected} tokens (timestamp, ..., wheel ticks "
                f"at 2 and 3, {n} ranges from token 24, one spare), got {len(toks)}",
            )
        numbers(toks, path, lineno, "BreezySLAM scan")  # every token numeric; the used ones whole numbers:
        used = [0, 2, 3, *range(_RANGE_START, _RANGE_START + n)]
        bad = next((k for k in used if not toks[k].lstrip("+-").isdigit()), None)
        if bad is not None:
            raise LogFormatError(path, lineno, f"token {bad + 1} ({toks[bad]!r}) is not a whole number")
        try:
            values = np.array([int(toks[k]) for k in used], dtype=np.int64)
        except OverflowError:
            raise LogFormatError(path, lineno, "a whole number beyond the 64-bit range") from None
        if (values[3:] < 0).any():
            raise LogFormatError(path, lineno, f"range {int(np.argmax(values[3:] < 0)) + 1} is negative")
        stamps.append(values[0])
        ticks.append(values[1:3])
        rows.append(values[3:])
    if not rows:
        raise LogFormatError(path, None, "no scan lines: empty file")
    mm = np.array(rows, dtype=np.float64)
    ranges = np.where(mm < _URG_ERROR_BELOW_MM, 0.0, mm / 1000.0)
    ticks = np.array(ticks, dtype=np.float64)
    odometry = wheel_odometry(
        ticks[:, 0],
        ticks[:, 1],
        wheel_radius=wheel_radius,
        half_axle=half_axle,
        ticks_per_revolution=ticks_per_revolution,
    )
    angles = -fov / 2.0 + fov * np.arange(n) / (n - 1)
    sensor = SensorInfo(
        name="Hokuyo URG-04LX",
        fov=float(fov),
        min_range=0.02,
        max_range=5.6,
        angle_convention=f"-{np.degrees(fov) / 2:g} deg + i * {np.degrees(fov):g} deg / {n - 1}, counter-clockwise",
        mount=(float(sensor_offset), 0.0, 0.0),
    )
    metadata = {
        "wheel_radius_m": float(wheel_radius),
        "half_axle_m": float(half_axle),
        "ticks_per_revolution": float(ticks_per_revolution),
        "wheel_ticks": ticks,
        "error_code_readings": int(np.count_nonzero((mm > 0) & (mm < _URG_ERROR_BELOW_MM))),
        "no_return_readings": int(np.count_nonzero(ranges == 0.0)),
        "breezyslam_detection_margin_beams": 70,
    }
    return LaserLog.from_matrix(
        np.array(stamps, dtype=np.float64) * 1e-6,
        ranges,
        angles,
        odometry=odometry,
        reference_poses=None,
        odometry_stream=None,
        sensor=sensor,
        source=str(Path(path)),
        format="breezyslam",
        metadata=metadata,
    )
