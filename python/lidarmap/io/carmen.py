"""CARMEN logs (``.clf`` / ``.log``, plain or gzip): FLASER, ROBOTLASER1 and ODOM messages.

Message layouts (one message per line, whitespace-separated)::

    FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp
    ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp
    ROBOTLASER1 laser_type start_angle fov angular_resolution max_range accuracy remission_mode
        n r_1 .. r_n m e_1 .. e_m laser_x laser_y laser_theta robot_x robot_y robot_theta
        tv rv forward_safety_dist side_safety_dist turn_axis ipc_timestamp ipc_hostname logger_timestamp

Ranges are in m, angles in rad. Scan times are the ipc_timestamp (3rd token from the end),
the field the Freiburg ``.relations`` files refer to. Comment lines (``#``) and every other
message type (PARAM, SYNC, NEFF, TRUEPOS, RAWLASER*, ...) are skipped and counted in
``metadata["ignored_messages"]``; a FLASER, ROBOTLASER1 or ODOM line with the wrong token
count, a non-numeric or non-finite value, a time stamp beyond +-1e12 s, a pose value beyond
+-1e9, or a line that is not a message at all raises LogFormatError naming the file and line.
A range reading that is not finite (nan, inf) or above 1e6 m is a no-return, counted in
``metadata["invalid_readings"]``.

Beam angles of FLASER (which does not carry them; field of view 180 degrees), ``beam_angles``:

* ``"auto"`` (default): an odd count n (181, 361) spans the field, beam i at
  -90 deg + i * 180 deg / (n - 1); an even count n (180, 360) starts at -90 deg with a step
  of 180 deg / n (1 deg, 0.5 deg), i.e. -90 .. 89 (89.5) deg. The Intel and ACES corrected
  logs (180 beams) give their sharpest maps with this even-count rule: projected with
  their own poses into 5 cm cells, the hits fill 26,436 (Intel) and 27,592 (ACES) cells,
  against 28,665 and 30,234 when the 180 beams are spread over -90 .. 90 deg, and more for
  every other start angle from -90.75 to -89.25 deg (0.25 deg apart, with either step).
* ``"spread"``: every count spans the field, beam i at -90 deg + i * 180 deg / (n - 1).
* an array of n angles (rad), used as given.

ROBOTLASER1 carries its own start angle and resolution (beam i at start + i * resolution).

No-return readings are stored as 0.0 (``lidarmap.io.NO_RETURN``). The SICK scanners of these
logs report "no echo" as their maximum code (81.91 m in MIT CSAIL, 81.83 m in Intel, 50 m in
ACES). With ``max_range=None`` the file's largest reading is taken as that code when it
occurs at least 10 times, and every reading at or above it is flagged; a number sets the
threshold (m) explicitly. ROBOTLASER1 lines carry their maximum range.

GMapping-corrected logs (Stachniss's ``*-corrected.log``, recognised by their NEFF lines, or
``corrected=True``): the FLASER pose and odom triplets both hold the corrected pose, which
becomes ``reference_poses``. The ODOM lines there are re-anchored at every corrected pose:
after scan k they read pose_k * (raw odometry motion since scan k), and the line that
closes each scan (ipc_timestamp 0) repeats pose_k. ``odometry`` is therefore rebuilt from
them as a raw chain: o_0 = the last ODOM pose before scan 0 (the corrected pose 0 if there
is none), o_{k+1} = o_k * inv(pose_k) * (last ODOM pose before scan k+1); the
``odometry_stream`` keeps the ODOM lines as written. A corrected log whose ODOM lines hold no
raw motion (they repeat the corrected poses, so the chain stands still at most scans while
the robot moves) gets ``odometry`` None, a warning and ``metadata["odometry"]`` saying why.
In other logs ``odometry`` is the FLASER odom triplet and ``reference_poses`` is None.
"""

from __future__ import annotations

import re
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from ..core import _poses
from ._log import LaserLog, SensorInfo, shared_angles
from ._text import LogFormatError, check_coordinates, check_stamp, numbers, read_lines, readings

__all__ = ["read_carmen", "flaser_angles"]

_MESSAGE_NAME = re.compile(r"^[A-Z][A-Z0-9_]*$")
_FLASER_LAYOUT = "FLASER n r_1..r_n x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp"
_ODOM_LAYOUT = "ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp"
_MARKER_MIN_COUNT = 10  # a maximum reading repeated this often is the sensor's no-echo code


def flaser_angles(n: int, convention: str = "auto") -> np.ndarray:
    """Beam angles (rad) of an n-beam 180-degree FLASER scan (see the module docstring)."""
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(f"n must be a whole number of beams >= 2, got {n}")
    n = int(n)
    if convention not in ("auto", "spread"):
        raise ValueError(f"beam_angles must be 'auto', 'spread' or an array of angles, got {convention!r}")
    step = np.pi / n if (convention == "auto" and n % 2 == 0) else np.pi / (n - 1)
    return -np.pi / 2 + step * np.arange(n)


def _beam_count(tok: str, path, lineno: int, kind: str) -> int:
    try:
        n = int(tok)
    except ValueError:
        raise LogFormatError(path, lineno, f"{kind}: beam count {tok!r} is not a whole number") from None
    if n < 1:
        raise LogFormatError(path, lineno, f"{kind}: beam count must be positive, got {n}")
    return n


def _check_ranges(r: np.ndarray, path, lineno: int, kind: str) -> np.ndarray:
    if (r < 0).any():
        k = int(np.argmax(r < 0))
        raise LogFormatError(path, lineno, f"{kind}: range {k + 1} is negative ({r[k]} m)")
    return r


class _Parsed:
    """What one pass over the file collects."""

    def __init__(self):
        self.flaser: list[tuple[int, np.ndarray, np.ndarray, float, int]] = []  # line, ranges, 6 poses, t, #odom before
        self.robotlaser: list[tuple[int, np.ndarray, np.ndarray, float, tuple[float, float, float]]] = []
        self.odom: list[np.ndarray] = []  # (t, x, y, theta)
        self.ignored: Counter = Counter()
        self.invalid_readings = 0  # non-finite or absurd ranges, stored as no-returns


def _parse(path) -> _Parsed:
    out = _Parsed()
    for lineno, text in read_lines(path):
        toks = text.split()
        if not toks or toks[0].startswith("#"):
            continue
        kind = toks[0]
        if kind == "FLASER":
            if len(toks) < 2:
                raise LogFormatError(path, lineno, f"FLASER without a beam count; expected {_FLASER_LAYOUT}")
            n = _beam_count(toks[1], path, lineno, kind)
            if len(toks) != n + 11:
                raise LogFormatError(
                    path, lineno, f"FLASER with n={n} beams needs {n + 11} tokens ({_FLASER_LAYOUT}), got {len(toks)}"
                )
            # ranges (a non-finite reading is a no-return), the two pose triplets and the
            # ipc_timestamp (the hostname is not a number)
            r, bad = readings(toks[2 : n + 2], path, lineno, "FLASER")
            out.invalid_readings += bad
            ranges = _check_ranges(r, path, lineno, kind)
            v = numbers(toks[n + 2 : n + 8] + [toks[n + 8]], path, lineno, "FLASER", first=n + 1)
            check_coordinates(v[:6], path, lineno, "FLASER")
            check_stamp(float(v[6]), path, lineno, "FLASER")
            out.flaser.append((lineno, ranges, v[:6], float(v[6]), len(out.odom)))
        elif kind == "ODOM":
            if len(toks) != 10:
                raise LogFormatError(path, lineno, f"ODOM needs 10 tokens ({_ODOM_LAYOUT}), got {len(toks)}")
            v = numbers(toks[1:8], path, lineno, "ODOM")
            check_coordinates(v[:3], path, lineno, "ODOM")
            check_stamp(float(v[6]), path, lineno, "ODOM")
            out.odom.append(np.array([v[6], v[0], v[1], v[2]]))
        elif kind == "ROBOTLASER1":
            out.robotlaser.append(_parse_robotlaser(toks, path, lineno, out))
        elif _MESSAGE_NAME.match(kind):
            out.ignored[kind] += 1
        else:
            raise LogFormatError(path, lineno, f"not a CARMEN message (the line starts with {kind[:40]!r})")
    return out


def _parse_robotlaser(toks: list[str], path, lineno: int, out: _Parsed):
    kind = "ROBOTLASER1"
    if len(toks) < 10:
        raise LogFormatError(path, lineno, f"ROBOTLASER1 too short ({len(toks)} tokens)")
    n = _beam_count(toks[8], path, lineno, kind)
    if len(toks) < n + 10:
        raise LogFormatError(path, lineno, f"ROBOTLASER1 with n={n} beams is cut short ({len(toks)} tokens)")
    try:
        m = int(toks[9 + n])
    except ValueError:
        raise LogFormatError(
            path, lineno, f"ROBOTLASER1: remission count {toks[9 + n]!r} is not a whole number"
        ) from None
    expected = n + max(m, 0) + 24
    if m < 0 or len(toks) != expected:
        raise LogFormatError(
            path, lineno, f"ROBOTLASER1 with {n} beams and {m} remissions needs {expected} tokens, got {len(toks)}"
        )
    head = numbers(toks[2:8], path, lineno, kind)  # start, fov, resolution, max range, accuracy, remission mode
    r, bad = readings(toks[9 : 9 + n], path, lineno, kind)
    out.invalid_readings += bad
    ranges = _check_ranges(r, path, lineno, kind)
    tail = numbers(toks[10 + n + m : 10 + n + m + 6] + [toks[-3]], path, lineno, kind)
    check_coordinates(tail[:6], path, lineno, kind)
    check_stamp(float(tail[6]), path, lineno, kind)
    if not (0.0 < head[2] < 1e3 and 0.0 < head[3] and abs(head[0]) < 1e3):
        raise LogFormatError(
            path,
            lineno,
            f"{kind}: start angle {head[0]!r}, resolution {head[2]!r} rad or maximum range {head[3]!r} m out of range",
        )
    laser, robot = tail[0:3], tail[3:6]
    # pose of the laser in the robot frame, then the geometry of the scan
    mount = tuple(float(v) for v in _poses.between(robot, laser))
    geometry = (float(head[0]), float(head[2]), float(head[3]), float(head[1]))
    return lineno, ranges, robot, float(tail[6]), (geometry, mount)


def _no_return_threshold(all_ranges: np.ndarray, max_range: float | None, path) -> tuple[float, bool]:
    """The reading (m) at or above which beams are no-returns, and whether a code was found."""
    if max_range is not None:
        v = float(max_range)
        if not (v > 0.0):
            raise ValueError(f"max_range must be a positive number of metres, got {max_range}")
        return v, True
    top = float(all_ranges.max())
    found = top > 0.0 and int(np.count_nonzero(all_ranges == top)) >= _MARKER_MIN_COUNT
    return top, found


def _corrected_raw_odometry(poses: np.ndarray, odom_xyz: np.ndarray, odom_before: np.ndarray) -> np.ndarray:
    """The raw odometry chain hidden in a GMapping-corrected log (see the module docstring)."""
    n = poses.shape[0]
    last = odom_before - 1  # index of the last ODOM line before each scan, -1 if none
    start = odom_xyz[last[0]] if last[0] >= 0 else poses[0]
    inc = np.zeros((n - 1, 3))
    moved = odom_before[1:] > odom_before[:-1]  # some ODOM line between scans k and k+1
    if moved.any():
        k = np.nonzero(moved)[0]
        inc[k] = _poses.between(poses[k], odom_xyz[last[k + 1]])
    return _poses.chain(start, inc)


def _without_raw_odometry(reference: np.ndarray, odometry: np.ndarray) -> int:
    """Steps where a corrected log's rebuilt odometry stands exactly still while its corrected
    pose moves (more than 1 mm or 1 mrad), when they are more than half of all steps, else 0.

    Some corrected logs (Orebro's) write no raw odometry at all: each ODOM line repeats the
    corrected pose of the scan before it, so the rebuilt chain stands still at almost every
    scan and its rare moves copy the reference. A robot's odometry reads exactly zero only
    while it stands, and a corrected log holds a scan only after the robot moved."""
    if len(reference) < 3:
        return 0
    ref = _poses.between(reference[:-1], reference[1:])
    odo = _poses.between(odometry[:-1], odometry[1:])
    moved = (np.hypot(ref[:, 0], ref[:, 1]) > 1e-3) | (np.abs(ref[:, 2]) > 1e-3)
    still = int(np.count_nonzero(moved & np.all(odo == 0.0, axis=1)))
    return still if 2 * still > len(ref) else 0


def _warn_time_order(times: np.ndarray, lines: list[int], path) -> None:
    back = np.nonzero(np.diff(times) <= 0)[0]
    if back.size:
        warnings.warn(
            f"{path}: {back.size} scan timestamp(s) do not increase (first at line {lines[back[0] + 1]})", stacklevel=3
        )


def read_carmen(
    path, *, beam_angles="auto", max_range: float | None = None, laser: str = "auto", corrected: bool | None = None
) -> LaserLog:
    """Read a CARMEN log into a LaserLog (m, rad, s).

    Parameters
    ----------
    path : the ``.clf`` / ``.log`` file, gzip-compressed or not (detected by content).
    beam_angles : FLASER beam angles: "auto", "spread" or an array of n angles in rad
        (see the module docstring for the conventions and how "auto" was chosen).
    max_range : reading (m) at or above which a beam is a no-return (stored as 0.0);
        None detects the sensor's no-echo code (the file's largest reading, if repeated).
    laser : "FLASER", "ROBOTLASER1" or "auto" (FLASER when the file has any, else ROBOTLASER1).
    corrected : treat the file as a GMapping-corrected log (reference poses from FLASER,
        raw odometry rebuilt from ODOM); None decides by the presence of NEFF lines.

    Raises
    ------
    LogFormatError : a malformed FLASER/ROBOTLASER1/ODOM line or non-message line (with the
        file and line number), or a file without laser scans.
    """
    if laser not in ("auto", "FLASER", "ROBOTLASER1"):
        raise ValueError(f"laser must be 'auto', 'FLASER' or 'ROBOTLASER1', got {laser!r}")
    p = _parse(path)
    if laser == "auto":
        laser = "FLASER" if p.flaser or not p.robotlaser else "ROBOTLASER1"
    records = p.flaser if laser == "FLASER" else p.robotlaser
    if not records:
        what = "no FLASER lines" if laser == "FLASER" else "no ROBOTLASER1 lines"
        raise LogFormatError(path, None, f"{what}: not a CARMEN laser log, or an empty one")
    if corrected is None:
        corrected = p.ignored.get("NEFF", 0) > 0

    lines = [r[0] for r in records]
    times = np.array([r[3] for r in records])
    ranges = [r[1] for r in records]
    all_ranges = np.concatenate(ranges)
    odom_stream = np.array(p.odom).reshape(-1, 4) if p.odom else None

    odometry_note = ""
    if laser == "FLASER":
        angles, convention = _flaser_layouts([r.size for r in ranges], beam_angles)
        threshold, code_found = _no_return_threshold(all_ranges, max_range, path)
        if code_found:
            ranges = [np.where(r >= threshold, 0.0, r) for r in ranges]
        pose6 = np.array([r[2] for r in records])
        if corrected:
            reference = pose6[:, 0:3]
            odometry = (
                _corrected_raw_odometry(reference, odom_stream[:, 1:4], np.array([r[4] for r in records]))
                if odom_stream is not None
                else None
            )
            still = 0 if odometry is None else _without_raw_odometry(reference, odometry)
            if still:
                odometry = None
                odometry_note = (
                    f"none: the ODOM lines repeat the corrected poses ({still} of {len(reference) - 1} "
                    "steps stand still while the corrected pose moves)"
                )
                warnings.warn(
                    f"{path}: no raw odometry (the ODOM lines repeat the corrected poses: {still} of "
                    f"{len(reference) - 1} steps stand still while the corrected pose moves); "
                    "the log is read without odometry",
                    stacklevel=2,
                )
        else:
            reference, odometry = None, pose6[:, 3:6]
        mount = (0.0, 0.0, 0.0)
        fov = np.pi
        name = "laser scanner (CARMEN FLASER)"
    else:
        if max_range is not None:
            _no_return_threshold(all_ranges, max_range, path)  # validates the number
        geometries, layouts, angles = set(), {}, []
        for i, r in enumerate(records):
            (start, res, line_max, fov), n = r[4][0], r[1].size
            geometries.add((start, res))
            if (start, res, n) not in layouts:
                layouts[(start, res, n)] = shared_angles(start + res * np.arange(n))
            angles.append(layouts[(start, res, n)])
            ranges[i] = np.where(r[1] >= (line_max if max_range is None else float(max_range)), 0.0, r[1])
        start, res, threshold, fov = records[0][4][0]
        threshold = threshold if max_range is None else float(max_range)
        code_found = True
        convention = (
            f"from each ROBOTLASER1 line: start {np.degrees(start):.2f} deg, "
            f"step {np.degrees(res):.4f} deg" + (" (varies)" if len(geometries) > 1 else "")
        )
        reference, odometry = None, np.array([r[2] for r in records])
        mount = records[0][4][1]
        name = "laser scanner (CARMEN ROBOTLASER1)"

    _warn_time_order(times, lines, path)
    sensor = SensorInfo(
        name=name,
        fov=float(fov),
        min_range=0.0,
        max_range=float(threshold),
        angle_convention=convention,
        mount=mount,
    )
    flagged = int(sum(np.count_nonzero(r == 0.0) for r in ranges))
    metadata = {
        "laser_message": laser,
        "corrected_log": bool(corrected),
        "no_return_code_m": float(threshold) if code_found else None,
        "no_return_readings": flagged,
        "invalid_readings": p.invalid_readings,
        "ignored_messages": dict(sorted(p.ignored.items())),
        "first_line": lines[0],
    }
    if odometry_note:
        metadata["odometry"] = odometry_note
    return LaserLog(
        times=times,
        ranges=ranges,
        angles=angles,
        odometry=odometry,
        reference_poses=reference,
        odometry_stream=odom_stream,
        sensor=sensor,
        source=str(Path(path)),
        format="carmen",
        metadata=metadata,
    )


def _flaser_layouts(counts: list[int], beam_angles) -> tuple[list[np.ndarray], str]:
    """One shared angle array per beam count, and the convention in words."""
    if isinstance(beam_angles, str):
        table = {n: shared_angles(flaser_angles(n, beam_angles)) for n in set(counts)}
        if beam_angles == "auto":
            convention = "FLASER 180 deg: odd n at -90 + i*180/(n-1) deg, even n at -90 + i*180/n deg"
        else:
            convention = "FLASER 180 deg: -90 + i*180/(n-1) deg for every n"
        return [table[n] for n in counts], convention
    a = shared_angles(np.asarray(beam_angles, dtype=np.float64).ravel())
    if not np.isfinite(a).all():
        raise ValueError("beam_angles must be finite (rad)")
    bad = sorted({n for n in counts if n != a.size})
    if bad:
        raise ValueError(f"beam_angles has {a.size} angles but the log has scans of {bad} beams")
    return [a] * len(counts), f"given: {a.size} angles from {np.degrees(a[0]):.3f} to {np.degrees(a[-1]):.3f} deg"
