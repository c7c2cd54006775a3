"""The virtual robot: a world, the robot and its sensors, stepped in time.

The simulator is driven the way the real robot is: a command takes effect at the current
time and holds until the next one; :meth:`Simulator.advance` moves the clock on and
returns every sample the sensors produced meanwhile. A plan (:mod:`lidarmap.sim.plans`)
is only a sequence of such calls, and a live server can make them as commands arrive.

Every sensor sample has a fixed slot on its own clock (sample n of a sensor at rate f at
t = n / f) and every random quantity has its own generator, spawned from the seed, drawn
in time order. So a run is a function of the seed and of the commands with their times
alone: cutting it into more or fewer ``advance`` calls gives the same stream, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional

import numpy as np

from ..core._validate import as_pose
from ..core.se2 import wrap_angle
from ..io.recording import (
    VELOCITY_COMMAND,
    Commands,
    EncoderTicks,
    GroundTruth,
    GyroReadings,
    LidarSamples,
    Recording,
)
from ._params import check, params_from_dict
from .robot import DISCRETE_COMMANDS, DiffDrive, MotionChunk, RobotErrors, RobotParams
from .sensors import EncoderParams, GyroParams, LidarParams, Lm393Encoders, Mpu6050Gyro, X4Lidar
from .world import World

__all__ = ["SimParams", "Simulator"]


@dataclass(frozen=True)
class SimParams:
    """Everything that configures a simulated run besides the world, the start and the seed.

    Attributes
    ----------
    robot, lidar, gyro, encoders : the models' parameters (datasheet defaults).
    physics_rate : steps per second of the motion integration, Hz.
    truth_rate : rows per second of the ground-truth stream, Hz.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    lidar: LidarParams = field(default_factory=LidarParams)
    gyro: GyroParams = field(default_factory=GyroParams)
    encoders: EncoderParams = field(default_factory=EncoderParams)
    physics_rate: float = 1000.0
    truth_rate: float = 100.0

    def __post_init__(self) -> None:
        for name, cls in (
            ("robot", RobotParams),
            ("lidar", LidarParams),
            ("gyro", GyroParams),
            ("encoders", EncoderParams),
        ):
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"SimParams.{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        check(self, "physics_rate", "Hz", positive=True)
        check(self, "truth_rate", "Hz", positive=True)

    def to_dict(self) -> Dict[str, Any]:
        """Plain nested dict (JSON- and YAML-compatible), as :meth:`from_dict` reads it."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Optional[Mapping[str, Any]], where: str = "parameters") -> "SimParams":
        """Defaults overridden by a nested mapping such as ``{"lidar": {"range_limit": 1.0}}``."""
        return cls().updated(data, where)

    def updated(self, data: Optional[Mapping[str, Any]], where: str = "parameters") -> "SimParams":
        """A copy with some values replaced by a nested mapping (as :meth:`from_dict`)."""
        data = dict(data or {})
        models = {"robot": RobotParams, "lidar": LidarParams, "gyro": GyroParams, "encoders": EncoderParams}
        unknown = set(data) - set(models) - {"physics_rate", "truth_rate"}
        if unknown:
            raise ValueError(
                f"{where}: unknown keys {sorted(unknown)}; known: {sorted(models) + ['physics_rate', 'truth_rate']}"
            )
        kw: Dict[str, Any] = {}
        for name, model in models.items():
            if name in data:
                merged = {**dataclasses.asdict(getattr(self, name)), **dict(data[name] or {})}
                kw[name] = params_from_dict(model, merged, f"{where}: {name}")
        for name in ("physics_rate", "truth_rate"):
            if name in data:
                kw[name] = data[name]
        return dataclasses.replace(self, **kw)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _count_before(k: int, physics_rate: float, rate: float) -> int:
    """How many samples of a sensor at ``rate`` fall before grid step k (t_n = n / rate < k / physics_rate)."""
    return max(0, math.ceil(k * rate / physics_rate - 1e-9))


class Simulator:
    """The virtual robot in a world.

    Parameters
    ----------
    world : what the LiDAR sees.
    start : the robot's start pose in the world (x m, y m, theta rad).
    params : sensor, robot and clock parameters (:class:`SimParams`; defaults if None).
    seed : the seed of every random draw (an int >= 0).

    A simulator is not thread-safe: drive it from one thread (a server's loop).

    Examples
    --------
    >>> from lidarmap.sim import Simulator, load_world
    >>> sim = Simulator(load_world("thesis-a"), seed=1)
    >>> sim.command(1)                 # forward, from t = 0
    >>> part = sim.advance(0.5)        # every sample of [0, 0.5 s)
    >>> len(part.lidar)                # 5000 samples/s
    2500
    """

    def __init__(self, world: World, start=(0.0, 0.0, 0.0), params: Optional[SimParams] = None, *, seed: int = 0):
        if not isinstance(world, World):
            raise TypeError(f"world must be a World, got {type(world).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        self.world = world
        self.params = SimParams() if params is None else params
        if not isinstance(self.params, SimParams):
            raise TypeError(f"params must be a SimParams, got {type(self.params).__name__}")
        self.start = as_pose(start, "start").copy()
        self.seed = int(seed)
        p = self.params
        # Child i of a SeedSequence does not depend on how many are spawned: the seventh
        # (the robot's systematic errors) leaves the streams of the first six as they were.
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(7)]
        self.robot_errors = RobotErrors.draw(p.robot, rngs[6])
        self._drive = DiffDrive(p.robot, self.start, p.physics_rate, rngs[0], self.robot_errors)
        self._lidar = X4Lidar(p.lidar, rngs[1], rngs[2])
        self._gyro = Mpu6050Gyro(p.gyro, rngs[3], rngs[4])
        self._encoders = Lm393Encoders(p.encoders, rngs[5])
        self._goal = 0.0  # the time asked for so far (the grid may lag it by less than a step)
        self._counts = {"lidar": 0, "gyro": 0, "encoders": 0, "truth": 0}
        self._pending: List[tuple] = []  # commands given since the last advance
        self._last_command = (0, 0.0, 0.0)

    # -- state -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Current time on the robot's clock, s (a whole number of physics steps)."""
        return self._drive.time

    @property
    def pose(self) -> np.ndarray:
        """True pose now (x m, y m, theta rad in (-pi, pi])."""
        return self._drive.pose

    @property
    def sensor_pose(self) -> np.ndarray:
        """True pose of the LiDAR now (the robot's pose composed with the mount)."""
        x, y, th = self.pose
        mx, my, mt = self.params.lidar.mount
        c, s = math.cos(th), math.sin(th)
        return np.array([x + c * mx - s * my, y + s * mx + c * my, math.remainder(th + mt, 2 * math.pi)])

    @property
    def last_command(self) -> tuple:
        """(code, v m/s, omega rad/s) of the command in force (code -1 for a velocity command)."""
        return self._last_command

    # -- commands ----------------------------------------------------------------------
    def command(self, code: int) -> None:
        """Apply a thesis command from now on: 0 stop, 1 forward, 2 backward, 3 left, 4 right."""
        if isinstance(code, bool) or not isinstance(code, (int, np.integer)) or int(code) not in DISCRETE_COMMANDS:
            raise ValueError(
                f"code must be one of 0 (stop), 1 (forward), 2 (backward), 3 (left), 4 (right); got {code!r}"
            )
        code = int(code)
        self._drive.set_target(self.params.robot.command_wheel_speeds(code))
        self._record(code, *self.params.robot.command_velocity(code))

    def drive(self, v: float, omega: float) -> None:
        """Drive at linear speed ``v`` (m/s) and turn rate ``omega`` (rad/s, counter-clockwise) from now on."""
        for name, value in (("v", v), ("omega", omega)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.floating, np.integer))
                or not math.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self._drive.set_target(self.params.robot.velocity_wheel_speeds(float(v), float(omega)))
        self._record(VELOCITY_COMMAND, float(v), float(omega))

    def _record(self, code: int, v: float, omega: float) -> None:
        self._last_command = (code, v, omega)
        self._pending.append((self.time, code, v, omega))

    # -- time --------------------------------------------------------------------------
    def advance(self, duration: float) -> Recording:
        """Move the clock on by ``duration`` seconds and return what the sensors produced.

        The clock moves in whole physics steps; a remainder is carried to the next call,
        so many short calls add up to the same time as one long one. The result holds the
        samples with times in [time before, time after) and the commands given since the
        previous call; its ``meta`` is empty (see :meth:`meta`).
        """
        if (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float, np.floating))
            or not math.isfinite(duration)
            or duration < 0
        ):
            raise ValueError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
        p = self.params
        self._goal += float(duration)
        k0 = self._drive.k
        k1 = max(k0, int(math.floor(self._goal * p.physics_rate + 1e-9)))
        commands = self._take_commands()
        if k1 == k0:
            return Recording(commands=commands)
        motion = self._drive.advance(k1)
        return Recording(
            lidar=self._sample_lidar(motion, k1),
            gyro=self._sample_gyro(motion, k1),
            encoders=self._sample_encoders(motion, k1),
            commands=commands,
            truth=self._sample_truth(motion, k1),
        )

    def run(self, plan, *, progress: bool = False) -> Recording:
        """Execute a plan (see :mod:`lidarmap.sim.plans`) from the current state and return
        the whole recording, with :meth:`meta` as its ``meta``. ``progress`` shows a tqdm bar."""
        parts = plan.execute(self)
        if progress:
            from tqdm import tqdm

            parts = tqdm(parts, desc="simulating", unit="step")
        return Recording.concatenate(list(parts), meta=self.meta())

    def meta(self) -> Dict[str, Any]:
        """Metadata of the run for a log header: source, seed, start, parameters, world and
        the gyro's turn-on bias and calibration (JSON-compatible, SI units)."""
        return {
            "source": "lidarmap.sim",
            "seed": self.seed,
            "start": self.start.tolist(),
            "params": self.params.to_dict(),
            "gyro_calibration": {"turn_on_bias": self._gyro.turn_on_bias, "bias_estimate": self._gyro.bias_estimate},
            "robot_errors": {
                "wheel_radii": list(self.robot_errors.wheel_radii),
                "turn_track": self.robot_errors.turn_track,
            },
            "world": self.world.to_dict(),
        }

    # -- sensors -----------------------------------------------------------------------
    def _range(self, name: str, k1: int, rate: float) -> tuple:
        first = self._counts[name]
        stop = _count_before(k1, self.params.physics_rate, rate)
        self._counts[name] = stop
        return first, stop

    def _take_commands(self) -> Commands:
        rows, self._pending = self._pending, []
        if not rows:
            return Commands.empty()
        t, code, v, omega = (np.array(c) for c in zip(*rows))
        return Commands(t=t, code=code, v=v, omega=omega)

    def _sample_lidar(self, motion: MotionChunk, k1: int) -> LidarSamples:
        lp = self.params.lidar
        first, stop = self._range("lidar", k1, lp.sample_rate)
        t = self._lidar.sample_times(first, stop)
        bearing = self._lidar.bearings(t)
        x, y, th = motion.interp(t)
        mx, my, mt = lp.mount
        c, s = np.cos(th), np.sin(th)
        origins = np.column_stack([x + c * mx - s * my, y + s * mx + c * my])
        beam = th + mt + bearing
        true_range, seg = self.world.cast(origins, beam, lp.max_range)
        cos_inc = np.zeros(len(t))
        hit = seg >= 0
        if hit.any():
            e = self.world.segments[seg[hit]]
            ex, ey = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]
            # |cos| of the angle between the beam and the surface normal: |beam x side| / |side|.
            cos_inc[hit] = np.abs(np.cos(beam[hit]) * ey - np.sin(beam[hit]) * ex) / np.hypot(ex, ey)
        r, quality = self._lidar.measure(true_range, cos_inc)
        return LidarSamples(t=t, angle=bearing, range=r, quality=quality)

    def _sample_gyro(self, motion: MotionChunk, k1: int) -> GyroReadings:
        first, stop = self._range("gyro", k1, self.params.gyro.sample_rate)
        t = np.arange(first, stop, dtype=np.float64) / self.params.gyro.sample_rate
        rate, yaw, _ = self._gyro.read(motion.omega[motion.step_of(t)])
        return GyroReadings(t=t, rate=rate, yaw=yaw)

    def _sample_encoders(self, motion: MotionChunk, k1: int) -> EncoderTicks:
        first, stop = self._range("encoders", k1, self.params.encoders.sample_rate)
        t = np.arange(first, stop, dtype=np.float64) / self.params.encoders.sample_rate
        if self.params.robot.model == "ideal":  # encoders that know the direction
            wheels = np.column_stack([np.interp(t, motion.t, motion.wheels[:, i]) for i in (0, 1)])
            ticks = self._encoders.ticks(wheels)
        else:  # single channel, signed by the commanded direction (the UNO's rule)
            counts = self._encoders.single_channel(motion.travel, motion.direction)
            ticks = counts[np.clip(np.round((t - motion.t[0]) / motion.dt).astype(np.int64), 0, len(counts) - 1)]
        return EncoderTicks(t=t, left=ticks[:, 0], right=ticks[:, 1])

    def _sample_truth(self, motion: MotionChunk, k1: int) -> GroundTruth:
        first, stop = self._range("truth", k1, self.params.truth_rate)
        t = np.arange(first, stop, dtype=np.float64) / self.params.truth_rate
        x, y, th = motion.interp(t)
        step = motion.step_of(t)
        return GroundTruth(
            t=t,
            x=x,
            y=y,
            theta=wrap_angle(th),
            v=motion.v[step],
            omega=motion.omega[step],
            wheel_left=np.interp(t, motion.t, motion.wheels[:, 0]),
            wheel_right=np.interp(t, motion.t, motion.wheels[:, 1]),
        )
