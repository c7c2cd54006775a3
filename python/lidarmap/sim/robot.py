"""The thesis's differential-drive robot (docs/theory.md 1-2): wheels, motors, noise and slip.

Commands set target wheel speeds: the thesis's discrete commands (0 stop, 1 forward,
2 backward, 3 turn left in place, 4 turn right in place; every wheel at
``command_rpm``) or a body speed (v, omega) through the inverse of eqs. 4-5. Each wheel
follows its target with a first-order motor lag; its speed carries a relative noise, and
its contact with the floor slips by a fraction. Integrated on a fixed time grid with the
discrete unicycle of eq. 6 at the mid-step heading, all in NumPy.

The ``realistic`` model (the default) gives each robot, drawn from its seed, the systematic
errors of a cheap differential drive (docs/odometry_errors.md; Borenstein & Feng 1996):
wheel radii that differ from the nominal one (``wheel_radius_error``), an effective track
wider than the drawn one on turns in place (``track_turn_error``: the tyres' contact
patches and the caster scrub), and slip that grows with each wheel's acceleration and with
the turn rate. The ``ideal`` model is the earlier near-perfect robot: nominal radii and
track, a constant slip the same on both wheels.

With the defaults (r = 35 mm, L = 135 mm, 120 RPM): forward speed
v = 120 x 2 pi / 60 x 0.035 = 0.4398 m/s (eqs. 11-12), and turning in place, wheels at
-v and +v, omega = 2 v / L = 6.516 rad/s = 373.3 deg/s (eq. 5). The thesis's
435.48 deg/s was the turn its program applied in a single 1 s step, not the robot's rate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from ..mapping.odometry import body_velocity, wheel_angular_speed, wheel_linear_speed, wheel_speeds_for
from ._params import check

__all__ = ["DISCRETE_COMMANDS", "DiffDrive", "MotionChunk", "ROBOT_MODELS", "RobotErrors", "RobotParams"]

#: The robot models: with per-robot systematic errors, or the earlier near-perfect robot.
ROBOT_MODELS = ("realistic", "ideal")

#: The thesis's commands: code -> (left, right) wheel direction.
DISCRETE_COMMANDS = {0: (0, 0), 1: (1, 1), 2: (-1, -1), 3: (-1, 1), 4: (1, -1)}


@dataclass(frozen=True)
class RobotParams:
    """The chassis and its drive.

    Attributes
    ----------
    wheel_radius : r, m (35 mm).
    track : L, distance between the left and right wheels, m (135 mm).
    command_rpm : wheel speed of the discrete commands, RPM (120).
    motor_time_constant : first-order response of a wheel to a new target, s (0 = instant).
    wheel_speed_noise : relative standard deviation of each wheel's speed about its target.
    noise_correlation_time : the noise is a fresh random value every this many seconds,
        linearly interpolated in between, s.
    slip : mean fraction of the wheel's surface speed lost at the floor (the encoders see
        the wheel, the robot moves with the floor).
    slip_noise : standard deviation of the slip fraction (same correlation time).
    body_radius : radius of the robot's footprint, m (for clearance checks).
    model : "realistic" (per-robot systematic errors below, single-channel encoders) or
        "ideal" (none of them: the earlier robot, for comparison).
    wheel_radius_error : each wheel's radius is r (1 + e), e uniform in +-this (realistic
        model); 0.005 lets the two wheels differ by up to 1 %.
    track_turn_error : on a turn in place the effective track is L (1 + b), b uniform in
        [this / 2, this] (realistic model; 0.1: 5-10 %), blended to L on straight motion by
        |w_r - w_l| / (|w_r| + |w_l|).
    slip_per_acceleration : extra slip fraction per m/s^2 of a wheel's surface acceleration.
    slip_per_turn_rate : extra slip fraction per rad/s of the body's commanded turn rate.
    """

    wheel_radius: float = 0.035
    track: float = 0.135
    command_rpm: float = 120.0
    motor_time_constant: float = 0.05
    wheel_speed_noise: float = 0.02
    noise_correlation_time: float = 0.2
    slip: float = 0.01
    slip_noise: float = 0.005
    body_radius: float = 0.1
    model: str = "realistic"
    wheel_radius_error: float = 0.005
    track_turn_error: float = 0.1
    slip_per_acceleration: float = 0.005
    slip_per_turn_rate: float = 0.004

    def __post_init__(self) -> None:
        if self.model not in ROBOT_MODELS:
            raise ValueError(f"RobotParams.model must be one of {list(ROBOT_MODELS)}, got {self.model!r}")
        check(self, "wheel_radius_error", "", low=0.0, high=0.1)
        check(self, "track_turn_error", "", low=0.0, high=0.5)
        check(self, "slip_per_acceleration", "s^2/m", low=0.0)
        check(self, "slip_per_turn_rate", "s/rad", low=0.0)
        check(self, "wheel_radius", "m", positive=True)
        check(self, "track", "m", positive=True)
        check(self, "command_rpm", "RPM", low=0.0)
        check(self, "motor_time_constant", "s", low=0.0)
        check(self, "wheel_speed_noise", "", low=0.0)
        check(self, "noise_correlation_time", "s", positive=True)
        check(self, "slip", "", low=0.0, high=1.0)
        check(self, "slip_noise", "", low=0.0)
        check(self, "body_radius", "m", low=0.0)

    @property
    def forward_speed(self) -> float:
        """Linear speed of the forward command, m/s (eqs. 11-12: 0.4398 by default)."""
        return float(wheel_linear_speed(wheel_angular_speed(self.command_rpm), self.wheel_radius))

    @property
    def turn_rate(self) -> float:
        """Turn rate in place of the left command, rad/s (eq. 5 with wheels at -v, +v:
        2 v / L = 6.516 by default)."""
        return 2.0 * self.forward_speed / self.track

    def command_wheel_speeds(self, code: int) -> np.ndarray:
        """Target wheel angular speeds (left, right) of a discrete command, rad/s."""
        w = float(wheel_angular_speed(self.command_rpm))
        return w * np.asarray(DISCRETE_COMMANDS[code], dtype=np.float64)

    def command_velocity(self, code: int) -> Tuple[float, float]:
        """Nominal (v m/s, omega rad/s) of a discrete command (eqs. 4-5, 12)."""
        wl, wr = self.command_wheel_speeds(code) * self.wheel_radius
        v, omega = body_velocity(wl, wr, self.track)
        return float(v), float(omega)

    def velocity_wheel_speeds(self, v: float, omega: float) -> np.ndarray:
        """Target wheel angular speeds (left, right) for a body speed, rad/s."""
        return np.array(wheel_speeds_for(v, omega, self.wheel_radius, self.track), dtype=np.float64)


@dataclass(frozen=True)
class RobotErrors:
    """One robot's systematic errors, drawn once from its seed.

    Attributes
    ----------
    wheel_radii : the true radii of the left and right wheel, m.
    turn_track : the effective track on a turn in place, m.
    """

    wheel_radii: Tuple[float, float]
    turn_track: float

    @classmethod
    def draw(cls, params: RobotParams, rng: np.random.Generator) -> "RobotErrors":
        """The errors of one robot built to ``params`` (none for the ideal model)."""
        if params.model == "ideal":
            return cls((params.wheel_radius, params.wheel_radius), params.track)
        e = rng.uniform(-1.0, 1.0, 2) * params.wheel_radius_error
        b = rng.uniform(0.5, 1.0) * params.track_turn_error
        return cls((params.wheel_radius * (1.0 + e[0]), params.wheel_radius * (1.0 + e[1])), params.track * (1.0 + b))


class _KnotNoise:
    """Unit-variance Gaussian values at times j x period (j = 0, 1, ...), linearly
    interpolated. Knots are drawn in order as time advances, so the values do not depend
    on how the time line is cut into steps."""

    def __init__(self, rng: np.random.Generator, period: float, channels: int):
        self._rng = rng
        self._period = period
        self._first = 0  # index of the knot in row 0
        self._knots = rng.standard_normal((2, channels))

    def at(self, t: np.ndarray) -> np.ndarray:
        """(len(t), channels) values at times t (s, increasing, not before earlier calls)."""
        u = t / self._period
        j = np.floor(u).astype(np.int64)
        need = int(j[-1]) + 2 - self._first - len(self._knots)
        if need > 0:
            self._knots = np.concatenate([self._knots, self._rng.standard_normal((need, self._knots.shape[1]))])
        drop = int(j[0]) - self._first
        if drop > 0:  # forget knots that no later time can use
            self._knots = self._knots[drop:]
            self._first += drop
        k = j - self._first
        w = (u - j)[:, None]
        return self._knots[k] * (1.0 - w) + self._knots[k + 1] * w


@dataclass(frozen=True)
class MotionChunk:
    """The motion over grid steps k0..k1 of the physics clock.

    ``t`` and the poses and wheel angles are at the k1 - k0 + 1 grid times (both ends);
    ``v`` and ``omega`` are the body speeds over each of the k1 - k0 steps.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray  # continuous (not wrapped)
    wheels: np.ndarray  # (n + 1, 2): rotation of the left and right wheel since the start, rad
    travel: np.ndarray  # (n + 1, 2): unsigned rotation of each wheel since the start, rad
    direction: np.ndarray  # (2,): the commanded direction of each wheel (+-1; the last one when stopped)
    v: np.ndarray
    omega: np.ndarray
    dt: float
    k0: int

    def step_of(self, t: np.ndarray) -> np.ndarray:
        """Index of the step holding each time t (t0 <= t < t1). Computed from the absolute
        time, so a time falls in the same step however the run is cut into chunks."""
        k = np.floor(t / self.dt + 1e-9).astype(np.int64) - self.k0
        return np.clip(k, 0, len(self.v) - 1)

    def interp(self, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose (x, y, continuous theta) at times t, linear between grid times."""
        return np.interp(t, self.t, self.x), np.interp(t, self.t, self.y), np.interp(t, self.t, self.theta)


class DiffDrive:
    """The robot's motion on a fixed grid of ``rate`` steps per second.

    ``wheel_noise`` draws the speed noise and slip of both wheels; ``errors`` are the
    robot's systematic errors (:meth:`RobotErrors.draw`; none if None).
    """

    def __init__(
        self,
        params: RobotParams,
        pose: np.ndarray,
        rate: float,
        wheel_noise: np.random.Generator,
        errors: "RobotErrors | None" = None,
    ):
        self.params = params
        self.errors = (
            errors if errors is not None else RobotErrors.draw(dataclasses.replace(params, model="ideal"), wheel_noise)
        )
        self.travel = np.zeros(2)
        self.direction = np.ones(2)  # the UNO starts counting forwards
        self.rate = float(rate)
        self.k = 0  # grid step: time k / rate
        self.x, self.y, self.theta = (float(v) for v in pose)
        self.wheels = np.zeros(2)
        self._target = np.zeros(2)
        self._from = np.zeros(2)  # wheel speeds when the target last changed
        self._k_from = 0
        self._noise = _KnotNoise(wheel_noise, params.noise_correlation_time, 4)

    @property
    def time(self) -> float:
        return self.k / self.rate

    def _lagged(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 2) wheel speeds following the target with the motor's time constant."""
        tau = self.params.motor_time_constant
        if tau == 0:
            return np.broadcast_to(self._target, (len(t), 2))
        decay = np.exp(-(t - self._k_from / self.rate) / tau)[:, None]
        return self._target + (self._from - self._target) * decay

    def set_target(self, wheel_speeds: np.ndarray) -> None:
        """New target wheel angular speeds (left, right), rad/s, from the current time on."""
        self._from = self._lagged(np.array([self.time]))[0].copy()
        self._k_from = self.k
        self._target = np.asarray(wheel_speeds, dtype=np.float64).copy()
        moving = self._target != 0
        self.direction = np.where(moving, np.sign(self._target), self.direction)

    def _slip(self, lagged: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """(n, 2) slip fractions: the mean and its noise, and, in the realistic model, more
        with each wheel's surface acceleration and with the body's turn rate."""
        p = self.params
        slip = p.slip + p.slip_noise * noise
        if p.model == "realistic":
            r = np.asarray(self.errors.wheel_radii)
            tau = max(p.motor_time_constant, 1e-3)
            accel = np.abs(self._target - lagged) / tau * r  # first-order lag: d(w)/dt = (target - w) / tau
            turn = np.abs(lagged[:, 1] - lagged[:, 0]) * p.wheel_radius / p.track
            slip = slip + p.slip_per_acceleration * accel + p.slip_per_turn_rate * turn[:, None]
        return np.clip(slip, -0.5, 0.9)

    def _track(self, ground: np.ndarray) -> np.ndarray:
        """(n,) effective track: the turn-in-place track blended to L by how much the
        wheels turn against each other."""
        p = self.params
        den = np.abs(ground[:, 0]) + np.abs(ground[:, 1])
        blend = np.divide(np.abs(ground[:, 1] - ground[:, 0]), den, out=np.zeros(len(den)), where=den > 0)
        return p.track + (self.errors.turn_track - p.track) * blend

    def advance(self, k_end: int) -> MotionChunk:
        """Integrate up to grid step k_end (> k) and return the motion."""
        p = self.params
        dt = 1.0 / self.rate
        steps = np.arange(self.k, k_end + 1, dtype=np.float64)
        t = steps / self.rate
        mid = (steps[:-1] + 0.5) / self.rate
        noise = self._noise.at(mid)
        lagged = self._lagged(mid)
        wheel_rate = lagged * (1.0 + p.wheel_speed_noise * noise[:, :2])
        ground = wheel_rate * np.asarray(self.errors.wheel_radii) * (1.0 - self._slip(lagged, noise[:, 2:]))
        v = 0.5 * (ground[:, 0] + ground[:, 1])  # eqs. 4-5 with the effective track
        omega = (ground[:, 1] - ground[:, 0]) / self._track(ground)
        # Eq. 6 with the heading at mid-step; running sums that start from the carried state.
        theta = np.cumsum(np.concatenate(([self.theta], omega * dt)))
        heading = theta[:-1] + 0.5 * omega * dt
        x = np.cumsum(np.concatenate(([self.x], v * dt * np.cos(heading))))
        y = np.cumsum(np.concatenate(([self.y], v * dt * np.sin(heading))))
        wheels = np.cumsum(np.vstack([self.wheels, wheel_rate * dt]), axis=0)
        travel = np.cumsum(np.vstack([self.travel, np.abs(wheel_rate) * dt]), axis=0)
        self.k = int(k_end)
        self.x, self.y, self.theta = float(x[-1]), float(y[-1]), float(theta[-1])
        self.wheels = wheels[-1].copy()
        self.travel = travel[-1].copy()
        return MotionChunk(t, x, y, theta, wheels, travel, self.direction.copy(), v, omega, dt, int(steps[0]))

    @property
    def pose(self) -> np.ndarray:
        """True pose (x m, y m, theta rad wrapped to (-pi, pi])."""
        th = math.remainder(self.theta, 2.0 * math.pi)
        return np.array([self.x, self.y, math.pi if th == -math.pi else th])
