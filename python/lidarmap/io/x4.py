"""The YDLIDAR X4 robot dataset format (``ydlidar_x4/*.dat``, B. Wood 2019).

One revolution per line, comma-separated numbers::

    distance, angle_change, elapsed, r_1, ..., r_n

* ``r_1 .. r_n``: one full turn (360 deg) at a constant angular step, n varying from line
  to line (about 400 to 3600), in m; 0.0 = no return. Resampled to 360 bins, even the
  longest lines match their neighbours (median difference 0.03 m), so a line is one turn,
  not several.
* ``distance, angle_change, elapsed``: the robot's pose change since the previous line,
  in BreezySLAM's PoseChange units - millimetres, degrees, seconds - as the dataset's robot
  software produces them (it drives either straight or turning on the spot, and counts
  angle_change positive clockwise; on a straight line the field holds a direction of
  travel, not a turn, and is ignored here).

Conventions chosen, checked on ``2019-05-03-19-38-28`` with ICP between consecutive scans:
the X4's beam angles grow clockwise, so beam i is at -i * 360 deg / n (rad, counter-clockwise
positive, beam 0 straight ahead), and a heading change is -angle_change. With these, the
turn in lines 8..40 reads -175.3 deg from the file and -179.2 deg from ICP. The distance
field is in mm: its straight steps of 6..30 meet ICP's 8..32 mm (ICP scatters by ~25 mm on
these sparse scans, but cm would mean 0.5..2 m/s between 7.5 Hz scans). In
``2019-05-03-19-42-50`` the fields do not describe the motion (distance always 0 while ICP
sees the robot drive 30..80 mm per scan, and 8 deg "turns" that the scans do not show):
treat this dataset's odometry as unreliable.

The first line holds the pose change accumulated since the robot software started (e.g.
-754 deg over 89 s): it is ignored, that scan is at t = 0 and pose (0, 0, 0); later scans
are at the running sum of ``elapsed``. Readings above 16.384 m cannot come from the X4
(its distance field ends there; the files hold a few 132299.27 and 250000.0): they are
stored as no-returns (0.0) and counted in ``metadata["impossible_readings"]``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..core import _poses
from ._log import LaserLog, SensorInfo, shared_angles
from ._text import LogFormatError, check_coordinates, check_stamp, numbers, read_lines, readings

__all__ = ["read_x4"]

_X4_LARGEST_M = 16.384  # the X4's distance field (mm * 4 in 16 bits) ends here


def read_x4(path) -> LaserLog:
    """Read a YDLIDAR X4 dataset file (gzip or not) into a LaserLog (m, rad, s).

    Raises
    ------
    LogFormatError : a line that is not comma-separated numbers, has no ranges, a
        negative range or a negative elapsed time (with the file and line number), or a
        file without scans.
    """
    heads, ranges, lines = [], [], []
    invalid = 0  # non-finite or absurd readings, stored as no-returns
    for lineno, text in read_lines(path):
        if not text.strip():
            continue
        toks = [t.strip() for t in text.split(",")]
        if toks[-1] == "":  # a trailing comma
            toks.pop()
        if len(toks) < 4:
            raise LogFormatError(
                path,
                lineno,
                f"need distance, angle change, elapsed time and at least one range, got {len(toks)} value(s)",
            )
        head3 = numbers(toks[:3], path, lineno, "X4 scan")
        check_coordinates(head3[:2], path, lineno, "X4 scan")
        check_stamp(float(head3[2]), path, lineno, "X4 scan (elapsed)")
        r, bad = readings(toks[3:], path, lineno, "X4 scan", first=4)
        invalid += bad
        v = np.concatenate([head3, r])
        if (v[3:] < 0).any():
            raise LogFormatError(path, lineno, f"range {int(np.argmax(v[3:] < 0)) + 1} is negative")
        if v[2] < 0 and heads:
            raise LogFormatError(path, lineno, f"elapsed time is negative ({v[2]} s)")
        heads.append(v[:3])
        ranges.append(v[3:])
        lines.append(lineno)
    if not ranges:
        raise LogFormatError(path, None, "no scan lines: empty file")

    head = np.array(heads)
    moving = head[1:, 0] != 0.0
    steps = np.column_stack(
        [head[1:, 0] / 1000.0, np.zeros(len(head) - 1), np.where(moving, 0.0, -np.radians(head[1:, 1]))]
    )
    odometry = _poses.chain(np.zeros(3), steps)
    times = np.concatenate([[0.0], np.cumsum(head[1:, 2])])
    if (np.diff(times) <= 0).any():
        k = int(np.argmax(np.diff(times) <= 0)) + 1
        warnings.warn(f"{path}: scan timestamps do not increase (first at line {lines[k]})", stacklevel=2)

    impossible = int(sum(np.count_nonzero(r > _X4_LARGEST_M) for r in ranges))
    ranges = [np.where(r > _X4_LARGEST_M, 0.0, r) for r in ranges]
    layouts: dict[int, np.ndarray] = {}
    for r in ranges:
        if r.size not in layouts:
            layouts[r.size] = shared_angles(-2.0 * np.pi * np.arange(r.size) / r.size)
    angles = [layouts[r.size] for r in ranges]

    sensor = SensorInfo(
        name="YDLIDAR X4",
        fov=2.0 * np.pi,
        min_range=0.12,
        max_range=10.0,
        angle_convention="-i * 360 deg / n (the X4 turns clockwise), beam 0 ahead",
        mount=(0.0, 0.0, 0.0),
    )
    metadata = {
        "first_line_pose_change": head[0].tolist(),
        "impossible_readings": impossible,
        "invalid_readings": invalid,
        "no_return_readings": int(sum(np.count_nonzero(r == 0.0) for r in ranges)),
        "straight_lines_with_angle_ignored": int(np.count_nonzero(moving & (head[1:, 1] != 0.0))),
    }
    return LaserLog(
        times=times,
        ranges=ranges,
        angles=angles,
        odometry=odometry,
        reference_poses=None,
        odometry_stream=None,
        sensor=sensor,
        source=str(Path(path)),
        format="x4",
        metadata=metadata,
    )
