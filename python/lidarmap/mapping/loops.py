"""Loop closure: the mapper's keyframes as a pose graph, optimised when places are revisited.

The EKF and the scan-to-map matching keep the trajectory locally accurate, but heading
errors add up over a building (MIT CSAIL: 0.4 m on relations a lap apart). When the robot
comes back to a place it mapped long before, the scan of the new keyframe matched against
the old keyframes there says where it really is. :func:`close_loops` builds a pose graph
(Lu and Milios 1997; Grisetti et al. 2010):

- a node per keyframe, at the EKF's pose;
- an edge between consecutive keyframes, the EKF's relative pose, with a standard deviation
  that grows with the distance and the turn between them;
- a loop edge for every keyframe whose scan aligns with a submap of old keyframes near its
  estimated position (coarse point-to-point with a wide gate, then point-to-line), when
  the alignment explains most of the scan, fits tightly and constrains every direction;

and optimises it (:class:`lidarmap.PoseGraph`, sparse Levenberg-Marquardt) with a robust
kernel on the loop edges, so that a wrong closure in a repetitive corridor cannot drag
the graph. The search is repeated from the optimised poses, which brings more places
within reach.

One module of about 470 lines: the local and global searches, the gates measured on the log
and the graph they feed share the submaps and the verification, and each would reach into
the others' internals if split.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .. import _core
from ..core.icp import IcpMatcher
from ..core.se2 import _between, _pose_of, pose_to_matrix
from ..core._validate import as_points, as_poses

__all__ = ["LoopClosure", "LoopGates", "LoopResult", "close_loops", "loop_gates"]

# The fine stage's ICP, for loop alignments and for the reference alignments of loop_gates.
_FINE = dict(max_iterations=50, tolerance=1e-6, method="point_to_line", kernel="cauchy")


@dataclass
class LoopClosure:
    """A loop edge: keyframe ``new`` seen from keyframe ``old`` at ``relative`` (x m, y m,
    theta rad), with the alignment's fitness, RMSE (m) and covariance (m^2, rad^2)."""

    old: int
    new: int
    relative: np.ndarray
    fitness: float
    rmse: float
    covariance: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class LoopGates:
    """What a loop alignment must reach to be taken: fitness at least ``min_fitness``, RMSE
    at most ``max_rmse`` (m), the largest position standard deviation at most
    ``max_position_sigma`` (m) and the heading's at most ``max_heading_sigma`` (rad).
    ``references`` is the number of sequential alignments they were measured on (0: the
    configuration's values, unchanged)."""

    min_fitness: float
    max_rmse: float
    max_position_sigma: float
    max_heading_sigma: float
    references: int = 0


@dataclass
class LoopResult:
    """Optimised keyframe poses (K, 3), the closures used, the graph's chi^2 before and
    after the last optimisation, and the gates the closures passed (:func:`loop_gates`)."""

    poses: np.ndarray
    closures: List[LoopClosure]
    rounds: int
    chi2_initial: float = 0.0
    chi2_final: float = 0.0
    gates: Optional[LoopGates] = None


def sequential_information(relative: np.ndarray, cfg) -> np.ndarray:
    """Information (1/m^2, 1/rad^2) of the EKF's relative pose between consecutive
    keyframes: standard deviations ``odometry_sigma`` plus ``odometry_drift`` times the
    distance (m) and the turn (rad)."""
    dist, turn = math.hypot(relative[0], relative[1]), abs(relative[2])
    sxy = cfg.odometry_sigma[0] + cfg.odometry_drift * (dist + 0.1 * turn)
    sth = cfg.odometry_sigma[1] + cfg.odometry_drift * (turn + 0.1 * dist)
    return np.diag([1.0 / sxy**2, 1.0 / sxy**2, 1.0 / sth**2])


def _submap(poses: np.ndarray, scans: Sequence[np.ndarray], centre: int, half: int, voxel: float) -> np.ndarray:
    """Keyframes centre-half .. centre+half in the frame of keyframe ``centre``."""
    parts = []
    for m in range(max(centre - half, 0), min(centre + half + 1, len(scans))):
        if len(scans[m]):
            parts.append(_core.transform_points(pose_to_matrix(_between(poses[centre], poses[m])), scans[m]))
    pts = np.ascontiguousarray(np.concatenate(parts)) if parts else np.zeros((0, 2))
    return _core.voxel_downsample(pts, voxel) if len(pts) else pts


class _Submaps:
    """The submap around each old keyframe (:func:`_submap`), built once, with its coarse
    and fine ICP matchers and its likelihood field, each built on first need; None for a
    submap of fewer than 20 points."""

    def __init__(self, poses: np.ndarray, scans: Sequence[np.ndarray], cfg):
        self.poses, self.scans, self.cfg = poses, scans, cfg
        self._points, self._icp, self._field = {}, {}, {}

    def points(self, j: int) -> Optional[np.ndarray]:
        if j not in self._points:
            sub = _submap(self.poses, self.scans, j, self.cfg.submap_keyframes, self.cfg.voxel)
            self._points[j] = sub if len(sub) >= 20 else None
        return self._points[j]

    def icp(self, j: int):
        """(coarse, fine) IcpMatchers of submap j, or None."""
        if j not in self._icp:
            sub = self.points(j)
            self._icp[j] = (
                None
                if sub is None
                else (IcpMatcher(_core.voxel_downsample(sub, self.cfg.coarse_voxel)), IcpMatcher(sub))
            )
        return self._icp[j]

    def field(self, j: int):
        """The :class:`~lidarmap.core.correlative.CorrelativeMatcher` of submap j, or None."""
        if j not in self._field:
            from ..core.correlative import CorrelativeMatcher

            sub = self.points(j)
            self._field[j] = None if sub is None else CorrelativeMatcher(sub, resolution=self.cfg.global_resolution)
        return self._field[j]


def _inputs(poses, scans, cfg):
    """Poses as a finite (K, 3) float64 array and scans as K C-contiguous (N, 2) arrays, or
    a ValueError/TypeError naming the argument."""
    from ..config import LoopConfig

    if not isinstance(cfg, LoopConfig):
        raise TypeError(f"cfg must be a lidarmap.config.LoopConfig, got {type(cfg).__name__}")
    est = as_poses(poses, "poses", "K")
    if isinstance(scans, np.ndarray) or len(scans) != len(est):
        raise ValueError(f"scans must hold one (N, 2) point set per pose: {len(scans)} for {len(est)} poses")
    return est, [as_points(s, f"scans[{k}]") for k, s in enumerate(scans)]


#: sequential alignments that loop_gates measures, spread evenly over the keyframes
GATE_REFERENCES = 100


def loop_gates(poses, scans: Sequence[np.ndarray], cfg) -> LoopGates:
    """The gates loop alignments must pass, from this log's own true matches.

    A closure's scan is judged against what the same sensor reaches in the same building:
    up to :data:`GATE_REFERENCES` keyframes, spread evenly, are aligned (the fine stage's
    point-to-line ICP, from the EKF's relative pose) to the submap of the keyframes just
    before them, a match known to be right. A loop alignment must then fit at least as well
    as 90 % of these: fitness at least their 10th percentile, RMSE at most their 90th. The
    configuration's ``min_fitness`` and ``max_rmse`` are the strictest the gates get: a
    sharp sensor keeps them; a noisier one, or one with fewer or longer beams, whose right
    matches fit less tightly, has them widened to what its right matches reach, but never
    beyond ``widest_gates`` (fitness, RMSE m: what the tracking accepts of any scan). The
    standard-deviation gates (``max_position_sigma``, ``max_heading_sigma``) widen by the
    RMSE gate's factor: ICP's standard deviations are the residuals' times the geometry's,
    so the geometry must still constrain every direction as much (a corridor stays refused,
    however often the log drives along one). With ``cfg.adaptive_gates`` off, or fewer than
    10 reference alignments, the configuration's values are used.

    ``poses`` (K, 3) m and rad, ``scans`` K point sets (N_k, 2) m in their keyframes'
    frames, ``cfg`` a :class:`lidarmap.config.LoopConfig`."""
    return _loop_gates(*_inputs(poses, scans, cfg), cfg)


def _loop_gates(poses: np.ndarray, scans: List[np.ndarray], cfg) -> LoopGates:
    fixed = LoopGates(cfg.min_fitness, cfg.max_rmse, cfg.max_position_sigma, cfg.max_heading_sigma)
    h = int(cfg.submap_keyframes)
    if not cfg.adaptive_gates or len(poses) < 2 * h + 2 + 10:
        return fixed
    submaps = _Submaps(poses, scans, cfg)
    rows = []
    for k in np.unique(np.linspace(2 * h + 1, len(poses) - 1, GATE_REFERENCES).astype(int)):
        j = int(k) - h - 1  # its submap, as the search's: keyframes k - 2h - 1 .. k - 1
        sub = submaps.points(j)
        if sub is None or len(scans[k]) < 20:
            continue
        init = pose_to_matrix(_between(poses[j], poses[k]))
        fine = IcpMatcher(sub).align(
            scans[k], init=init, **_FINE, max_distance=cfg.max_distance, kernel_scale=0.3 * cfg.max_distance
        )
        if math.isfinite(fine.fitness) and math.isfinite(fine.rmse):
            rows.append((fine.fitness, fine.rmse))
    if len(rows) < 10:
        return fixed
    r = np.asarray(rows)
    loosest_fitness, loosest_rmse = cfg.widest_gates
    rmse = min(max(cfg.max_rmse, float(np.percentile(r[:, 1], 90))), max(loosest_rmse, cfg.max_rmse))
    # ICP's standard deviations are the residuals' times the geometry's: residuals w times
    # larger widen them w times, and every direction must still be constrained as much.
    wider = rmse / cfg.max_rmse if cfg.max_rmse > 0 and math.isfinite(cfg.max_rmse) else 1.0
    return LoopGates(
        max(min(cfg.min_fitness, float(np.percentile(r[:, 0], 10))), min(loosest_fitness, cfg.min_fitness)),
        rmse,
        cfg.max_position_sigma * wider,
        cfg.max_heading_sigma * wider,
        len(r),
    )


def find_closures(
    poses, scans: Sequence[np.ndarray], cfg, known=frozenset(), gates: Optional[LoopGates] = None
) -> List[LoopClosure]:
    """Loop edges between keyframes at least ``min_separation`` apart whose estimated
    positions are within ``search_radius`` m (pairs in ``known`` are skipped).

    ``poses`` (K, 3) m and rad, ``scans`` K point sets (N_k, 2) m in their keyframes'
    frames, ``cfg`` a :class:`lidarmap.config.LoopConfig`; ``gates`` the
    :class:`LoopGates` to pass (default: :func:`loop_gates` of these keyframes)."""
    est, scans = _inputs(poses, scans, cfg)
    return _find_closures(est, scans, cfg, known, _loop_gates(est, scans, cfg) if gates is None else gates)


def search_windows(poses: np.ndarray, k: int, cfg) -> Tuple[np.ndarray, np.ndarray]:
    """Half-widths of the correlative loop search between keyframe ``k`` and each older
    keyframe j: (linear m, angular rad) arrays of length k. The relative pose of two
    keyframes drifts with the path travelled between them, so the window is
    ``global_window[0] + global_drift[0] * path`` m and ``global_window[1] +
    global_drift[1] * path`` rad (path in m along the estimate), capped at
    ``global_max_window`` m and pi."""
    steps = np.hypot(*np.diff(poses[: k + 1, :2], axis=0).T) if k else np.zeros(0)
    path = np.concatenate([[0.0], np.cumsum(steps)])
    travelled = path[k] - path[:k]
    lin = np.minimum(cfg.global_window[0] + cfg.global_drift[0] * travelled, cfg.global_max_window)
    ang = np.minimum(cfg.global_window[1] + cfg.global_drift[1] * travelled, math.pi)
    return lin, ang


def _find_closures(poses: np.ndarray, scans: List[np.ndarray], cfg, known, gates: LoopGates) -> List[LoopClosure]:
    """:func:`find_closures` on inputs :func:`_inputs` has checked."""
    n = len(poses)
    if n <= cfg.min_separation:
        return []
    out: List[LoopClosure] = []
    submaps = _Submaps(poses, scans, cfg)
    xy = poses[:, :2]
    r2 = cfg.search_radius**2
    last_searched = -(10**9)
    closed_at = last_global = -(10**9)
    for k in range(cfg.min_separation, n):
        # After a search the next `stride` - 1 keyframes are skipped: neighbouring
        # keyframes of one visit say nearly the same thing.
        if len(scans[k]) < 20 or k - last_searched < cfg.stride:
            continue
        old = xy[: k - cfg.min_separation + 1]
        d2 = ((old - xy[k]) ** 2).sum(axis=1)
        near = list(np.flatnonzero(d2 <= r2))
        found = False
        if near:
            last_searched = k
            found = _local_closures(k, near, poses, scans, cfg, gates, known, submaps, out)
        # Nothing found near the estimate: maybe it drifted away from a place seen before.
        # The correlative search looks, every global_stride keyframes at most.
        if found:
            closed_at = k
        elif cfg.global_search and k - last_global >= cfg.global_stride and k - closed_at >= cfg.global_stride:
            last_global = k
            closure = _global_closure(k, poses, scans, cfg, gates, known, submaps)
            if closure is not None:
                out.append(closure)
                closed_at = last_searched = k
    return out


def _local_closures(
    k: int, near, poses: np.ndarray, scans: List[np.ndarray], cfg, gates: LoopGates, known, submaps: "_Submaps", out
) -> bool:
    """ICP of keyframe k against the nearest old keyframe of each earlier visit among
    ``near``; appends the closures to ``out`` and says whether there was one."""
    near = sorted(near)
    visits, run = [], [near[0]]
    for j in near[1:]:
        if j - run[-1] > cfg.min_separation:
            visits.append(run)
            run = []
        run.append(j)
    visits.append(run)
    found = False
    for run in visits[-cfg.max_visits :]:
        j = min(run, key=lambda m: float(np.hypot(*(poses[m, :2] - poses[k, :2]))))
        if (j, k) in known:
            continue
        icp = submaps.icp(j)
        if icp is None:
            continue
        closure = _align(k, j, poses, scans[k], icp, cfg, gates)
        if closure is not None:
            out.append(closure)
            found = True
    return found


def _global_closure(
    k: int, poses: np.ndarray, scans: List[np.ndarray], cfg, gates: LoopGates, known, submaps: "_Submaps"
):
    """The correlative (branch-and-bound) search of keyframe k's scan against the submaps
    of older keyframes within their drift windows (:func:`search_windows`), best score
    first, each candidate verified by ICP as the local search's are. Returns the first
    verified closure, or None."""

    limit = k - cfg.min_separation + 1
    lin, ang = search_windows(poses, k, cfg)
    lin, ang = lin[:limit], ang[:limit]
    dist = np.hypot(*(poses[:limit, :2] - poses[k, :2]).T)
    reach = np.flatnonzero(dist <= lin)
    if reach.size == 0:
        return None
    # One candidate per submap (blocks of 2 submap_keyframes + 1 keyframes): its keyframe
    # nearest to k's estimate relative to its window; the max_visits likeliest are searched.
    step = max(cfg.submap_keyframes, 1) * 2 + 1
    best = {}
    for j in reach:
        b = int(j) // step
        if b not in best or dist[j] / lin[j] < dist[best[b]] / lin[best[b]]:
            best[b] = int(j)
    chosen = sorted(best.values(), key=lambda j: dist[j] / lin[j])[: cfg.max_visits]
    # Far points set the heading step (one cell at the farthest point): the search keeps
    # the returns within global_range m, the ones that overlap a submap most anyway.
    near_pts = scans[k][np.hypot(scans[k][:, 0], scans[k][:, 1]) <= cfg.global_range]
    if len(near_pts) < 20:
        return None
    scan = _core.voxel_downsample(np.ascontiguousarray(near_pts), cfg.coarse_voxel)
    results = []
    for j in chosen:
        if (j, k) in known:
            continue
        field = submaps.field(j)
        if field is None:
            continue
        centre = _between(poses[j], poses[k])
        res = field.match(scan, centre, float(lin[j]), float(ang[j]), min_score=cfg.global_min_score)
        if res.found:
            results.append((res.score, j, res.pose))
    for score, j, pose in sorted(results, key=lambda r: -r[0])[: cfg.max_visits]:
        icp = submaps.icp(j)
        if icp is None:
            continue
        closure = _verify(k, j, pose, scans[k], icp[1], cfg, gates)
        if closure is not None:
            return closure
    return None


def _verify(k: int, j: int, start, scan: np.ndarray, fine_m, cfg, gates: LoopGates):
    """ICP from a correlative pose; the closure when it explains the scan tightly and
    constrains every direction (as :func:`_align`'s fine stage), else None."""
    slide = 2.0 * cfg.global_resolution + cfg.max_distance  # ICP slid away from the correlative optimum
    return _fine(k, j, scan, fine_m, cfg, gates, pose_to_matrix(start), np.asarray(start), (slide, 0.1))


def _align(k: int, j: int, poses: np.ndarray, scan: np.ndarray, matchers, cfg, gates: LoopGates):
    coarse_m, fine_m = matchers
    init = pose_to_matrix(_between(poses[j], poses[k]))
    coarse = coarse_m.align(
        _core.voxel_downsample(scan, cfg.coarse_voxel),
        init=init,
        max_distance=cfg.coarse_distance,
        max_iterations=40,
        tolerance=1e-5,
        method="point_to_point",
        kernel="cauchy",
        kernel_scale=0.5 * cfg.coarse_distance,
    )
    if coarse.correspondences < 10 or coarse.fitness < gates.min_fitness:
        return None  # within the wide gate too little of the scan meets the submap: no overlap
    return _fine(k, j, scan, fine_m, cfg, gates, coarse.matrix, _pose_of(init), cfg.max_correction)


def _fine(k: int, j: int, scan: np.ndarray, fine_m, cfg, gates: LoopGates, init: np.ndarray, start, max_move):
    """The fine stage of both searches: point-to-line ICP from ``init``; the closure when it
    passes the ``gates`` (explains the scan tightly and constrains every direction) and
    moved at most ``max_move`` (m, rad) from ``start``, else None."""
    fine = fine_m.align(scan, init=init, **_FINE, max_distance=cfg.max_distance, kernel_scale=0.3 * cfg.max_distance)
    if not (fine.fitness >= gates.min_fitness and fine.rmse <= gates.max_rmse):
        return None
    rel = _pose_of(fine.matrix)
    d = _between(start, rel)
    if math.hypot(d[0], d[1]) > max_move[0] or abs(d[2]) > max_move[1]:
        return None
    cov = 0.5 * (fine.covariance + fine.covariance.T)
    ev = np.linalg.eigvalsh(cov[:2, :2])
    if not (ev.max() <= gates.max_position_sigma**2 and cov[2, 2] <= gates.max_heading_sigma**2):
        return None  # a corridor or a single wall: some direction is not constrained
    return LoopClosure(j, k, rel, float(fine.fitness), float(fine.rmse), cov)


def loop_information(c: LoopClosure, cfg) -> np.ndarray:
    """Information of a loop edge: the inverse of the alignment's covariance scaled by
    ``covariance_scale`` and floored at ``covariance_floor``."""
    cov = cfg.covariance_scale * c.covariance + np.diag(cfg.covariance_floor)
    return np.linalg.inv(0.5 * (cov + cov.T))


def optimise(poses: np.ndarray, closures: Sequence[LoopClosure], cfg) -> Tuple[np.ndarray, float, float]:
    """Optimise the keyframe graph; returns (poses, chi2 before, chi2 after)."""
    from ..core.posegraph import PoseGraph

    n = len(poses)
    g = PoseGraph()
    g.add_nodes(poses)
    seq_i = np.arange(n - 1)
    seq_z = np.array([_between(poses[k], poses[k + 1]) for k in range(n - 1)]).reshape(-1, 3)
    seq_info = np.array([sequential_information(z, cfg) for z in seq_z]).reshape(-1, 3, 3)
    g.add_edges(seq_i, seq_i + 1, seq_z, seq_info)
    if closures:
        g.add_edges(
            np.array([c.old for c in closures]),
            np.array([c.new for c in closures]),
            np.array([c.relative for c in closures]),
            np.array([loop_information(c, cfg) for c in closures]),
            kernel=cfg.kernel,
            kernel_scale=cfg.kernel_scale,
        )
    res = g.optimize(max_iterations=cfg.max_iterations)
    return g.poses, float(res.initial_chi2), float(res.final_chi2)


def close_loops(poses, scans: Sequence[np.ndarray], cfg) -> LoopResult:
    """Find loop closures among keyframes and optimise.

    Parameters
    ----------
    poses : (K, 3) keyframe poses (x m, y m, theta rad) in the map frame.
    scans : K point sets (N_k, 2), m, each in its keyframe's sensor frame.
    cfg : a :class:`lidarmap.config.LoopConfig`.
    """
    est, scans = _inputs(poses, scans, cfg)
    gates = _loop_gates(est, scans, cfg)
    start = est.copy()
    closures: List[LoopClosure] = []
    refused: set = set()
    chi0 = chi1 = 0.0
    rounds = 0
    for _ in range(cfg.rounds):
        new = _find_closures(est, scans, cfg, frozenset((c.old, c.new) for c in closures) | refused, gates)
        if not new:
            break
        closures += new
        rounds += 1
        est, chi0, chi1 = optimise(start, closures, cfg)
        # A closure the optimised graph still disagrees with -- its whitened error far in the
        # robust kernel's flat tail, beyond 3 kernel scales -- is a look-alike place: it is
        # dropped and the graph optimised without it.
        bad = [c for c in closures if closure_error(est, c, cfg) > 3.0 * cfg.kernel_scale]
        if bad:
            refused |= {(c.old, c.new) for c in bad}
            closures = [c for c in closures if (c.old, c.new) not in refused]
            est, chi0, chi1 = optimise(start, closures, cfg) if closures else (start.copy(), 0.0, 0.0)
    return LoopResult(est, closures, rounds, chi0, chi1, gates)


def closure_error(poses: np.ndarray, c: LoopClosure, cfg) -> float:
    """The whitened error (sqrt of chi^2) of loop edge ``c`` at the keyframe ``poses``."""
    e = _between(c.relative, _between(poses[c.old], poses[c.new]))
    return float(math.sqrt(max(e @ loop_information(c, cfg) @ e, 0.0)))
