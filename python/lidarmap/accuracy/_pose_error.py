"""ATE after the rigid SE(2) alignment, and RPE over pose pairs (see :mod:`lidarmap.accuracy.metrics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core._poses import between
from ._trajectories import ErrorStats, as_trajectory, associate, lookup_poses, transform_trajectory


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
    truth, ok = lookup_poses(reference, est[:, 0], max_dt=max_dt, interpolate=True)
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
