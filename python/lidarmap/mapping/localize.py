"""Localisation only, in a saved map: the mapper's tracking without its map updates.

:class:`Localizer` loads a session (:mod:`lidarmap.mapping.session`): every keyframe's scan
and views, placed in the map frame, become one fixed local map that ICP tracks against --
the densest voxels that hold ``evidence`` of the saved returns, one mean point each
(:func:`supported_points`); nothing is added to it and the occupancy grid is not updated.
From a known start it tracks at once; from none (``start=None``) it first relocalises
globally: ``gather`` s of revolutions, placed by the prediction, are matched over the whole
map and every heading with the branch-and-bound correlative matcher
(:class:`lidarmap.core.correlative.CorrelativeMatcher`), coarse to fine (cells of
``COARSE_FACTOR`` x 5 cm, then 5 cm around the best), until a match scores at least
``min_score``; then the filter restarts there and tracking goes on. The filter predicts
once a revolution with the wheel odometry's steps composed. Feed it as a mapper
(:meth:`feed`, :meth:`add_scan`); :attr:`located` says whether it has found itself and
:attr:`corrected` is the trajectory in the map's frame.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .. import _core
from ..config import MapperConfig
from ..core.correlative import CorrelativeMatcher
from ..core.icp import IcpMatcher
from ..core._validate import integer, positive, real
from ..core.se2 import _compose, pose_to_matrix
from .matching import LocalMap
from .motion import odometry_sigmas
from .session import ContinuedMapper, _unragged, open_session

__all__ = ["Localizer", "supported_points"]

_ZERO = np.zeros(3)
FINE_RESOLUTION = 0.05  # m, the finest cells of the global search's field (or the grid's, if coarser)
COARSE_FACTOR = 2  # the global search's first pass: cells this many times the fine ones


class _FixedMap(LocalMap):
    """The whole saved map as the local map: never a new keyframe."""

    def __init__(self, cfg, points: np.ndarray):
        super().__init__(cfg)
        self.points = np.ascontiguousarray(points)
        self.matcher = IcpMatcher(self.points)
        self.pose = np.zeros(3)

    def wants(self, pose, trusted: bool = True) -> bool:
        return False

    def add(self, pose, pts) -> None:  # the map stays as it was saved
        return


class _ReadOnlyGrid:
    """The saved map's grid, shown but never updated."""

    def __init__(self, grid):
        self._grid = grid

    def insert(self, pose, points) -> None:
        return

    def __getattr__(self, name):
        return getattr(self._grid, name)


def supported_points(points: np.ndarray, voxel: float, evidence: float) -> np.ndarray:
    """The map's points where the evidence is: one point per voxel of side ``voxel`` (m), the
    mean of the points in it, for the densest voxels that together hold the fraction
    ``evidence`` (0-1] of ``points`` (M, 2, m); 1 keeps every voxel.

    A saved map holds every view's returns: a wall seen from many places is a dense band,
    while a return of a far, noisy reading (range noise grows with the range) lands alone in
    a voxel of its own. Voxels are many more than walls there, so one point per voxel would
    let the noise outnumber the walls; weighted by how many returns fell in them, the noise
    is the light tail that is left out."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(pts):
        return pts.copy()
    k = np.floor(pts / voxel).astype(np.int64)
    k -= k.min(axis=0)
    key = k[:, 0] * (int(k[:, 1].max()) + 1) + k[:, 1]
    _, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    centres = np.column_stack([np.bincount(inv, pts[:, 0]), np.bincount(inv, pts[:, 1])]) / count[:, None]
    order = np.argsort(-count, kind="stable")
    held = np.cumsum(count[order]) / len(pts)
    keep = order[: int(np.searchsorted(held, min(float(evidence), 1.0) - 1e-12)) + 1]
    return np.ascontiguousarray(centres[np.sort(keep)])


def _map_points(d) -> np.ndarray:
    """Every keyframe scan and view of a session, in the map frame (M, 2)."""
    parts = []
    for pose, pts in zip(d["keyframe_poses"], _unragged(d, "keyframe_scans")):
        parts.append(_core.transform_points(pose_to_matrix(pose), np.ascontiguousarray(pts)))
    for pose, pts in zip(d["view_poses"], _unragged(d, "view_points")):
        parts.append(_core.transform_points(pose_to_matrix(pose), np.ascontiguousarray(pts)))
    return np.concatenate(parts) if parts else np.empty((0, 2))


class Localizer(ContinuedMapper):
    """Track the robot in a saved map (see the module's text).

    Parameters
    ----------
    session : a folder holding ``session.lmsession`` (any lidarmap output folder) or the file.
    start : the robot's pose in the map (x m, y m, theta rad), or None: unknown, found by
        the global search.
    config : the session's configuration by default (loop closure is always off here).
    min_score : the correlative score (mean likelihood of the scan's points, 0-1, on the 5 cm
        field of the fine pass) a global match needs to be taken.
    gather : s of revolutions gathered (placed by the prediction) into the scan the global
        search matches.
    evidence : the fraction (0-1] of the saved returns the map tracked against keeps: the
        densest voxels (side ``icp.voxel`` m) that hold it, one mean point each
        (:func:`supported_points`); the rest is mostly range noise of far readings.
    verify : revolutions (at 8 Hz, 0.5 s) tracked from a global match before it is taken:
        all but one must align acceptably against the map (ICP, as in tracking), or the
        match is dropped (counted in ``rejected_matches``) and the search goes on; 0 takes
        a match at once. A place that only looks like the robot's from one gathered scan
        does not keep explaining the revolutions that follow.
    """

    def __init__(
        self,
        session: Union[str, Path],
        *,
        start=None,
        config: Optional[MapperConfig] = None,
        min_score: float = 0.6,
        gather: float = 1.5,
        evidence: float = 0.7,
        verify: int = 4,
    ):
        verify = integer(verify, "verify", minimum=0)
        evidence = real(positive(evidence, "evidence"), "evidence", maximum=1.0)
        p, _, d, config = open_session(session, config)
        config = dataclasses.replace(config, loop=dataclasses.replace(config.loop, enabled=False))
        saved = _map_points(d)
        points = supported_points(saved, config.icp.voxel, evidence)
        if not len(points):
            raise ValueError(f"{p}: the session holds no map points to localise in")
        super().__init__(config, start=(0.0, 0.0, 0.0) if start is None else start)
        self.located = start is not None
        self.min_score = float(min_score)
        self.local_map = _FixedMap(config.icp, points)
        grid = self._new_grid()
        for pose, pts in zip(d["view_poses"], _unragged(d, "view_points")):
            grid.insert(pose, pts)
        self.grid = _ReadOnlyGrid(grid)
        # every saved return, noise included, for the global search: its field is as wide as
        # the scattered returns a scan from anywhere in the map brings
        every = _core.voxel_downsample(saved, config.icp.voxel)
        self._fine = CorrelativeMatcher(every, resolution=max(config.grid.resolution, FINE_RESOLUTION))
        self._coarse = CorrelativeMatcher(every, resolution=COARSE_FACTOR * self._fine.resolution)
        lo, hi = points.min(axis=0), points.max(axis=0)
        self._centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
        self._half = float(max(hi - lo)) / 2 + 0.5
        self.global_searches = 0
        self.verify = verify
        self.rejected_matches = 0  # global matches the revolutions after them did not confirm
        self._trial: Optional[list] = None
        self.gather = float(gather)
        self._seen: list = []
        self._seen_since: Optional[float] = None
        self._motion = np.zeros(3)  # the revolution's odometry so far, in its first frame
        self._raw_motion = np.zeros(3)  # the same without the calibration (dead reckoning)
        self._motion_var = np.zeros((3, 3))  # its covariance there, upper half (m^2, rad^2)
        self._motion_steps = 0

    # ------------------------------------------------------------------ prediction
    # The wheel odometry's steps (one per encoder interval, several per revolution) are
    # composed into one increment per revolution and the filter predicts once, before the
    # scan is matched: the variances of the steps add up along the path (see
    # lidarmap.mapping.motion.odometry_sigmas), and nothing reads the filter in between. The
    # per-step prediction was most of the tracking's time.
    def _predict(self, v: float, w: float, dt: float) -> None:
        rates = self.config.ekf.odometry_noise
        if rates is None:
            return super()._predict(v, w, dt)
        raw = delta = _core.unicycle_motion(_ZERO, v, w, dt)
        if self.calibration is not None:
            self.calibration.add_odometry(raw)
            delta = _core.unicycle_motion(_ZERO, *self.calibration.correct(v, w), dt)
        st, _, sr = odometry_sigmas(delta, rates, self.config.robot.track)
        # the step composed onto the revolution's motion m; the motion's covariance V (in the
        # revolution's first frame) carried through the step's Jacobian F = [[1, 0, -dy],
        # [0, 1, dx], [0, 0, 1]] as the filter's prediction would, plus the step's noise
        # (along its heading, and of the turn) in the frame after it, as Mapper._predict adds it
        m = self._motion
        c, n = math.cos(m[2]), math.sin(m[2])
        dx, dy = c * delta[0] - n * delta[1], n * delta[0] + c * delta[1]
        m[0] += dx
        m[1] += dy
        m[2] += delta[2]
        V, a, b = self._motion_var, -dy, dx
        V[0, 0] += 2.0 * a * V[0, 2] + a * a * V[2, 2]
        V[0, 1] += a * V[1, 2] + b * V[0, 2] + a * b * V[2, 2]
        V[1, 1] += 2.0 * b * V[1, 2] + b * b * V[2, 2]
        V[0, 2] += a * V[2, 2]
        V[1, 2] += b * V[2, 2]
        c, n, vt = math.cos(m[2]), math.sin(m[2]), st * st
        V[0, 0] += c * c * vt
        V[0, 1] += c * n * vt
        V[1, 1] += n * n * vt
        V[2, 2] += sr * sr
        self._motion_steps += 1
        self._wheel_odometry = True
        self._raw_motion = _compose(self._raw_motion, raw)

    def _flush_motion(self) -> None:
        """The filter's prediction with the odometry composed since the last one."""
        if not self._motion_steps:
            return
        th = float(self.ekf.x[2])
        self.ekf.predict_odometry(self._motion, 0.0)  # the odometry noise only, as Mapper._predict
        c, n = np.cos(th), np.sin(th)
        G = np.array([[c, -n, 0.0], [n, c, 0.0], [0.0, 0.0, 1.0]])
        V = np.triu(self._motion_var) + np.triu(self._motion_var, 1).T  # only the upper half is kept
        P = self.ekf.P + G @ V @ G.T
        self.ekf._reset(self.ekf.x, 0.5 * (P + P.T))  # P plus a sum of PSD terms: symmetric, PD
        self.stats.predictions += self._motion_steps
        self._dead_reckoning = _compose(self._dead_reckoning, self._raw_motion)
        self._motion, self._raw_motion, self._motion_var = np.zeros(3), np.zeros(3), np.zeros((3, 3))
        self._motion_steps = 0

    def _process(self, pts: np.ndarray, times: np.ndarray, t: float) -> bool:
        self._flush_motion()
        return super()._process(pts, times, t)

    def finish(self) -> int:
        n = super().finish()
        self._flush_motion()
        return n

    def _global_match(self, seen: np.ndarray):
        """The gathered scan ``seen`` (sensor frame, m) over the whole map and every heading:
        first on the coarse field (cells ``COARSE_FACTOR`` times the fine ones, the scan one
        point per coarse cell), then on the fine field within two coarse cells and two
        coarse heading steps of the coarse pose; found when the fine score reaches
        ``min_score``."""
        coarse = _core.voxel_downsample(seen, self._coarse.resolution)
        c = self._coarse.match(coarse, self._centre, self._half, np.pi)
        fine = _core.voxel_downsample(seen, self.config.icp.voxel)
        return self._fine.match(
            fine, c.pose, 2.0 * self._coarse.resolution, 2.0 * c.angular_step, min_score=self.min_score
        )

    def _scan_to_map(self, pts: np.ndarray, t: float) -> bool:
        if not self.located and self._trial is not None:
            # a global match on trial: tracked from there, it must explain the next revolutions
            trusted = super()._scan_to_map(pts, t)
            self._trial[0] += 1
            self._trial[1] += int(trusted)
            if self._trial[0] >= self.verify:
                self.located = self._trial[1] >= self.verify - 1
                if not self.located:
                    self.rejected_matches += 1
                self._trial, self._seen, self._seen_since = None, [], None
            return trusted
        if not self.located:
            # the revolutions so far, placed by the prediction (odometry, gyro) in the frame the
            # filter started in, and searched as one scan from the current pose: a wider view
            # than one revolution tells places that look alike apart
            self._seen.append(_core.transform_points(pose_to_matrix(self.ekf.x), np.ascontiguousarray(pts)))
            if self._seen_since is None:
                self._seen_since = t
            if t - self._seen_since < self.gather or sum(len(p) for p in self._seen) < self.config.scan.min_points:
                return False
            here = np.linalg.inv(pose_to_matrix(self.ekf.x))
            seen = _core.transform_points(here, np.ascontiguousarray(np.concatenate(self._seen)))
            self.global_searches += 1
            r = self._global_match(seen)
            if not r.found:
                self._seen, self._seen_since = [], None
                return False
            self.ekf.reset(r.pose, np.diag([0.05, 0.05, 0.02]) ** 2)
            self._dead_reckoning = np.asarray(r.pose, dtype=np.float64).copy()
            # the gyro's heading from here on: the found one, plus the yaw turned since
            self.start = np.array([self.start[0], self.start[1], r.pose[2]])
            yaw = self.motion.gyro_yaw_at(t)
            self._yaw0 = yaw if yaw is not None else self._yaw0
            if self.verify > 0:
                self._trial = [0, 0]  # revolutions tracked from the match, of them aligned
                return self._scan_to_map(pts, t)
            self.located = True
        return super()._scan_to_map(pts, t)
