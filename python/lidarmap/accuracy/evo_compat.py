"""ATE and RPE with evo's conventions, so that ``lidarmap eval`` prints evo's numbers.

evo (Grupp 2017, the tool most SLAM papers quote) computes, on two TUM files:

* ``evo_ape tum REF EST --align``: poses associated by time (the nearest stamp within
  ``--t_max_diff`` 0.01 s, searched from the trajectory with fewer poses; a pose of the
  longer one may be used twice), the estimate moved by the SE(3) Umeyama alignment of its
  positions (no scale; planar trajectories are 3-D with z = 0), and the statistics of the
  translation errors |p_ref - (R p_est + t)| in m.
* ``evo_rpe tum REF EST``: the same association, then pose pairs (i, j) ``--delta`` frames
  apart (``--delta_unit f``; consecutive pairs i = 0, delta, 2 delta, ... unless
  ``--all_pairs``) or ``--delta`` m of travelled path apart (``--delta_unit m``), the error
  E = inv(inv(Q_i) Q_j) inv(P_i) P_j with Q the reference and P the estimate; its
  translation part |E_xyz| in m (``--pose_relation trans_part``, the default) and its
  rotation angle in deg (``--pose_relation angle_deg``).

The functions here repeat those steps on planar (N, 4) trajectories [t s, x m, y m, theta
rad] and give the same numbers to rounding (a test compares them with evo itself). They
differ from :func:`lidarmap.accuracy.metrics.ate`, which pairs by interpolation and aligns
in SE(2): on planar data SE(3) Umeyama may turn the estimate over (a rotation by pi about
an axis in the plane), which SE(2) cannot, and nearest-stamp pairing is not interpolation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core._poses import between
from .metrics import as_trajectory

__all__ = ["APE_DEFINITION", "EvoStats", "EvoApe", "EvoRpe", "evo_associate", "evo_ape", "evo_rpe", "umeyama_se3"]

APE_DEFINITION = "evo_ape --align (SE(3) Umeyama, no scale), translation part, nearest stamps within {max_diff} s"
APE_UNALIGNED_DEFINITION = "evo_ape (no alignment), translation part, nearest stamps within {max_diff} s"
RPE_DEFINITION = "evo_rpe --delta {delta:g} --delta_unit {unit}{all_pairs}, translation part (m) and angle_deg (deg)"


@dataclass(frozen=True)
class EvoStats:
    """evo's statistics of a set of errors (the unit is the caller's: m or deg)."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float

    @classmethod
    def of(cls, errors) -> "EvoStats":
        e = np.asarray(errors, dtype=np.float64)
        if e.size == 0:
            raise ValueError("no errors to summarise: no pose pairs")
        sq = np.power(e, 2)
        return cls(
            math.sqrt(np.mean(sq)),
            float(np.mean(e)),
            float(np.median(e)),
            float(np.std(e)),
            float(np.min(e)),
            float(np.max(e)),
            float(np.sum(sq)),
        )


def _nearest_indices(short_t: np.ndarray, long_t: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    """evo's sync.matching_time_indices: for each stamp of ``short_t``, the nearest of ``long_t``."""
    if not np.all(np.diff(long_t) >= 0):  # evo's linear search: the first of equally near stamps
        idx = np.array([int(np.argmin(np.abs(long_t - s))) for s in short_t], dtype=np.intp)
        ok = np.abs(long_t[idx] - short_t) <= max_diff
        return np.nonzero(ok)[0], idx[ok]
    inside = (short_t >= long_t[0] - max_diff) & (short_t <= long_t[-1] + max_diff)
    hi = np.minimum(np.searchsorted(long_t, short_t, side="right"), long_t.size - 1)
    diff_ub = long_t[hi] - short_t
    diff_lb = np.where(hi > 0, short_t - long_t[np.maximum(hi - 1, 0)], np.inf)
    take_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    ok = inside & (take_ub | take_lb)
    idx = np.where(take_ub, hi, hi - 1)
    return np.nonzero(ok)[0], idx[ok]


def evo_associate(estimate, reference, *, max_diff: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Pair two trajectories as evo's ``sync.associate_trajectories`` does: (est (K, 4), ref (K, 4)).

    The trajectory with fewer poses (the estimate when both have as many) keeps every pose
    that has a stamp of the other within ``max_diff`` s; each gets the nearest one.
    Raises ValueError when nothing pairs.
    """
    est = as_trajectory(estimate, "estimate")
    ref = as_trajectory(reference, "reference")
    dt = float(max_diff)
    if not (dt >= 0.0) or not math.isfinite(dt):
        raise ValueError(f"max_diff must be a finite number >= 0 s, got {max_diff}")
    ref_longer = ref.shape[0] > est.shape[0]
    short, long_ = (est, ref) if ref_longer else (ref, est)
    i_short, i_long = _nearest_indices(short[:, 0], long_[:, 0], dt)
    if i_short.size == 0:
        raise ValueError(f"no poses of the estimate and the reference are within {dt} s of each other")
    if ref_longer:
        return est[i_short], ref[i_long]
    return est[i_long], ref[i_short]


def umeyama_se3(source_xy, target_xy) -> np.ndarray:
    """The 4x4 rigid motion (no scale) that best takes points ``source_xy`` (K, 2), lifted to
    z = 0, onto ``target_xy`` (K, 2): Umeyama (1991) in 3-D as evo computes it. On planar
    points the rotation is about z, or a turn-over about an axis in the plane when that fits
    better. Raises ValueError for fewer than 3 points or points on one line."""
    x = np.zeros((3, len(source_xy)))
    y = np.zeros_like(x)
    x[:2] = np.asarray(source_xy, dtype=np.float64).T
    y[:2] = np.asarray(target_xy, dtype=np.float64).T
    mx, my = x.mean(axis=1), y.mean(axis=1)
    cov = (y - my[:, None]) @ (x - mx[:, None]).T / x.shape[1]
    u, d, v = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < 2:
        raise ValueError("the associated positions lie on a line or a point: the Umeyama alignment is undefined")
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(v) < 0.0:
        s[2, 2] = -1.0
    T = np.eye(4)
    T[:3, :3] = u @ s @ v
    T[:3, 3] = my - T[:3, :3] @ mx
    return T


@dataclass(frozen=True)
class EvoApe:
    """evo_ape's translation-part result: ``stats`` in m over ``matched`` pairs, the
    ``alignment`` (4x4, identity when not aligned) and the per-pair ``errors`` (m)."""

    stats: EvoStats
    alignment: np.ndarray
    matched: int
    definition: str
    errors: np.ndarray = field(repr=False)


def evo_ape(estimate, reference, *, align: bool = True, max_diff: float = 0.01) -> EvoApe:
    """``evo_ape tum REF EST [--align]`` on planar trajectories (N, 4) [t s, x m, y m, theta rad]."""
    est, ref = evo_associate(estimate, reference, max_diff=max_diff)
    T = umeyama_se3(est[:, 1:3], ref[:, 1:3]) if align else np.eye(4)
    moved = est[:, 1:3] @ T[:2, :2].T + T[:2, 3]
    errors = np.hypot(*(ref[:, 1:3] - moved).T)
    text = (APE_DEFINITION if align else APE_UNALIGNED_DEFINITION).format(max_diff=max_diff)
    return EvoApe(EvoStats.of(errors), T, int(errors.size), text, errors)


@dataclass(frozen=True)
class EvoRpe:
    """evo_rpe's result: ``translation`` (m) and ``rotation`` (deg) statistics over ``pairs``."""

    translation: EvoStats
    rotation: EvoStats
    pairs: int
    definition: str


def _pairs(poses: np.ndarray, delta: float, unit: str, all_pairs: bool, rel_delta_tol: float) -> np.ndarray:
    """evo's filters.filter_pairs_by_index / filter_pairs_by_path on a trajectory (N, 4)."""
    n = poses.shape[0]
    if unit == "f":
        if isinstance(delta, bool) or int(delta) != delta or delta < 1:
            raise ValueError(f"delta in frames must be a whole number >= 1, got {delta}")
        d = int(delta)
        ids = np.arange(n - d) if all_pairs else np.arange(0, n, d)
        return np.column_stack([ids, ids + d]) if all_pairs else np.column_stack([ids[:-1], ids[1:]])
    if not (float(delta) > 0.0) or not math.isfinite(float(delta)):
        raise ValueError(f"delta in m must be positive, got {delta}")
    steps = np.linalg.norm(np.diff(poses[:, 1:3], axis=0), axis=1)
    if all_pairs:
        dist = np.concatenate([[0.0], np.cumsum(steps)])
        out = []
        for i in range(n - 1):
            ahead = dist[i + 1 :] - dist[i]
            k = int(np.argmin(np.abs(ahead - delta)))
            if abs(ahead[k] - delta) <= rel_delta_tol * delta:
                out.append((i, i + 1 + k))
        return np.array(out, dtype=np.intp).reshape(-1, 2)
    ids, path = [0], 0.0
    for i, step in enumerate(steps, start=1):
        path += float(step)
        if path >= delta:
            ids.append(i)
            path = 0.0
    return np.column_stack([ids[:-1], ids[1:]]).astype(np.intp)


def evo_rpe(
    estimate,
    reference,
    *,
    delta: float = 1,
    unit: str = "f",
    all_pairs: bool = False,
    max_diff: float = 0.01,
    rel_delta_tol: float = 0.1,
    pairs_from_reference: bool = False,
) -> EvoRpe:
    """``evo_rpe tum REF EST --delta D --delta_unit f|m [--all_pairs]`` on planar trajectories
    (N, 4) [t s, x m, y m, theta rad]: translation part (m) and rotation angle (deg).

    As in evo, the pairs are chosen on the estimate's poses (``--pairs_from_reference``: on
    the reference's); ``rel_delta_tol`` is evo's tolerance, a fraction of delta, of all
    pairs in metres."""
    if unit not in ("f", "m"):
        raise ValueError(f"unit must be 'f' (frames) or 'm' (metres), as evo's --delta_unit, got {unit!r}")
    est, ref = evo_associate(estimate, reference, max_diff=max_diff)
    ij = _pairs(ref if pairs_from_reference else est, delta, unit, all_pairs, rel_delta_tol)
    if ij.shape[0] == 0:
        raise ValueError(f"no pose pairs {delta} {unit} apart among the {est.shape[0]} associated poses")
    i, j = ij[:, 0], ij[:, 1]
    e = between(between(ref[i, 1:4], ref[j, 1:4]), between(est[i, 1:4], est[j, 1:4]))
    flags = (" --all_pairs" if all_pairs else "") + (" --pairs_from_reference" if pairs_from_reference else "")
    text = RPE_DEFINITION.format(delta=float(delta), unit=unit, all_pairs=flags)
    return EvoRpe(EvoStats.of(np.hypot(e[:, 0], e[:, 1])), EvoStats.of(np.degrees(np.abs(e[:, 2]))), int(i.size), text)


def stats_dict(stats: EvoStats, unit: str, prefix: str = "") -> dict:
    """``{prefix}rmse_{unit}: ...`` for printing or JSON (the sum of squares in unit^2)."""
    return {f"{prefix}{k}_{unit}{'2' if k == 'sse' else ''}": v for k, v in asdict(stats).items()}
