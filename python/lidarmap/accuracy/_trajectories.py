"""Trajectories (N, 4) [t s, x m, y m, theta rad]: TUM files, frames, poses looked up and
associated by time, and the summary of absolute errors the metrics report (see
:mod:`lidarmap.accuracy.metrics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..io._text import LogFormatError, numbers, read_lines
from ..core._poses import wrap_angle
from ..core._validate import as_pose, real


# ------------------------------------------------------------------ trajectories and TUM files


def as_trajectory(value, name: str = "trajectory", *, min_length: int = 1) -> np.ndarray:
    """Return ``value`` as a finite (N, 4) float64 array [t s, x m, y m, theta rad]."""
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"{name} must be a numeric (N, 4) array [t, x, y, theta], got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must have shape (N, 4) with rows [t s, x m, y m, theta rad], got shape {arr.shape}")
    if arr.shape[0] < min_length:
        raise ValueError(f"{name} needs at least {min_length} pose(s), got {arr.shape[0]}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} has NaN or inf values")
    return arr


def write_tum(path, trajectory) -> None:
    """Write a trajectory (N, 4) [t s, x m, y m, theta rad] as a TUM file
    ``timestamp x y z qx qy qz qw`` (z = 0, unit quaternion of the yaw theta about z)."""
    traj = as_trajectory(trajectory)
    half = traj[:, 3] / 2.0
    with open(path, "w", encoding="ascii") as fh:
        fh.write("# timestamp x y z qx qy qz qw\n")
        for (t, x, y, _), qz, qw in zip(traj, np.sin(half), np.cos(half)):
            fh.write(f"{t:.6f} {x:.6f} {y:.6f} 0 0 0 {qz:.9f} {qw:.9f}\n")


def _lines_of_eight(path, needs: str, what: str):
    """(line number, its 8 numbers) of every line of ``path`` but blank ones and ``#`` comments;
    a line of another length raises LogFormatError ``"{needs}, got N"`` with its number."""
    for lineno, text in read_lines(path):
        toks = text.split()
        if not toks or toks[0].startswith("#"):
            continue
        if len(toks) != 8:
            raise LogFormatError(path, lineno, f"{needs}, got {len(toks)}")
        yield lineno, numbers(toks, path, lineno, what)


def read_tum(path) -> np.ndarray:
    """Read a TUM trajectory file into (N, 4) [t s, x m, y m, theta rad].

    theta is the yaw of the quaternion, atan2(2 (qw qz + qx qy), qw^2 + qx^2 - qy^2 - qz^2)
    (the same for a quaternion rounded off its unit length as for the unit one); z and
    any roll and pitch are dropped. Lines starting with ``#`` are comments. A line without
    8 numbers or with a zero quaternion raises LogFormatError with its line number.
    """
    rows = []
    for lineno, values in _lines_of_eight(path, "a TUM line needs 8 values (timestamp x y z qx qy qz qw)", "TUM pose"):
        t, x, y, _, qx, qy, qz, qw = values
        if qx * qx + qy * qy + qz * qz + qw * qw == 0.0:
            raise LogFormatError(path, lineno, "the quaternion is zero")
        rows.append((t, x, y, math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)))
    if not rows:
        raise LogFormatError(path, None, "no poses: empty TUM file")
    return np.array(rows)


def transform_trajectory(pose, trajectory) -> np.ndarray:
    """Apply the rigid motion ``pose`` (x m, y m, phi rad) to every pose of a trajectory."""
    traj = as_trajectory(trajectory)
    x, y, phi = as_pose(pose, "pose")
    c, s = math.cos(phi), math.sin(phi)
    out = traj.copy()
    out[:, 1] = x + c * traj[:, 1] - s * traj[:, 2]
    out[:, 2] = y + s * traj[:, 1] + c * traj[:, 2]
    out[:, 3] = wrap_angle(traj[:, 3] + phi)
    return out


# ------------------------------------------------------------------ association by time


def lookup_poses(trajectory, times, *, max_dt: float, interpolate: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Poses (K, 3) of a trajectory at the given times (K,) s, and a mask (K,) of the found ones.

    Nearest: the pose with the closest timestamp, found when at most ``max_dt`` s away.
    Interpolated: between the poses just before and just after the time, found when both are
    within ``max_dt`` s of it (or one has exactly that time). Rows not found are NaN.
    """
    poses, ok, _, _ = _lookup(trajectory, times, max_dt, interpolate)
    return poses, ok


def _lookup(trajectory, times, max_dt, interpolate):
    """lookup_poses, plus the index of the nearest pose (in time order) and its time offset."""
    traj = as_trajectory(trajectory)
    dt_max = real(max_dt, "max_dt", "s", minimum=0.0)
    t = np.asarray(times, dtype=np.float64).ravel()
    traj = traj[np.argsort(traj[:, 0], kind="stable")]
    ts = traj[:, 0]
    hi = np.clip(np.searchsorted(ts, t, side="left"), 0, ts.size - 1)  # first pose at or after t
    lo = np.clip(hi - 1, 0, ts.size - 1)
    nearest = np.where(np.abs(ts[lo] - t) < np.abs(ts[hi] - t), lo, hi)
    offset = np.abs(ts[nearest] - t)
    out = np.full((t.size, 3), np.nan)
    if not interpolate:
        ok = offset <= dt_max
        out[ok] = traj[nearest[ok], 1:4]
        return out, ok, nearest, offset
    exact = ts[hi] == t
    ok = exact | ((ts[lo] <= t) & (ts[hi] >= t) & (t - ts[lo] <= dt_max) & (ts[hi] - t <= dt_max))
    span = ts[hi] - ts[lo]
    w = np.where(exact, 1.0, (t - ts[lo]) / np.where(span > 0, span, 1.0))[ok]
    a, b = traj[lo[ok], 1:4], traj[hi[ok], 1:4]
    out[ok, 0:2] = a[:, 0:2] + w[:, None] * (b[:, 0:2] - a[:, 0:2])
    out[ok, 2] = wrap_angle(a[:, 2] + w * wrap_angle(b[:, 2] - a[:, 2]))
    return out, ok, nearest, offset


def associate(estimate, reference, *, max_dt: float = 0.01, interpolate: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Pair the poses of two trajectories by timestamp: (est (K, 4), ref (K, 4)), in reference order.

    Each reference pose gets the estimate at its time (see lookup_poses); with the nearest
    rule an estimate pose is used at most once (for the reference pose closest in time), as
    TUM's associate.py does. The returned estimate rows carry the reference timestamps.
    """
    ref = as_trajectory(reference, "reference")
    est = as_trajectory(estimate, "estimate")
    poses, ok, nearest, offset = _lookup(est, ref[:, 0], max_dt, interpolate)
    if not interpolate:
        cand = np.nonzero(ok)[0]
        cand = cand[np.argsort(offset[cand], kind="stable")]  # closest first
        _, first = np.unique(nearest[cand], return_index=True)
        ok = np.zeros_like(ok)
        ok[cand[first]] = True
    return np.column_stack([ref[ok, 0], poses[ok]]), ref[ok]


# ------------------------------------------------------------------ statistics


@dataclass(frozen=True)
class ErrorStats:
    """Summary of absolute errors (the unit is the caller's: m or deg)."""

    rmse: float
    mean: float
    median: float
    std: float
    max: float
    count: int

    @classmethod
    def of(cls, errors) -> "ErrorStats":
        e = np.abs(np.asarray(errors, dtype=np.float64))
        if e.size == 0:
            nan = float("nan")
            return cls(nan, nan, nan, nan, nan, 0)
        return cls(
            float(np.sqrt(np.mean(e * e))),
            float(e.mean()),
            float(np.median(e)),
            float(e.std()),
            float(e.max()),
            int(e.size),
        )
