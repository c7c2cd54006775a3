"""Scan matching against the local map, with recovery when the prediction is doubtful.

:class:`LocalMap` holds the recent keyframes' points in the map frame (voxel-filtered), the
ICP matcher over them and, built on first need, their likelihood field for the correlative
search. :class:`ScanMatcher` aligns a scan to it:

1. ICP from the filter's prediction (point-to-line by default);
2. when that is not acceptable, or the prediction disagrees with the constant-velocity
   extrapolation of the corrected trajectory (odometry stalls, slips and jumps), ICP from
   that extrapolation too, and from the prediction rotated in steps of ``recover_step``
   out to +-``recover_angle``;
3. when still nothing is acceptable, the correlative search (branch and bound, Hess et al.
   2016) around the prediction, refined by ICP, over the filter's 3-sigma window or, when
   that is smaller, the motion the robot can have made since its last accepted alignment
   at the speeds it has been seen to drive and turn (:class:`MotionReach`: an odometry that
   froze through a turn leaves the filter confident and wrong); once the track is lost
   (``LOST_AFTER`` scans in a row without an acceptable alignment) the window doubles until
   it spans ``CORRELATIVE_MAX_WINDOW`` m and every heading, on every ``LOST_AFTER``-th scan
   while the track stays lost (the wide search is the costly one).

An alignment is acceptable when it explains enough of the scan (fitness) tightly (RMSE) and
did not slide far from where it started (``max_shift``, ``max_turn``): point-to-line costs
nothing along a corridor. ICP's own convergence flag is not used: against a dense local map
it can keep trading a few correspondences at sub-millimetre steps until max_iterations, at a
perfectly good pose.

A slide is told from a prediction that was off by the fit on the way: along a corridor the
scan fits about equally well all the way from the start to where ICP slid, while a wrong
prediction lies across a valley of the fit from where the scan matches. An alignment
refused only for sliding replaces the acceptable one of another start when it explains more
than ``SLID_DOMINANCE`` (a tenth) of the scan more, and the scan placed half-way back to its
start explains a tenth less. (On the GMapping-corrected CSAIL log, whose odometry errs by
0.2-0.4 rad, 5 of the 6 starts that won with a tenth less fit than a slid alignment were
wrong; in the Infinite Corridor the same rule without the half-way test took 4 slides of
0.25-0.41 m along it.)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Deque, Optional, Tuple

import numpy as np

from .. import _core
from ..config import IcpConfig
from ..core.icp import IcpMatcher, IcpResult
from ..core.se2 import _between, _compose, _pose_of, pose_to_matrix

__all__ = [
    "LocalMap",
    "Match",
    "MotionReach",
    "ScanMatcher",
    "CORRELATIVE_RESOLUTION",
    "CORRELATIVE_MAX_WINDOW",
    "LOST_AFTER",
]

CORRELATIVE_RESOLUTION = 0.05  # m, cells of the local map's likelihood field
CORRELATIVE_MAX_WINDOW = 2.0  # m, the widest correlative search around the prediction
LOST_AFTER = 3  # scans in a row without an acceptable alignment: lost
# An alignment refused only for sliding from its start replaces an acceptable one from
# another start that explains this much less of the scan (fitness): see ScanMatcher.match.
SLID_DOMINANCE = 0.1
SLID = "slid from its start"


class MotionReach:
    """How far the robot can have moved since its last accepted alignment.

    :meth:`accepted` is told each accepted pose; the robot's speed (m/s) and turn rate
    (rad/s) between consecutive accepted poses are kept for the last ``steps`` of them.
    :meth:`window` gives, for a scan at time t, the ``QUANTILE``-th percentile of each seen,
    ``MARGIN`` times, times the time since the last accepted pose: (m, rad). Before ``min_steps`` steps were seen it
    is (0, 0): nothing is known of the robot yet."""

    MARGIN = 1.5  # the robot may go half again as fast as it has been seen to
    QUANTILE = 90  # percentile of the speeds seen: a wrong alignment's leap is not a speed

    def __init__(self, steps: int = 100, min_steps: int = 5):
        self._speeds: Deque[float] = deque(maxlen=steps)
        self._turns: Deque[float] = deque(maxlen=steps)
        self._min_steps = int(min_steps)
        self._last: Optional[tuple] = None

    def accepted(self, t: float, pose) -> None:
        """An accepted alignment at time t (s), pose (x m, y m, theta rad)."""
        if self._last is not None:
            t0, p0 = self._last
            dt = t - t0
            if dt > 1e-6:
                d = _between(p0, pose)
                self._speeds.append(math.hypot(d[0], d[1]) / dt)
                self._turns.append(abs(d[2]) / dt)
        self._last = (float(t), np.asarray(pose, dtype=np.float64).copy())

    def window(self, t: float) -> tuple:
        """(m, rad) the robot can have moved and turned since its last accepted pose."""
        if self._last is None or len(self._speeds) < self._min_steps:
            return 0.0, 0.0
        dt = max(t - self._last[0], 0.0)
        q = self.QUANTILE
        return self.MARGIN * float(np.percentile(self._speeds, q)) * dt, self.MARGIN * float(
            np.percentile(self._turns, q)
        ) * dt


class LocalMap:
    """The last ``local_map_keyframes`` keyframes' points in the map frame, one per voxel."""

    def __init__(self, cfg: IcpConfig):
        self.cfg = cfg
        self.keyframes: Deque[np.ndarray] = deque(maxlen=cfg.local_map_keyframes)
        self.pose: Optional[np.ndarray] = None  # the last keyframe's pose
        self.points: Optional[np.ndarray] = None
        self.matcher: Optional[IcpMatcher] = None
        self._field = None

    @property
    def empty(self) -> bool:
        return self.matcher is None

    def wants(self, pose: np.ndarray, trusted: bool = True) -> bool:
        """Whether a scan at ``pose`` becomes a keyframe: the first one, one after the robot
        moved ``keyframe_distance`` m or turned ``keyframe_angle`` rad since the last, or --
        while the local map holds fewer than ``local_map_min_points`` points, as it does for
        a sparse sensor (an X4 returns 40 points a turn) -- every ``trusted`` one."""
        if self.pose is None:
            return True
        d = _between(self.pose, pose)
        if math.hypot(d[0], d[1]) >= self.cfg.keyframe_distance or abs(d[2]) >= self.cfg.keyframe_angle:
            return True
        return trusted and self.points is not None and len(self.points) < self.cfg.local_map_min_points

    def add(self, pose: np.ndarray, pts: np.ndarray) -> None:
        """Add a keyframe: the scan ``pts`` (N, 2, sensor frame, m) seen from ``pose``."""
        self.keyframes.append(_core.transform_points(pose_to_matrix(pose), np.ascontiguousarray(pts)))
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        self.points = _core.voxel_downsample(np.concatenate(list(self.keyframes)), self.cfg.voxel)
        self.matcher = IcpMatcher(self.points)
        self._field = None

    def field(self):
        """The local map's likelihood field (:class:`~lidarmap.core.correlative.CorrelativeMatcher`)."""
        if self._field is None:
            from ..core.correlative import CorrelativeMatcher

            self._field = CorrelativeMatcher(self.points, resolution=CORRELATIVE_RESOLUTION)
        return self._field


@dataclass
class Match:
    """The outcome of :meth:`ScanMatcher.match`: the best alignment, why it is not acceptable
    (judged against its own start), whether it is a recovery (a start other than the
    prediction won, or the prediction's own alignment won against such a start although it
    slid: the filter may restart from it), and how many extra starts and correlative
    searches it took."""

    result: IcpResult
    why: str  # why ``result`` is not acceptable ("" when it is; :meth:`ScanMatcher.judge`)
    recovered: bool
    attempts: int = 0
    correlative: int = 0

    @property
    def ok(self) -> bool:
        return not self.why


class ScanMatcher:
    """ICP against a :class:`LocalMap` with recovery (see the module docstring)."""

    def __init__(self, cfg: IcpConfig):
        self.cfg = cfg

    def icp(self, source: np.ndarray, matcher: IcpMatcher, init) -> IcpResult:
        """ICP with the configured method, gate, kernel and iterations."""
        i = self.cfg
        return matcher.align(
            source,
            init=init,
            max_distance=i.max_distance,
            max_iterations=i.max_iterations,
            tolerance=i.tolerance,
            method=i.method,
            kernel=i.kernel,
            kernel_scale=i.kernel_scale,
        )

    def judge(self, r: IcpResult, start: Optional[np.ndarray] = None) -> str:
        """Why alignment ``r`` is not acceptable ("" when it is): "no overlap" (no
        correspondence within the gate), "low fitness", "high rmse", or, given the ``start``
        pose, "slid from its start" (farther than ``max_shift`` m or ``max_turn`` rad)."""
        i = self.cfg
        if r.correspondences == 0:
            return "no overlap"
        if r.fitness < i.min_fitness:
            return "low fitness"
        if not r.rmse <= i.max_rmse:
            return "high rmse"
        if start is not None:
            d = _between(start, _pose_of(r.matrix))
            if math.hypot(d[0], d[1]) > i.max_shift or abs(d[2]) > i.max_turn:
                return SLID
        return ""

    def acceptable(self, r: IcpResult, start: Optional[np.ndarray] = None) -> bool:
        """Fitness and RMSE within bounds and, given the ``start`` pose, not slid farther than
        ``max_shift`` m or ``max_turn`` rad from it (see :meth:`judge`)."""
        return not self.judge(r, start)

    def match(
        self,
        pts: np.ndarray,
        local: LocalMap,
        pred: np.ndarray,
        cv: Optional[np.ndarray],
        P: np.ndarray,
        lost: bool,
        reach: Optional[Callable[[], Tuple[float, float]]] = None,
    ) -> Match:
        """Align ``pts`` (sensor frame) to ``local`` from the prediction ``pred`` (covariance
        ``P``), with the constant-velocity pose ``cv`` (or None) as another start; ``lost``
        lets the correlative search widen; ``reach()`` gives the least window (m, rad) it
        searches (:meth:`MotionReach.window`), asked only when the search runs (None: no
        least window). An alignment refused only for sliding from its start wins against an
        acceptable one that explains ``SLID_DOMINANCE`` less of the scan when the fit dips
        half-way back to its start (see the module docstring)."""
        i = self.cfg
        best = self.icp(pts, local.matcher, pose_to_matrix(pred))
        out = Match(best, self.judge(best, pred), False)
        if not i.recover:
            return out
        starts = []
        if cv is not None:
            d = _between(pred, cv)
            if not out.ok or math.hypot(d[0], d[1]) > 0.5 * i.max_distance or abs(d[2]) > i.recover_step:
                starts.append(cv)
        if not out.ok:
            n = int(math.floor(i.recover_angle / i.recover_step + 1e-9))
            for k in range(1, n + 1):
                for sign in (1.0, -1.0):
                    starts.append(_compose(pred, (0.0, 0.0, sign * k * i.recover_step)))
        slid = [(best, pred)] if out.why == SLID else []  # (alignment, its start)
        for start in starts:
            self._try(out, pts, local, start, slid)
            out.attempts += 1
        if not out.ok:
            self._correlative(out, pts, local, pred, P, lost, reach, slid)
        if out.ok and out.recovered and slid:
            top, start = max(slid, key=lambda rs: rs[0].fitness)
            if top.fitness > out.result.fitness + SLID_DOMINANCE and self._crossed_a_valley(pts, local, top, start):
                out.result, out.why = top, ""
        return out

    def _crossed_a_valley(self, pts: np.ndarray, local: LocalMap, r: IcpResult, start: np.ndarray) -> bool:
        """Whether alignment ``r`` reached its pose from ``start`` through poorer fits: the
        scan placed half-way between the two explains ``SLID_DOMINANCE`` less of it. Along a
        corridor the fit stays level the whole way (a slide); a prediction that was off lies
        across a valley of the fit from where the scan matches."""
        end = _pose_of(r.matrix)
        d = end - start
        d[2] = math.remainder(d[2], 2.0 * math.pi)
        return self.fitness_at(pts, local, start + 0.5 * d) < r.fitness - SLID_DOMINANCE

    def fitness_at(self, pts: np.ndarray, local: LocalMap, pose: np.ndarray) -> float:
        """Fraction of the scan ``pts`` (sensor frame) that, placed at ``pose`` (x m, y m,
        theta rad), has a local-map point within ``max_distance`` m: ICP's fitness, not
        iterated."""
        r = local.matcher.align(pts, init=pose_to_matrix(pose), max_iterations=0, max_distance=self.cfg.max_distance)
        return r.fitness

    def _try(self, out: Match, pts: np.ndarray, local: LocalMap, start: np.ndarray, slid: list) -> None:
        r = self.icp(pts, local.matcher, pose_to_matrix(start))
        why = self.judge(r, start)
        if why == SLID:
            slid.append((r, start))
        if _better(r, not why, out.result, out.ok, self.cfg.recover_margin):
            out.result, out.why, out.recovered = r, why, True

    def _correlative(
        self, out: Match, pts: np.ndarray, local: LocalMap, pred: np.ndarray, P: np.ndarray, lost: bool, reach, slid
    ) -> None:
        """The correlative search over the 3-sigma window of ``P`` or ``reach()`` (m, rad),
        whichever is wider (at least 0.25 m and 0.1 rad), doubled while lost and nothing
        acceptable was found."""
        if len(pts) < 3:
            return
        reach = (0.0, 0.0) if reach is None else reach()
        lin = max(3.0 * math.sqrt(max(float(np.linalg.eigvalsh(P[:2, :2]).max()), 0.0)), 0.25, reach[0])
        ang = max(3.0 * math.sqrt(max(float(P[2, 2]), 0.0)), 0.1, reach[1])
        while not out.ok:
            lw, aw = min(lin, CORRELATIVE_MAX_WINDOW), min(ang, math.pi)
            res = local.field().match(pts, pred, lw, aw)
            out.correlative += 1
            if res.found:
                self._try(out, pts, local, res.pose, slid)
            if not res.found or not lost or (lw >= CORRELATIVE_MAX_WINDOW and aw >= math.pi):
                return
            lin, ang = 2.0 * lin, 2.0 * ang


def _better(r: IcpResult, r_ok: bool, best: IcpResult, best_ok: bool, margin: float) -> bool:
    """Whether alignment r beats best, the result of an earlier start: an acceptable result
    beats an unacceptable one; between two of a kind, r must explain ``margin`` more of the
    scan (fitness). Near-ties keep the earlier start, the prediction first: where the
    geometry leaves a direction weakly constrained (a corridor, a row of boards), a slid
    alignment fits about as well and must not displace the prediction's."""
    if r_ok != best_ok:
        return r_ok
    return r.fitness > best.fitness + margin
