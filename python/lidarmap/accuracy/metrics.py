"""Trajectory and map evaluation: TUM files, ATE, RPE, Kümmerle relation error, obstacle table.

A trajectory is an (N, 4) float64 array of rows [t s, x m, y m, theta rad] (robot poses in
the plane). TUM files (``timestamp x y z qx qy qz qw``, read by evo) hold the same with
z = 0 and the yaw as a quaternion about z.

* ATE (absolute trajectory error): the translation error of each associated pose,
  optionally after the rigid SE(2) alignment that minimises it (Umeyama 1991 / Horn 1987,
  no scale), summarised as RMSE, mean, median, std and max in m.
* RPE (relative pose error): for pose pairs (i, j) a fixed number of frames or metres
  apart, E = inv(inv(ref_i) ref_j) (inv(est_i) est_j); translation |E_xy| in m, rotation
  |E_theta| in deg.
* Relation error (Kümmerle et al. 2009, "On measuring the accuracy of SLAM algorithms",
  Autonomous Robots 27:397-407, eq. 2 and its tables): for each ground-truth relation
  delta*_ij (pose at t_j in the frame at t_i), delta_ij = inv(x_i) x_j of our trajectory and
  the error e = delta*_ij^-1 delta_ij; the translation error is |e_xy| (m), the rotation error
  |wrap(e_theta)| (deg), reported as mean +- standard deviation of these absolute errors,
  as the published tables do.
* The obstacle table of the thesis (Tables 2-3): true and map distances in mm, the absolute
  error and its mean (MAE).

Poses are looked up by timestamp: the nearest pose within ``max_dt`` seconds, or with
``interpolate=True`` a linear interpolation (heading along the shorter arc) between the two
poses around the time, both within ``max_dt`` of it.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..core._poses import between, wrap_angle
from ..core._validate import as_pose
from ..io._text import LogFormatError, numbers, read_lines

__all__ = [
    "AteResult",
    "ErrorStats",
    "ObstacleTable",
    "RelationResult",
    "RpeResult",
    "align_se2",
    "as_trajectory",
    "associate",
    "ate",
    "evaluate",
    "lookup_poses",
    "obstacle_table",
    "read_relations",
    "read_tum",
    "relation_error",
    "rpe",
    "transform_trajectory",
    "write_tum",
]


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


def read_tum(path) -> np.ndarray:
    """Read a TUM trajectory file into (N, 4) [t s, x m, y m, theta rad].

    theta is the yaw of the quaternion, atan2(2 (qw qz + qx qy), qw^2 + qx^2 - qy^2 - qz^2)
    (the same for a quaternion rounded off its unit length as for the unit one); z and
    any roll and pitch are dropped. Lines starting with ``#`` are comments. A line without
    8 numbers or with a zero quaternion raises LogFormatError with its line number.
    """
    rows = []
    for lineno, text in read_lines(path):
        toks = text.split()
        if not toks or toks[0].startswith("#"):
            continue
        if len(toks) != 8:
            raise LogFormatError(
                path, lineno, f"a TUM line needs 8 values (timestamp x y z qx qy qz qw), got {len(toks)}"
            )
        t, x, y, _, qx, qy, qz, qw = numbers(toks, path, lineno, "TUM pose")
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
    dt_max = _nonnegative(max_dt, "max_dt")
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


def _nonnegative(value, name: str) -> float:
    v = float(value)
    if not (v >= 0.0) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number >= 0, got {value}")
    return v


# ------------------------------------------------------------------ ATE


def align_se2(source_xy, target_xy) -> np.ndarray:
    """The rigid motion (x m, y m, phi rad) taking points ``source_xy`` (K, 2) closest to
    ``target_xy`` (K, 2) in the least-squares sense, no scale (Umeyama 1991 in 2-D,
    with the reflection guard det R = +1). Needs K >= 2."""
    src = np.asarray(source_xy, dtype=np.float64)
    dst = np.asarray(target_xy, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2 or src.shape != dst.shape:
        raise ValueError(
            f"source_xy and target_xy must be (K, 2) arrays of equal shape, got {src.shape} and {dst.shape}"
        )
    if src.shape[0] < 2:
        raise ValueError(f"an SE(2) alignment needs at least 2 associated positions, got {src.shape[0]}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    cov = (dst - mu_d).T @ (src - mu_s)
    U, _, Vt = np.linalg.svd(cov)
    D = np.diag([1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0])
    R = U @ D @ Vt
    t = mu_d - R @ mu_s
    return np.array([t[0], t[1], math.atan2(R[1, 0], R[0, 0])])


@dataclass(frozen=True)
class AteResult:
    """ATE: ``translation`` statistics in m over ``matched`` associated poses, the
    ``alignment`` (x m, y m, phi rad) applied to the estimate (zeros when not aligned) and the
    per-pose ``errors`` (K,) in m."""

    translation: ErrorStats
    alignment: np.ndarray
    matched: int
    errors: np.ndarray = field(repr=False)


def ate(estimate, reference, *, align: bool = True, max_dt: float = 0.01, interpolate: bool = False) -> AteResult:
    """Absolute trajectory error of ``estimate`` against ``reference`` (both (N, 4) trajectories).

    Poses are associated by time (see associate); with ``align`` the estimate is first moved by
    the SE(2) motion that best fits its positions to the reference's (no scale).
    """
    est, ref = associate(estimate, reference, max_dt=max_dt, interpolate=interpolate)
    if est.shape[0] == 0:
        raise ValueError(f"no poses of the estimate are within max_dt={max_dt} s of a reference pose")
    motion = align_se2(est[:, 1:3], ref[:, 1:3]) if align else np.zeros(3)
    moved = transform_trajectory(motion, est)
    errors = np.hypot(moved[:, 1] - ref[:, 1], moved[:, 2] - ref[:, 2])
    return AteResult(ErrorStats.of(errors), motion, int(errors.size), errors)


ATE_DEFINITION = "ATE: RMSE of the positions after the best SE(2) alignment, reference interpolated at each pose's time"


def trajectory_ate(estimate, reference, *, max_dt: float = 0.05, min_fraction: float = 0.0) -> AteResult:
    """The ATE lidarmap reports everywhere (``replay``, ``demo``, ``eval``, ``figures``,
    ``tune``, the benchmarks): the reference is interpolated at each estimate pose's time
    (poses it does not cover within ``max_dt`` s are left out), the estimate moved by the
    best SE(2) alignment of its positions (no scale), and the RMSE of the position errors
    (m) taken.

    Raises ValueError when fewer than 2 poses, or fewer than ``min_fraction`` of the
    estimate's poses, pair with the reference, saying how many did.
    """
    est = as_trajectory(estimate, "estimate")
    truth, ok = lookup_poses(reference, est[:, 0], max_dt=_nonnegative(max_dt, "max_dt"), interpolate=True)
    n, k = len(est), int(ok.sum())
    if k < 2 or k < min_fraction * n:
        raise ValueError(
            f"only {k} of {n} poses pair with a reference pose within {max_dt} s "
            f"(needed: {max(2, math.ceil(min_fraction * n))}); is it the right reference, on the same clock?"
        )
    ref = np.column_stack([est[ok, 0], truth[ok]])
    return ate(est[ok], ref, align=True, max_dt=0.0)


# ------------------------------------------------------------------ RPE


@dataclass(frozen=True)
class RpeResult:
    """RPE over ``pairs`` pose pairs ``delta`` frames or metres apart (``unit``):
    ``translation`` in m, ``rotation`` in deg."""

    translation: ErrorStats
    rotation: ErrorStats
    pairs: int
    delta: float
    unit: str


def rpe(
    estimate, reference, *, delta: float = 1, unit: str = "frames", max_dt: float = 0.01, interpolate: bool = False
) -> RpeResult:
    """Relative pose error of ``estimate`` against ``reference`` (both (N, 4) trajectories).

    After association by time, every associated pose i is paired with j = i + delta
    (``unit="frames"``, delta a whole number >= 1) or with the first j whose reference path
    from i is at least delta m long (``unit="m"``). For each pair
    E = inv(inv(ref_i) ref_j) (inv(est_i) est_j): translation error |E_xy| m, rotation |E_theta| deg.
    """
    if unit not in ("frames", "m"):
        raise ValueError(f"unit must be 'frames' or 'm', got {unit!r}")
    est, ref = associate(estimate, reference, max_dt=max_dt, interpolate=interpolate)
    n = est.shape[0]
    if unit == "frames":
        if isinstance(delta, bool) or int(delta) != delta or delta < 1:
            raise ValueError(f"delta in frames must be a whole number >= 1, got {delta}")
        i = np.arange(max(n - int(delta), 0))
        j = i + int(delta)
    else:
        d = float(delta)
        if not (d > 0.0) or not math.isfinite(d):
            raise ValueError(f"delta in m must be positive, got {delta}")
        path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(ref[:, 1]), np.diff(ref[:, 2])))])
        j_all = np.searchsorted(path, path + d - 1e-12, side="left")
        i = np.nonzero(j_all < n)[0]
        j = j_all[i]
    e = between(between(ref[i, 1:4], ref[j, 1:4]), between(est[i, 1:4], est[j, 1:4]))
    return RpeResult(
        ErrorStats.of(np.hypot(e[:, 0], e[:, 1])), ErrorStats.of(np.degrees(e[:, 2])), int(i.size), float(delta), unit
    )


# ------------------------------------------------------------------ Kümmerle relations


def read_relations(path) -> np.ndarray:
    """Read a ``.relations`` file (``t1 t2 x y z roll pitch yaw`` per line: the pose of the
    robot at t2 in its frame at t1, m and rad) into (R, 5) [t1 s, t2 s, x m, y m, yaw rad].

    z, roll and pitch must be zero (planar relations); anything else raises LogFormatError
    with the line number, as do lines without 8 numbers.
    """
    rows = []
    for lineno, text in read_lines(path):
        toks = text.split()
        if not toks or toks[0].startswith("#"):
            continue
        if len(toks) != 8:
            raise LogFormatError(
                path, lineno, f"a relation needs 8 values (timestamp1 timestamp2 x y z roll pitch yaw), got {len(toks)}"
            )
        t1, t2, x, y, z, roll, pitch, yaw = numbers(toks, path, lineno, "relation")
        if z != 0.0 or roll != 0.0 or pitch != 0.0:
            raise LogFormatError(path, lineno, "not a planar relation (z, roll or pitch is not zero)")
        rows.append((t1, t2, x, y, yaw))
    if not rows:
        raise LogFormatError(path, None, "no relations: empty file")
    return np.array(rows)


@dataclass(frozen=True)
class RelationResult:
    """Relation error (Kümmerle et al. 2009): ``matched`` of ``total`` relations had both poses;
    mean and standard deviation of the absolute translation error (m) and rotation error (deg)
    over them; per-relation errors and the mask of the matched relations."""

    matched: int
    total: int
    translation_mean_m: float
    translation_std_m: float
    rotation_mean_deg: float
    rotation_std_deg: float
    translation_errors_m: np.ndarray = field(repr=False)
    rotation_errors_deg: np.ndarray = field(repr=False)
    matched_mask: np.ndarray = field(repr=False)

    def summary(self) -> dict:
        """The figures as plain numbers (m and deg), for printing or JSON."""
        d = asdict(self)
        for k in ("translation_errors_m", "rotation_errors_deg", "matched_mask"):
            d.pop(k)
        return d

    def __str__(self) -> str:
        return (
            f"relations matched {self.matched}/{self.total}: translation {self.translation_mean_m:.4f} "
            f"+- {self.translation_std_m:.4f} m, rotation {self.rotation_mean_deg:.3f} "
            f"+- {self.rotation_std_deg:.3f} deg"
        )


def relation_error(trajectory, relations, *, max_dt: float = 0.001, interpolate: bool = False) -> RelationResult:
    """Relation error of a trajectory (N, 4) against relations ((R, 5) from read_relations, or
    a path to a ``.relations`` file).

    Each relation is used when the trajectory has a pose at both of its timestamps: the
    nearest pose within ``max_dt`` s (default 1 ms: the Freiburg relations are stamped with
    the laser messages' ipc_timestamp to 10 us, so a trajectory with one pose per scan
    matches them exactly), or with ``interpolate=True`` an interpolation between poses within
    ``max_dt`` s. The others are not matched and are left out of the statistics.
    """
    rel = (
        read_relations(relations)
        if isinstance(relations, (str, os.PathLike))
        else np.asarray(relations, dtype=np.float64)
    )
    if rel.ndim != 2 or rel.shape[1] != 5:
        raise ValueError(f"relations must have shape (R, 5) [t1, t2, x, y, yaw], got {rel.shape}")
    p1, ok1 = lookup_poses(trajectory, rel[:, 0], max_dt=max_dt, interpolate=interpolate)
    p2, ok2 = lookup_poses(trajectory, rel[:, 1], max_dt=max_dt, interpolate=interpolate)
    ok = ok1 & ok2
    err = between(rel[ok, 2:5], between(p1[ok], p2[ok]))  # delta*^-1 delta
    trans = np.hypot(err[:, 0], err[:, 1])
    rot = np.degrees(np.abs(err[:, 2]))
    nan = float("nan")
    return RelationResult(
        matched=int(ok.sum()),
        total=int(rel.shape[0]),
        translation_mean_m=float(trans.mean()) if trans.size else nan,
        translation_std_m=float(trans.std()) if trans.size else nan,
        rotation_mean_deg=float(rot.mean()) if rot.size else nan,
        rotation_std_deg=float(rot.std()) if rot.size else nan,
        translation_errors_m=trans,
        rotation_errors_deg=rot,
        matched_mask=ok,
    )


# ------------------------------------------------------------------ obstacle table


@dataclass(frozen=True)
class ObstacleTable:
    """The thesis's Tables 2-3 on our map: rows (obstacle, true_mm, map_mm, error_mm) with
    error_mm = |map_mm - true_mm|; map_mm and error_mm are None for an obstacle not found on
    the map. ``mae_mm`` is the mean of the errors of the found ones (None if none was found)."""

    rows: list
    mae_mm: float | None
    missing: list

    def to_csv(self, path) -> None:
        """Write ``obstacle,true_mm,map_mm,error_mm`` (mm, 0.1 mm; empty fields when not found)."""
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["obstacle", "true_mm", "map_mm", "error_mm"])
            for name, true_mm, map_mm, err in self.rows:
                w.writerow(
                    [
                        name,
                        f"{true_mm:.1f}",
                        "" if map_mm is None else f"{map_mm:.1f}",
                        "" if err is None else f"{err:.1f}",
                    ]
                )

    def __str__(self) -> str:
        lines = [f"{'obstacle':<10} {'true_mm':>8} {'map_mm':>8} {'error_mm':>9}"]
        for name, true_mm, map_mm, err in self.rows:
            lines.append(
                f"{name:<10} {true_mm:8.1f} {'-' if map_mm is None else f'{map_mm:.1f}':>8} "
                f"{'-' if err is None else f'{err:.1f}':>9}"
            )
        lines.append("MAE: " + ("no obstacle found" if self.mae_mm is None else f"{self.mae_mm:.2f} mm"))
        return "\n".join(lines)


def obstacle_table(true_m: Mapping[str, float], map_m: Mapping[str, float | None]) -> ObstacleTable:
    """Compare the hand-measured distances ``true_m`` {name: m} with the distances measured on the
    map ``map_m`` {name: m, or None when the obstacle was not found}; see ObstacleTable."""
    if not true_m:
        raise ValueError("true_m must name at least one obstacle")
    unknown = sorted(set(map_m) - set(true_m))
    if unknown:
        raise ValueError(f"map_m has obstacles that true_m does not: {unknown}")
    rows, missing, errors = [], [], []
    for name, d_true in true_m.items():
        t = _distance(d_true, f"true_m[{name!r}]")
        d_map = map_m.get(name)
        if d_map is None:
            rows.append((name, t * 1000.0, None, None))
            missing.append(name)
            continue
        m = _distance(d_map, f"map_m[{name!r}]")
        err = abs(m - t) * 1000.0
        rows.append((name, t * 1000.0, m * 1000.0, err))
        errors.append(err)
    return ObstacleTable(rows, float(np.mean(errors)) if errors else None, missing)


def _distance(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a distance in m, got {type(value).__name__}")
    v = float(value)
    if not (v >= 0.0) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite distance >= 0 m, got {value}")
    return v


# ------------------------------------------------------------------ one call for the CLI

MIN_PAIRED = 0.9
"""``evaluate`` refuses when fewer than this fraction of the poses or relations pair."""


def evaluate(
    trajectory_path,
    *,
    relations=None,
    groundtruth=None,
    max_dt: float | None = None,
    align: bool = True,
    rpe_delta: float = 1,
    rpe_unit: str = "frames",
    all_pairs: bool = False,
) -> dict:
    """Evaluate a TUM trajectory file; returns plain numbers (m, deg) for printing or JSON.

    Parameters
    ----------
    trajectory_path : a TUM file (``lidarmap replay`` writes ``trajectory_corrected.tum``).
    relations : a Kümmerle ``.relations`` file -> ``result["relations"]`` (relation_error).
    groundtruth : a TUM file (``.tum`` / ``.txt``) or any log that lidarmap.io reads with
        reference poses (e.g. the Intel / ACES corrected logs) -> ``result["ate"]`` and
        ``result["rpe"]``, with evo's conventions (:mod:`lidarmap.accuracy.evo_compat`):
        the numbers ``evo_ape tum GT TRAJ [--align]`` and ``evo_rpe tum GT TRAJ --delta D
        --delta_unit f|m [--all_pairs]`` print, each named in its ``definition``.
    max_dt : association tolerance, s (default 0.001 for relations; evo's --t_max_diff
        0.01 for ATE / RPE).
    align : SE(3) Umeyama alignment (evo's ``--align``) before the ATE.
    rpe_delta, rpe_unit, all_pairs : RPE pair spacing, in "frames" ("f") or "m", and
        evo's ``--all_pairs``.
    """
    traj = read_tum(trajectory_path)
    result: dict = {"trajectory": str(trajectory_path), "poses": int(traj.shape[0])}
    if relations is not None:
        r = relation_error(traj, relations, max_dt=0.001 if max_dt is None else max_dt)
        if r.matched < MIN_PAIRED * r.total:
            raise ValueError(
                f"only {r.matched} of {r.total} relations of {relations} pair with poses of "
                f"{trajectory_path} (needed {MIN_PAIRED:.0%}): are they stamped on the same clock?"
            )
        result["relations"] = {"file": str(relations), **r.summary()}
    if groundtruth is not None:
        result.update(
            _evo_metrics(
                traj,
                _reference_trajectory(groundtruth),
                str(groundtruth),
                trajectory_path,
                0.01 if max_dt is None else max_dt,
                align,
                rpe_delta,
                rpe_unit,
                all_pairs,
            )
        )
    return result


def _evo_metrics(traj, ref, gt_name, traj_name, max_diff, align, delta, unit, all_pairs) -> dict:
    from .evo_compat import evo_ape, evo_rpe, stats_dict

    units = {"frames": "f", "f": "f", "m": "m"}
    if unit not in units:
        raise ValueError(f"rpe_unit must be 'frames' ('f') or 'm', got {unit!r}")
    a = evo_ape(traj, ref, align=align, max_diff=max_diff)
    needed = MIN_PAIRED * min(len(traj), len(ref))
    if a.matched < needed:
        raise ValueError(
            f"only {a.matched} poses of {traj_name} pair with {gt_name} within {max_diff} s "
            f"(needed {math.ceil(needed)}): is it the right reference, on the same clock?"
        )
    T = a.alignment
    p = evo_rpe(traj, ref, delta=delta, unit=units[unit], all_pairs=all_pairs, max_diff=max_diff)
    return {
        "ate": {
            "file": gt_name,
            "definition": a.definition,
            "aligned": bool(align),
            "alignment": [float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])],
            "turned_over": bool(T[2, 2] < 0.0),
            "matched": a.matched,
            "poses": int(traj.shape[0]),
            **stats_dict(a.stats, "m"),
        },
        "rpe": {
            "definition": p.definition,
            "delta": float(delta),
            "unit": "frames" if units[unit] == "f" else "m",
            "all_pairs": bool(all_pairs),
            "pairs": p.pairs,
            **stats_dict(p.translation, "m", "translation_"),
            **stats_dict(p.rotation, "deg", "rotation_"),
        },
    }


def _reference_trajectory(groundtruth) -> np.ndarray:
    path = Path(os.fspath(groundtruth))
    if path.suffix.lower() in (".tum", ".txt"):
        return read_tum(path)
    from ..io import read_log

    return read_log(path).reference_trajectory()
