"""The mapper: samples in, a map and trajectories out (thesis chapter 5), live or offline.

One code path serves both: :meth:`Mapper.feed` takes any chunk of a
:class:`~lidarmap.io.recording.Recording` (LiDAR samples, gyro, encoder ticks, commands) in
time order -- a whole recorded run or what a live link received in the last 50 ms -- and
processes every revolution that is complete. Scan-level logs (CARMEN, BreezySLAM, the X4
dataset) come in through :meth:`Mapper.add_scan`, which joins the same pipeline after the
revolution assembly.

The mapper composes small parts, each in its own module and tested on its own:

- :class:`~lidarmap.mapping.motion.MotionInput`: commands, encoders and gyro become motion
  intervals; the EKF predicts through them with the real dt on the sensor clock (eqs. 10-12,
  4-5), or with a log's odometry increments, or -- with no odometry at all -- with the
  corrected trajectory's last increment (constant velocity) and wide noise;
- :class:`~lidarmap.mapping.assembly.RevolutionAssembler` and
  :func:`~lidarmap.mapping.assembly.deskew`: revolutions from the sample stream (polar to
  Cartesian, eq. 26), each sample moved into the frame of the revolution's end;
- :class:`~lidarmap.mapping.matching.ScanMatcher` against a
  :class:`~lidarmap.mapping.matching.LocalMap` of recent keyframes: ICP from the prediction,
  other starts when it is doubtful, the correlative search when nothing else holds (or, in
  the thesis preset, ICP against the previous revolution from identity, accumulated as
  T_acc = T_acc T, eq. 28);
- :class:`~lidarmap.mapping.policy.FilterPolicy`: the ICP pose (R from its covariance, or
  fixed) and the gyro heading update the filter (every angle innovation wrapped), or restart
  it when the prediction was wrong;
- the log-odds grid (Algorithm 1) takes each scan at the corrected pose; after the last
  revolution :meth:`Mapper.close_loops` optimises the keyframes as a pose graph with loop
  closures (:mod:`lidarmap.mapping.loops`) and rebuilds the map; :meth:`Mapper.save` writes
  the files (:mod:`lidarmap.io.outputs`).

The "predicted" trajectory is the dead reckoning of the control input alone (the thesis's
black dashed line); the "corrected" one is the EKF's (green dashed); the "optimized" one is
the corrected one after loop closure.

The module is about 550 lines: the Mapper's state, its pipeline and the prediction helpers
(the odometry increment, its calibration, the constant-velocity guess), which are the next
part to move into a small object of their own.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional, Union

import numpy as np

from .. import _core
from ..config import MapperConfig
from ..core._validate import as_pose, as_vector
from ..core.ekf import EKF
from ..core.grid import OccupancyGrid
from ..core.icp import IcpMatcher
from ..core.se2 import _between, _compose, _pose_of, compose, inverse, pose_to_matrix, wrap_angle
from ..io.recording import LidarSamples, Recording
from .assembly import RevolutionAssembler, deskew
from .calibration import OdometryCalibration
from ._rows import Rows
from .keyframes import KeyframeScans
from .matching import LOST_AFTER, LocalMap, MotionReach, ScanMatcher
from .motion import CONSTANT_VELOCITY_NOISE, MotionInput, increment_sigmas, odometry_sigmas
from .policy import FilterPolicy
from .stats import MapperStats

__all__ = ["Mapper", "MapperStats"]

MAX_HELD = 5  # revolutions with too few returns held for the next at most


class Mapper:
    """Build an occupancy grid and the predicted and corrected trajectories.

    Parameters
    ----------
    config : a :class:`~lidarmap.config.MapperConfig` (default: the "default" preset).
    start : the robot's pose at the start in the map frame (x m, y m, theta rad).

    Attributes
    ----------
    grid : the :class:`~lidarmap.OccupancyGrid`.
    ekf : the :class:`~lidarmap.EKF`.
    stats : :class:`MapperStats`.
    """

    def __init__(self, config: Optional[MapperConfig] = None, *, start=(0.0, 0.0, 0.0)):
        self.config = MapperConfig.preset("default") if config is None else config
        if not isinstance(self.config, MapperConfig):
            raise TypeError(f"config must be a MapperConfig, got {type(config).__name__}")
        self.config.validate()
        c = self.config
        self.start = as_pose(start, "start").copy()
        self.ekf = EKF(self.start, P0=c.ekf.P0, Q=c.ekf.Q, R=c.ekf.R)
        self.grid = self._new_grid()
        self.stats = MapperStats()
        # The parts.
        self.motion = MotionInput(c.robot)
        self.assembler = RevolutionAssembler()
        self.local_map = LocalMap(c.icp)
        self.matcher = ScanMatcher(c.icp)
        self.reach = MotionReach()  # how far the robot can have got since its last accepted scan
        self.policy = FilterPolicy(c, self.ekf, self._gyro_heading)
        self.calibration = OdometryCalibration() if c.ekf.calibrate_odometry and c.robot.odometry else None
        # State.
        self._dead_reckoning = self.start.copy()  # the "predicted" pose: control input alone
        self._t: Optional[float] = None  # time the filter's state refers to, s
        self._predicted = Rows(4)  # [t, x, y, theta] per revolution
        self._corrected = Rows(4)
        self._covariances = Rows(9)  # the EKF's P, row-major
        self._failures = 0  # scans in a row without an acceptable alignment
        self._held: List[np.ndarray] = []  # sparse revolutions' points (map frame) awaiting the next
        self._previous_points: Optional[np.ndarray] = None  # scan to scan
        self._t_acc = np.eye(3)  # the thesis's accumulated scan-to-scan transform (eq. 28)
        self._last_log_odometry: Optional[np.ndarray] = None
        self._wheel_odometry = False  # predicting with odometry_noise (the robot's own wheels)
        self._revolution_start_pose = self.start.copy()
        self._revolution_start_t: Optional[float] = None
        self._calibration_alignment = None  # this scan's (pose, R) for the calibration
        # Loop closure (config.loop.enabled): the keyframes' scans and merged views, to
        # search for loops and draw the map again (memory grows with the keyframes, not time;
        # a place's revisits beyond loop.keep_visits keep their node, not their scan or views).
        self.keyframes = KeyframeScans(
            0.5 * c.grid.resolution,
            2.0 * c.grid.resolution,
            keep_visits=c.loop.keep_visits,
            revisit_distance=2.0 * c.icp.keyframe_distance,
            revisit_angle=c.icp.keyframe_angle,
            separation=c.loop.min_separation,
        )
        self._new_keyframe = False
        self._optimized: Optional[np.ndarray] = None
        self.loop_result = None

    def _new_grid(self) -> OccupancyGrid:
        g = self.config.grid
        return OccupancyGrid(
            g.size,
            g.resolution,
            p_occ=g.p_occ,
            p_free=g.p_free,
            clamp=g.clamp,
            growable=g.growable,
            max_size=g.max_size,
            center=self.start[:2] if g.growable else (0.0, 0.0),
            band=g.band,
            band_per_m=g.band_per_m,
            hits_win=g.hits_win,
        )

    # ------------------------------------------------------------------ results
    @property
    def predicted(self) -> np.ndarray:
        """Dead reckoning of the control input alone, (N, 4) rows [t s, x m, y m, theta rad], one per revolution."""
        return self._predicted.array()

    @property
    def corrected(self) -> np.ndarray:
        """The EKF's trajectory, (N, 4) rows [t s, x m, y m, theta rad], one per revolution."""
        return self._corrected.array()

    @property
    def optimized(self) -> Optional[np.ndarray]:
        """After :meth:`close_loops`: the corrected trajectory with the loop closures' pose
        graph applied, (N, 4) rows [t s, x m, y m, theta rad]; else None."""
        return None if self._optimized is None else self._optimized.copy()

    @property
    def covariances(self) -> np.ndarray:
        """The EKF's covariance after each revolution, (N, 3, 3)."""
        return self._covariances.array().reshape(-1, 3, 3)

    @property
    def nis(self) -> np.ndarray:
        """NIS of every filter update, (K, 3) rows [t s, NIS, dof]: dof 3 for a pose
        observation, 1 for a gyro heading (for consistency checks: NIS ~ chi^2(dof))."""
        return self.policy.nis.array()

    @property
    def pose(self) -> np.ndarray:
        """The current corrected pose (x m, y m, theta rad)."""
        return self.ekf.x

    # ------------------------------------------------------------------ inputs
    def feed(self, recording: Recording) -> int:
        """Consume a chunk of streams in time order; returns the revolutions processed.

        Chunks must follow each other in time (a live link's successive polls, or a whole
        recording at once). The last revolution stays pending until the next one starts
        or :meth:`finish` is called.
        """
        if not isinstance(recording, Recording):
            raise TypeError(f"recording must be a lidarmap.Recording, got {type(recording).__name__}")
        if self.config.robot.odometry:
            self.motion.take_commands(recording.commands)
            self.motion.take_encoders(recording.encoders)
        self.motion.take_gyro(recording.gyro)
        return sum(self._revolution(rev) for rev in self.assembler.take(recording.lidar))

    def finish(self) -> int:
        """Process the pending revolution, if any; returns 0 or 1."""
        rev = self.assembler.finish()
        return 0 if rev is None else self._revolution(rev)

    def add_scan(self, time: float, ranges, angles, *, odometry=None, sample_times=None) -> bool:
        """Process one scan of a scan-level log.

        Parameters
        ----------
        time : the scan's time, s (not decreasing from scan to scan).
        ranges, angles : (N,) readings, m and rad in the sensor frame; 0, NaN and inf are no-returns.
        odometry : the robot's odometry pose (x m, y m, theta rad) at this scan, in the
            odometry's own frame; the increment from the previous scan drives the
            prediction. Without it (scan-only mapping) the prediction continues the
            corrected trajectory's last increment (constant velocity), with wide noise.
        sample_times : (N,) time of each reading (s) for de-skew; default: all at ``time``.

        Returns True when the scan was aligned and trusted.
        """
        t = float(time)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {time}")
        if self._t is not None and t < self._t:
            raise ValueError(f"time must not go backwards: {t} s after {self._t} s")
        r = as_vector(ranges, "ranges")
        a = as_vector(angles, "angles")
        if r.shape != a.shape:
            raise ValueError(f"ranges and angles must have the same length, got {r.shape[0]} and {a.shape[0]}")
        st = np.full(r.shape, t) if sample_times is None else as_vector(sample_times, "sample_times")
        if st.shape != r.shape:
            raise ValueError("sample_times must have the same length as ranges")
        if odometry is not None and self.config.robot.odometry:
            odo = as_pose(odometry, "odometry")
            if self._last_log_odometry is not None and self._t is not None:
                delta = _between(self._last_log_odometry, odo)
                self._predict_increment(self._calibrated(delta), t - self._t)
                self._dead_reckoning = _compose(self._dead_reckoning, delta)
            self._last_log_odometry = odo
        elif self._t is not None:
            cv = self._constant_velocity_increment(t)
            if cv is not None:
                self._predict_increment(cv, t - self._t, increment_sigmas(cv, CONSTANT_VELOCITY_NOISE))
        self._t = t
        pts, kept = _core.polar_to_cartesian(r, a, self.config.scan.min_range, self.config.scan.max_range)
        return self._process(pts, st[kept.astype(np.intp)], t)

    # ------------------------------------------------------------------ the pipeline
    def _revolution(self, rev: LidarSamples) -> int:
        """One revolution of the sample stream: predict to its end, then process it."""
        t_end = float(rev.t[-1])
        if self._revolution_start_t is None:
            self._revolution_start_t = float(rev.t[0])
        if self._t is None:
            self._t = t_end
        elif t_end > self._t:
            self.motion.advance(self._t, t_end, self._predict)
            self._t = t_end
        pts, kept = _core.polar_to_cartesian(
            np.ascontiguousarray(rev.range),
            np.ascontiguousarray(rev.angle),
            self.config.scan.min_range,
            self.config.scan.max_range,
        )
        self._process(pts, rev.t[kept.astype(np.intp)], t_end)
        return 1

    def _process(self, pts: np.ndarray, times: np.ndarray, t: float) -> bool:
        """De-skew, match, correct, map: one scan whose prediction is done."""
        c = self.config
        self.stats.revolutions += 1
        if c.scan.deskew:
            pts = self._deskew(pts, np.asarray(times, dtype=np.float64), t)
        self._revolution_start_pose = self._dead_reckoning.copy()
        self._revolution_start_t = t
        trusted = False
        if len(pts) < c.scan.min_points:
            self.stats.too_few_points += 1
        if c.icp.mode == "scan_to_map":
            trusted = self._accumulate(pts, t)
        elif len(pts) >= c.scan.min_points:
            trusted = self._scan_to_scan(pts, t)
        elif self.stats.revolutions > 1:
            self._refused("too few returns")
        pose = self.ekf.x
        if len(pts):
            self.grid.insert(pose, pts)
        if c.loop.enabled and c.icp.mode == "scan_to_map":
            if self._new_keyframe:
                self.keyframes.add_keyframe(len(self._corrected), pose, pts)
                self._new_keyframe = False
            self.keyframes.add_revolution(len(self._corrected), pose, pts)
        self._predicted.append((t, *self._dead_reckoning))
        self._corrected.append((t, *pose))
        self._covariances.append(self.ekf.P.ravel())
        if self.calibration is not None:
            z = self._calibration_alignment
            self.calibration.end_scan(None if z is None else z[0], None if z is None else z[1], pose, self.ekf.P)
            self._calibration_alignment = None
        return trusted

    def _accumulate(self, pts: np.ndarray, t: float) -> bool:
        """Scan to map, for revolutions with too few returns to align alone (a sparse
        sensor) too: they are held, in the map frame at their predicted pose, and aligned
        together with the next revolutions once there are enough points (at most MAX_HELD
        revolutions; the accumulation of Hess et al. 2016)."""
        c = self.config
        held = self._held + (
            [_core.transform_points(pose_to_matrix(self.ekf.x), np.ascontiguousarray(pts))] if len(pts) else []
        )
        merged = pts
        if len(held) > 1:
            merged = _core.transform_points(
                pose_to_matrix(inverse(self.ekf.x)), np.ascontiguousarray(np.concatenate(held))
            )
        if len(merged) < c.scan.min_points and len(held) < MAX_HELD:
            self._held = held
            return False
        self._held = []
        trusted = len(merged) >= c.scan.min_points and self._scan_to_map(merged, t)
        if len(held) > 1:
            self.stats.merged += len(held) - 1
            self.stats.merged_aligned += (len(held) - 1) * int(trusted)
        if len(merged) < c.scan.min_points and self.stats.revolutions > 1:
            self._refused("too few returns")
        return trusted

    def _scan_to_map(self, pts: np.ndarray, t: float) -> bool:
        """Match against the local map from the prediction, correct the filter, and make the
        scan a keyframe when the robot has moved on."""
        trusted = False
        if not self.local_map.empty:
            m = self.matcher.match(
                pts,
                self.local_map,
                self.ekf.x,
                self._constant_velocity_pose(t),
                self.ekf.P,
                lost=self._failures >= LOST_AFTER and self._failures % LOST_AFTER == 0,
                reach=lambda: self.reach.window(t),  # asked only if the correlative search runs
            )
            self.stats.recovery_attempts += m.attempts
            self.stats.correlative_attempts += m.correlative
            self._failures = 0 if m.ok else self._failures + 1
            if not m.ok:
                self._refused(m.why)
            if self._trust(m.result.iterations, m.ok):
                gate = self._wheel_odometry and self._failures < LOST_AFTER
                if not m.recovered:
                    self._calibration_alignment = (_pose_of(m.result.matrix), self.policy.observation_noise(m.result))
                self.stats.relocalisations += self.policy.apply(m.result, t, recovered=m.recovered, gate=gate)
                self.stats.gyro_updates = self.policy.gyro_updates
                self.reach.accepted(t, self.ekf.x)
                trusted = True
        pose = self.ekf.x
        if self.local_map.wants(pose, trusted):
            self.local_map.add(pose, pts)
            self._new_keyframe = self.config.loop.enabled
            self.stats.keyframes += 1
        return trusted

    def _scan_to_scan(self, pts: np.ndarray, t: float) -> bool:
        """The thesis: ICP against the previous revolution from identity, T_acc = T_acc T (eq. 28)."""
        prev, self._previous_points = self._previous_points, pts
        if prev is None:
            return False
        r = self.matcher.icp(pts, IcpMatcher(prev), None)
        why = self.matcher.judge(r)
        if why:
            self._refused(why)
        if not self._trust(r.iterations, not why):
            return False
        self._t_acc = self._t_acc @ r.matrix
        self.policy.update(compose(self.start, _pose_of(self._t_acc)), self.policy.observation_noise(r), t)
        self.stats.gyro_updates = self.policy.gyro_updates
        return True

    def _refused(self, why: str) -> None:
        self.stats.rejections[why] = self.stats.rejections.get(why, 0) + 1

    def _trust(self, iterations: int, ok: bool) -> bool:
        self.stats.icp_iterations.append(iterations)
        if ok:
            self.stats.aligned += 1
        else:
            self.stats.rejected += 1
        return ok

    # ------------------------------------------------------------------ prediction
    def _predict(self, v: float, w: float, dt: float) -> None:
        raw_v, raw_w = v, w
        if self.calibration is not None:
            self.calibration.add_odometry(np.asarray(_core.unicycle_motion(np.zeros(3), v, w, dt)))
            v, w = self.calibration.correct(v, w)
        rates = self.config.ekf.odometry_noise
        if rates is None:
            self.ekf.predict(v, w, dt)  # Q dt
        else:  # noise that grows with the motion (motion.odometry_sigmas)
            self._wheel_odometry = True
            delta = np.asarray(_core.unicycle_motion(np.zeros(3), v, w, dt))
            self._predict_increment(delta, 0.0, odometry_sigmas(delta, rates, self.config.robot.track))
            self.stats.predictions -= 1  # counted once, below
        self._dead_reckoning = np.asarray(_core.unicycle_motion(self._dead_reckoning, raw_v, raw_w, dt))
        self.stats.predictions += 1

    def _calibrated(self, delta: np.ndarray) -> np.ndarray:
        """A log's odometry increment (robot frame) with the calibration applied; the raw
        one goes into the segment the calibration learns from."""
        if self.calibration is None:
            return delta
        self.calibration.add_odometry(delta)
        _, th = self.calibration.correct(float(delta[0]), float(delta[2]))
        k = self.calibration.distance_scale
        return np.array([k * delta[0], k * delta[1], th])

    def _predict_increment(self, delta: np.ndarray, dt: float, sigmas: Optional[np.ndarray] = None) -> None:
        """Predict with a robot-frame increment; its noise is Q dt plus, given ``sigmas`` (m,
        m, rad in the robot frame; :func:`~lidarmap.mapping.motion.increment_sigmas`), theirs."""
        self.ekf.predict_odometry(delta, max(dt, 0.0))
        if sigmas is not None:
            x, P = self.ekf.x, self.ekf.P
            c, s = math.cos(x[2]), math.sin(x[2])
            G = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            P = P + G @ np.diag(sigmas**2) @ G.T
            self.ekf.reset(x, 0.5 * (P + P.T))
        self.stats.predictions += 1

    def _last_increment(self) -> Optional[tuple]:
        """(t0 s, t1 s, pose at t1, increment from t0 to t1 in the frame at t0) of the
        corrected trajectory's last step; None before two poses or for a zero interval."""
        if len(self._corrected) < 2:
            return None
        (t0, *a), (t1, *b) = self._corrected[-2], self._corrected[-1]
        if t1 - t0 <= 1e-6:
            return None
        return t0, t1, b, _between(a, b)

    def _constant_velocity_increment(self, t: float) -> Optional[np.ndarray]:
        """The corrected trajectory's last increment scaled to end at t (robot frame), or None."""
        last = self._last_increment()
        if last is None or t <= last[1]:
            return None
        t0, t1, _, d = last
        return d * ((t - t1) / (t1 - t0))

    def _constant_velocity_pose(self, t: float) -> Optional[np.ndarray]:
        """The last corrected pose moved on by the last corrected increment, scaled to t
        (None when t is more than five increments ahead)."""
        last = self._last_increment()
        if last is None or t - last[1] > 5.0 * (last[1] - last[0]):
            return None
        t0, t1, pose, d = last
        return _compose(pose, d * ((t - t1) / (t1 - t0)))

    # ------------------------------------------------------------------ de-skew
    def _gyro_heading(self, t: float) -> Optional[float]:
        """The gyro's heading at time t in the map frame (start heading + integrated yaw)."""
        yaw = self.motion.gyro_yaw_at(t)
        return None if yaw is None else float(wrap_angle(self.start[2] + yaw))

    def _turn_rate(self, t0: float, t1: float) -> Optional[float]:
        """The robot's turn rate over [t0, t1] (rad/s) from the gyro, else from the last
        increment of the corrected trajectory; None when neither is known."""
        a, b = self.motion.gyro_yaw_at(t0), self.motion.gyro_yaw_at(t1)
        if a is not None and b is not None:
            return (b - a) / (t1 - t0)
        last = self._last_increment()
        return None if last is None else last[3][2] / (last[1] - last[0])

    def _deskew(self, pts: np.ndarray, times: np.ndarray, t_end: float) -> np.ndarray:
        """Move each point into the sensor frame at t_end with a constant velocity over the
        revolution: the dead-reckoned speed, and the turn rate of the gyro (or of the
        corrected trajectory's last increment). Wheel encoders resolve heading coarsely --
        one LM393 slot of difference between the wheels is 0.08 rad -- so their turn rate
        over one revolution would bend straight walls."""
        t0 = self._revolution_start_t
        if t0 is None or t_end - t0 <= 1e-6 or len(pts) == 0 or times.min() >= t_end:
            return pts  # nothing to move (a scan-level log stamps every reading at the scan's time)
        d = _between(self._revolution_start_pose, self._dead_reckoning)
        T = t_end - t0
        rate = self._turn_rate(t0, t_end)
        v = math.hypot(d[0], d[1]) * math.copysign(1.0, d[0]) / T
        w = d[2] / T if rate is None else rate
        return deskew(pts, times, t_end, v, w)

    # ------------------------------------------------------------------ after the run
    def close_loops(self):
        """Close loops over the keyframes (:mod:`lidarmap.mapping.loops`) and rebuild the map.

        Call once, after the last revolution (:meth:`finish`); the pipeline and the CLI do.
        Every revolution moves with the correction of its latest keyframe; :attr:`grid`
        becomes the map built with those poses and :attr:`optimized` holds them (the EKF's
        :attr:`corrected` trajectory is kept). Returns the
        :class:`~lidarmap.mapping.loops.LoopResult`, or None when ``config.loop.enabled`` is
        off or the mapper matches scan to scan.
        """
        from .loops import close_loops

        c = self.config
        if not c.loop.enabled or c.icp.mode != "scan_to_map" or not len(self.keyframes):
            return None
        corrected = self.corrected
        kf = np.asarray(self.keyframes.revolutions, dtype=np.intp)
        est = corrected[kf, 1:]
        res = close_loops(est, self.keyframes.scans, c.loop)
        self.loop_result = res
        self.stats.loop_closures = len(res.closures)
        opt = corrected.copy()
        # Each revolution's latest keyframe (-1 before the first).
        latest = np.searchsorted(kf, np.arange(len(corrected)), side="right") - 1
        for r, k in enumerate(latest):
            if k >= 0:
                opt[r, 1:] = _compose(res.poses[k], _between(est[k], corrected[r, 1:]))
        self._optimized = opt
        if res.closures:
            grid = self._new_grid()
            for r, pts in self.keyframes.before_first():
                grid.insert(opt[r, 1:], pts)
            for pose, pts in self.keyframes.views(np.asarray(res.poses)):
                grid.insert(pose, pts)
            self.grid = grid
        return res

    @classmethod
    def load_session(cls, path: Union[str, Path], config: Optional[MapperConfig] = None) -> "Mapper":
        """A mapper that continues a saved session (:func:`lidarmap.mapping.session.load_session`)."""
        from .session import load_session

        return load_session(path, config)

    def save(
        self,
        out_dir: Union[str, Path],
        *,
        groundtruth: Optional[np.ndarray] = None,
        title: str = "",
        dpi: int = 120,
        size=None,
    ) -> Dict[str, Path]:
        """Write the map and trajectories to ``out_dir`` (:func:`lidarmap.io.outputs.save_run`).

        Files: map.pgm + map.yaml (ROS map_server), map.png (the thesis's style),
        trajectory_predicted.tum, trajectory_corrected.tum, trajectory_optimized.tum (after
        :meth:`close_loops`), trajectory_groundtruth.tum (when ``groundtruth``, (M, 4)
        [t, x, y, theta], is given) and config.yaml; ``dpi`` and ``size`` (inches) of
        map.png as in save_run. Returns {name: path}.
        """
        from ..io.outputs import save_run

        trajectories = {
            "predicted": self.predicted,
            "corrected": self.corrected,
            "optimized": self._optimized,
            "groundtruth": groundtruth,
        }
        return save_run(out_dir, self.grid, trajectories, self.config, title=title, dpi=dpi, size=size)
