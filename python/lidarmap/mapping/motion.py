"""Motion input: commands, encoder ticks and gyro readings become motion the filter predicts with.

:class:`MotionInput` keeps, in time order, the intervals (t0 s, t1 s, v m/s, omega rad/s)
the robot moved through -- from the encoders when there are any (eqs. 10-12 and 4-5 of
:mod:`lidarmap.mapping.odometry`), else from the commands in force -- and the gyro's yaw
unwrapped since the start. :meth:`MotionInput.advance` walks the intervals up to a time and
hands each piece to a predict function (the EKF's and the dead reckoning's).

The extra noise of the constant-velocity guess of a scan-only run (beyond Q dt) follows the
odometry motion model of Thrun, Burgard and Fox (2005, sec. 5.4):
:func:`increment_sigmas`.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable, Deque, List, Optional, Tuple

import numpy as np

from ..config import RobotConfig
from ..io.recording import VELOCITY_COMMAND
from .odometry import body_velocity, rpm_from_pulses, wheel_angular_speed, wheel_linear_speed

__all__ = ["MotionInput", "CONSTANT_VELOCITY_NOISE", "increment_sigmas", "odometry_sigmas"]

# Without odometry the next increment is the last one (constant velocity), give or take half
# of it: alpha1..alpha4 of the odometry motion model (rad per rad, rad per m, m per m, m per
# rad of motion) and a floor (m, rad) per step, on top of Q dt. A log's odometry keeps Q dt
# alone: measured on the dataset benchmark, extra odometry noise let doubtful alignments
# pull harder (Intel's corrected ATE 2.5 m against 1.7 m).
CONSTANT_VELOCITY_NOISE = ((0.5, 0.2, 0.5, 0.1), (0.005, 0.005))


def increment_sigmas(delta, model) -> np.ndarray:
    """Standard deviations (m, m, rad) in the robot frame of a motion increment ``delta``
    (dx m, dy m, dtheta rad) under ``model`` = ((a1, a2, a3, a4), (floor m, floor rad))."""
    (a1, a2, a3, a4), (f_t, f_r) = model
    trans, rot = math.hypot(delta[0], delta[1]), abs(delta[2])
    st = a3 * trans + a4 * rot + f_t
    sr = a1 * rot + a2 * trans + f_r
    return np.array([st, st, sr])


def odometry_sigmas(delta, rates, track: float) -> np.ndarray:
    """Standard deviations (m, m, rad) in the robot frame of a wheel-odometry increment
    ``delta`` (dx m, dy m, dtheta rad) of a differential drive with the given ``track`` (m)
    under ``rates`` = (m^2 per m of wheel travel, rad^2 per m, rad^2 per rad turned).
    Variances grow with the distance each wheel rolls (Chong & Kleeman 1997), so a turn in
    place, where the wheels roll but the centre does not move, is uncertain too, and the
    sum over any cut of a path into steps is the same."""
    k_d, k_ts, k_tt = rates
    s, r = math.hypot(delta[0], delta[1]), abs(delta[2])
    rolled = 0.5 * (abs(s - 0.5 * track * r) + (s + 0.5 * track * r))  # mean of |ds_l|, |ds_r|
    return np.sqrt([k_d * rolled, 0.0, k_ts * rolled + k_tt * r])


class MotionInput:
    """The robot's motion inputs in time order (see the module docstring).

    Parameters
    ----------
    robot : the :class:`~lidarmap.config.RobotConfig` (wheel radius, track, encoder slots,
        what the discrete commands 1-4 mean).
    """

    def __init__(self, robot: RobotConfig):
        self.robot = robot
        self.intervals: Deque[Tuple[float, float, float, float]] = deque()
        self.have_encoders = False
        self._last_ticks: Optional[Tuple[float, float, float]] = None
        self.command: Optional[Tuple[float, float, float]] = None  # (t, v, omega) in force
        self.held: Optional[Tuple[float, float]] = None  # (v, omega) of the last encoder interval
        self._gyro_t: List[np.ndarray] = []
        self._gyro_yaw: List[np.ndarray] = []
        self._gyro_last: Optional[float] = None

    # ------------------------------------------------------------------ inputs
    def take_commands(self, cmds) -> None:
        """Commands (a :class:`~lidarmap.io.recording.Commands` table): each holds until the next."""
        if self.have_encoders:
            return
        rc = self.robot
        table = {
            0: (0.0, 0.0),
            1: (rc.forward_speed, 0.0),
            2: (-rc.forward_speed, 0.0),
            3: (0.0, rc.turn_rate),
            4: (0.0, -rc.turn_rate),
        }
        for t, code, v, w in zip(cmds.t, cmds.code, cmds.v, cmds.omega):
            if int(code) == VELOCITY_COMMAND or (v != 0.0 or w != 0.0):
                vv, ww = float(v), float(w)
            elif int(code) in table:
                vv, ww = table[int(code)]
            else:
                continue
            if self.command is not None and t > self.command[0]:
                self.intervals.append((self.command[0], float(t), self.command[1], self.command[2]))
            self.command = (float(t), vv, ww)

    def take_encoders(self, enc) -> None:
        """Cumulative encoder pulses: every interval between readings, eqs. 10-12 and 4-5.
        The first encoder reading replaces the commanded motion for good."""
        if len(enc) == 0:
            return
        if not self.have_encoders:
            self.have_encoders = True
            self.intervals.clear()
            self.command = None
        rc = self.robot
        t = np.asarray(enc.t, dtype=np.float64)
        left = enc.left.astype(np.float64)
        right = enc.right.astype(np.float64)
        if self._last_ticks is not None:
            t = np.r_[self._last_ticks[0], t]
            left = np.r_[self._last_ticks[1], left]
            right = np.r_[self._last_ticks[2], right]
        self._last_ticks = (float(t[-1]), float(left[-1]), float(right[-1]))
        if len(t) < 2:
            return
        dt = np.diff(t)
        ok = dt > 0
        speeds = [
            wheel_linear_speed(
                wheel_angular_speed(rpm_from_pulses(np.diff(c)[ok], dt[ok], rc.encoder_slots)), rc.wheel_radius
            )
            for c in (left, right)
        ]
        v, w = body_velocity(speeds[0], speeds[1], rc.track)
        for t0, t1, vv, ww in zip(t[:-1][ok], t[1:][ok], v, w):
            self.intervals.append((float(t0), float(t1), float(vv), float(ww)))

    def take_velocities(self, t, v, omega) -> None:
        """Wheel odometry given as velocities (a ROS ``nav_msgs/Odometry``'s twist): reading k
        is the motion (v m/s, omega rad/s) since reading k-1, so that it makes the interval
        (t[k-1], t[k]) as two encoder readings do. Like the encoders, the first reading
        replaces the commanded motion for good."""
        t = np.asarray(t, dtype=np.float64)
        if t.size == 0:
            return
        if not self.have_encoders:
            self.have_encoders = True
            self.intervals.clear()
            self.command = None
        v = np.asarray(v, dtype=np.float64)
        w = np.asarray(omega, dtype=np.float64)
        prev = getattr(self, "_last_velocity_t", None)
        if prev is not None:
            t = np.r_[prev, t]
            v, w = np.r_[0.0, v], np.r_[0.0, w]
        self._last_velocity_t = float(t[-1])
        for k in np.nonzero(np.diff(t) > 0)[0] + 1:
            self.intervals.append((float(t[k - 1]), float(t[k]), float(v[k]), float(w[k])))

    def take_gyro(self, gyro) -> None:
        """Gyro yaw readings (rad in [0, 2 pi) from the ESP32), unwrapped across chunks."""
        if len(gyro) == 0:
            return
        yaw = np.asarray(gyro.yaw, dtype=np.float64)
        if self._gyro_last is not None:
            yaw = np.r_[self._gyro_last, yaw]
        un = np.unwrap(yaw)
        if self._gyro_last is not None:
            un = un[1:]
        self._gyro_last = float(un[-1])
        self._gyro_t.append(np.asarray(gyro.t, dtype=np.float64))
        self._gyro_yaw.append(un)
        if len(self._gyro_t) > 64:  # keep the look-up arrays short
            self._gyro_t = [np.concatenate(self._gyro_t)[-20000:]]
            self._gyro_yaw = [np.concatenate(self._gyro_yaw)[-20000:]]

    def gyro_yaw_at(self, t: float) -> Optional[float]:
        """The gyro's unwrapped yaw (rad since the start) at time t, None without a reading near t."""
        if not self._gyro_t:
            return None
        if len(self._gyro_t) > 1:
            self._gyro_t = [np.concatenate(self._gyro_t)]
            self._gyro_yaw = [np.concatenate(self._gyro_yaw)]
        gt, gy = self._gyro_t[0], self._gyro_yaw[0]
        if t < gt[0] - 0.05 or t > gt[-1] + 0.05:
            return None
        return float(np.interp(t, gt, gy))

    # ------------------------------------------------------------------ prediction
    def advance(self, t_from: float, t_to: float, predict: Callable[[float, float, float], None]) -> None:
        """Call ``predict(v, omega, dt)`` for the motion from t_from to t_to (s), piece by
        piece; beyond the last input the last known motion holds (encoders lag behind the
        LiDAR, and a command holds until the next)."""
        t = t_from
        while self.intervals and t < t_to:
            t0, t1, v, w = self.intervals[0]
            if t1 <= t:
                self.intervals.popleft()
                continue
            a, b = max(t0, t), min(t1, t_to)
            if b > a:
                self._step(predict, v, w, b - a)
            if t1 <= t_to:
                self.intervals.popleft()
            t = max(t, b)
        if t < t_to:
            if self.command is not None and not self.have_encoders:
                self._step(predict, self.command[1], self.command[2], t_to - t)
            elif self.have_encoders and self.held is not None:
                self._step(predict, self.held[0], self.held[1], t_to - t)

    def _step(self, predict, v: float, w: float, dt: float) -> None:
        predict(v, w, dt)
        self.held = (v, w) if self.have_encoders else None
