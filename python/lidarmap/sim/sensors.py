"""Sensor models of the thesis's robot, from their datasheets (SI units throughout).

- :class:`X4Lidar` -- YDLiDAR X4 PRO: 5000 samples/s on a head turning at 6-12 Hz, each
  sample with its own time; range 0.12-10 m; noise 2 cm at <= 1 m and 3.5 % beyond
  (docs/theory.md 1, thesis Annex A); dropouts reported as zero distance; 0.25 mm resolution
  (the X4 reports distances in quarter millimetres).
- :class:`Mpu6050Gyro` -- MPU6050 gyro Z: 65.5 LSB per deg/s (the +-500 deg/s range),
  white noise 0.005 deg/s/sqrt(Hz), turn-on bias, bias random walk; the ESP32's start-up
  calibration (mean of 5000 samples at rest, 1 ms apart) and its yaw integration wrapped
  to [0, 360) degrees.
- :class:`Lm393Encoders` -- LM393 slot encoders: whole pulses of a slotted disc. A single
  channel sees no direction: the UNO signs each pulse by the direction it commands the wheel
  (the last one while stopped), so a wheel that still turns the old way after a reversal, or
  is pushed, counts the wrong way.

Each model takes its parameters as a small dataclass whose defaults are the datasheet
values, and works on whole arrays of samples (no per-sample Python loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .. import _core
from ._params import check

__all__ = ["EncoderParams", "GyroParams", "LidarParams", "Lm393Encoders", "Mpu6050Gyro", "X4Lidar"]

_TWO_PI = 2.0 * np.pi
_INT16 = (-32768, 32767)


def wrap_2pi(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [0, 2 pi). np.mod alone returns 2 pi for tiny negative inputs."""
    r = np.mod(a, _TWO_PI)
    return np.where(r >= _TWO_PI, 0.0, r)


# ------------------------------------------------------------------------------ LiDAR
@dataclass(frozen=True)
class LidarParams:
    """YDLiDAR X4 PRO (datasheet in the thesis's Annex A).

    Attributes
    ----------
    sample_rate : ranging frequency, samples/s (5000).
    scan_rate : head rotation, revolutions/s; the X4 PRO does 6-12 Hz, the thesis ran it
        at about 8 Hz (PWM duty 167/255).
    min_range, max_range : m (0.12, 10); a target outside reads 0.
    range_limit : optional software limit, m: readings above it are reported as 0, as the
        thesis's ESP32 did with 1 m. None for no limit.
    sigma_near : range noise standard deviation up to ``near_limit``, m ("2 cm typical at
        <= 1 m", taken as one standard deviation).
    near_limit : m (1).
    sigma_relative : range noise standard deviation beyond ``near_limit`` as a fraction of
        the range ("3.5 % at 1-6 m", used up to ``max_range``).
    dropout : probability that a sample with a target in range reads 0 anyway.
    resolution : range quantum, m (0.25 mm: the X4 reports quarter millimetres).
    mount : pose of the sensor on the robot (x m, y m, theta rad).
    clockwise : head turning clockwise seen from above (bearings decreasing with time);
        default False: bearings increase with time, counter-clockwise.
    start_angle : bearing of the sample taken at t = 0, rad.
    """

    sample_rate: float = 5000.0
    scan_rate: float = 8.0
    min_range: float = 0.12
    max_range: float = 10.0
    range_limit: Optional[float] = None
    sigma_near: float = 0.02
    near_limit: float = 1.0
    sigma_relative: float = 0.035
    dropout: float = 0.01
    resolution: float = 0.00025
    mount: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    clockwise: bool = False
    start_angle: float = 0.0

    def __post_init__(self) -> None:
        check(self, "sample_rate", "Hz", positive=True)
        check(self, "scan_rate", "Hz", low=6.0, high=12.0, note="the X4 PRO turns at 6-12 Hz")
        check(self, "min_range", "m", low=0.0)
        check(self, "max_range", "m", low=self.min_range, strict=True)
        if self.range_limit is not None:
            check(self, "range_limit", "m", positive=True)
        check(self, "sigma_near", "m", low=0.0)
        check(self, "near_limit", "m", low=0.0)
        check(self, "sigma_relative", "", low=0.0)
        check(self, "dropout", "", low=0.0, high=1.0)
        check(self, "resolution", "m", low=0.0)
        check(self, "start_angle", "rad")
        if not isinstance(self.clockwise, bool):
            raise TypeError(f"LidarParams.clockwise must be True or False, got {self.clockwise!r}")
        mount = np.asarray(self.mount, dtype=np.float64)
        if mount.shape != (3,) or not np.isfinite(mount).all():
            raise ValueError(f"mount must be a pose (x m, y m, theta rad), got {self.mount!r}")
        object.__setattr__(self, "mount", tuple(float(v) for v in mount))

    @property
    def samples_per_revolution(self) -> float:
        """sample_rate / scan_rate (625 at 8 Hz)."""
        return self.sample_rate / self.scan_rate

    @property
    def angular_resolution(self) -> float:
        """Bearing step between samples, rad (0.576 deg at 8 Hz)."""
        return _TWO_PI * self.scan_rate / self.sample_rate


class X4Lidar:
    """The X4 PRO's timing and measurement model.

    ``range_noise`` and ``dropout`` are two generators so that the stream does not depend
    on how the run is cut into steps.
    """

    def __init__(self, params: LidarParams, range_noise: np.random.Generator, dropout: np.random.Generator):
        self.params = params
        self._noise = range_noise
        self._dropout = dropout

    def sample_times(self, first: int, stop: int) -> np.ndarray:
        """Times (s) of the samples numbered first..stop-1 (sample n at n / sample_rate)."""
        return np.arange(first, stop, dtype=np.float64) / self.params.sample_rate

    def bearings(self, t: np.ndarray) -> np.ndarray:
        """Bearing of the head at times t, rad in [0, 2 pi), in the sensor frame."""
        p = self.params
        turn = _TWO_PI * p.scan_rate * t
        return wrap_2pi(p.start_angle + (-turn if p.clockwise else turn))

    def range_sigma(self, r: np.ndarray) -> np.ndarray:
        """Standard deviation of the range noise at true range r, m."""
        p = self.params
        return np.where(r <= p.near_limit, p.sigma_near, p.sigma_relative * r)

    def measure(self, true_range: np.ndarray, cos_incidence: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Readings for true ranges (m, inf where nothing is hit) and the cosine of the
        angle between each beam and the surface normal.

        Returns (range m, quality 0-255): a reading is 0 when the target is outside
        [min_range, max_range], beyond ``range_limit``, or drops out. Quality is the
        cosine of incidence scaled to 1-255 (0 for a zero reading).
        """
        p = self.params
        n = true_range.shape[0]
        gauss = self._noise.standard_normal(n)
        drop = self._dropout.random(n) < p.dropout
        with np.errstate(invalid="ignore"):
            seen = np.isfinite(true_range) & (true_range >= p.min_range) & (true_range <= p.max_range) & ~drop
        r = np.where(seen, true_range, 0.0)
        r = r + self.range_sigma(r) * gauss
        if p.resolution > 0:
            r = np.round(r / p.resolution) * p.resolution
        ok = seen & (r > 0)
        if p.range_limit is not None:
            ok &= r <= p.range_limit
        r = np.where(ok, r, 0.0)
        quality = np.where(ok, np.clip(np.round(255.0 * np.abs(cos_incidence)), 1, 255), 0).astype(np.uint8)
        return r, quality


# ------------------------------------------------------------------------------- gyro
@dataclass(frozen=True)
class GyroParams:
    """MPU6050 gyro Z and the ESP32's use of it.

    Attributes
    ----------
    sample_rate : readings per second, Hz (1000: the 1 ms of the thesis's calibration loop).
    sensitivity : LSB per rad/s; default 65.5 LSB per deg/s (the +-500 deg/s range). The
        int16 output saturates at +-32767 LSB (+-500.3 deg/s).
    noise_density : rate noise spectral density, rad/s/sqrt(Hz) (0.005 deg/s/sqrt(Hz)).
    bandwidth : noise bandwidth, Hz; None = the Nyquist frequency sample_rate / 2. The
        white noise of one reading has standard deviation noise_density x sqrt(bandwidth)
        (as the datasheet's "total RMS noise 0.05 deg/s at 100 Hz").
    turn_on_bias_std : standard deviation of the zero-rate offset at power-on, rad/s
        (datasheet: +-20 deg/s tolerance, taken as 3 standard deviations).
    bias_random_walk : bias drift, rad/s/sqrt(s) (0.001 deg/s/sqrt(s); not in the
        datasheet, a typical consumer-MEMS value: set it from your part's Allan variance).
    calibration_samples, calibration_interval : the ESP32's start-up calibration: the mean
        of this many readings taken this many seconds apart (5000, 1 ms) at rest.
    """

    sample_rate: float = 1000.0
    sensitivity: float = 65.5 * 180.0 / math.pi
    noise_density: float = math.radians(0.005)
    bandwidth: Optional[float] = None
    turn_on_bias_std: float = math.radians(20.0 / 3.0)
    bias_random_walk: float = math.radians(0.001)
    calibration_samples: int = 5000
    calibration_interval: float = 1e-3

    def __post_init__(self) -> None:
        check(self, "sample_rate", "Hz", positive=True)
        check(self, "sensitivity", "LSB per rad/s", positive=True)
        check(self, "noise_density", "rad/s/sqrt(Hz)", low=0.0)
        if self.bandwidth is not None:
            check(self, "bandwidth", "Hz", positive=True)
        check(self, "turn_on_bias_std", "rad/s", low=0.0)
        check(self, "bias_random_walk", "rad/s/sqrt(s)", low=0.0)
        check(
            self,
            "calibration_samples",
            "",
            low=1,
            high=65535,
            integer=True,
            note="the ESP32 counts its calibration readings in 16 bits",
        )
        check(self, "calibration_interval", "s", positive=True)

    @property
    def white_noise_std(self) -> float:
        """Standard deviation of one reading's white noise, rad/s."""
        bw = self.sample_rate / 2.0 if self.bandwidth is None else self.bandwidth
        return self.noise_density * math.sqrt(bw)

    @property
    def full_scale(self) -> float:
        """Largest rate the int16 output can hold, rad/s."""
        return _INT16[1] / self.sensitivity


class Mpu6050Gyro:
    """The gyro Z output and the ESP32's calibration and yaw integration.

    At construction the turn-on bias is drawn and the start-up calibration is run over
    the ``calibration_samples`` readings before t = 0, the robot at rest; the bias then
    keeps walking. ``bias`` and ``noise`` are separate generators so that the stream does
    not depend on how the run is cut into steps.
    """

    def __init__(self, params: GyroParams, bias: np.random.Generator, noise: np.random.Generator):
        self.params = params
        self._bias_rng = bias
        self._noise_rng = noise
        #: The zero-rate offset at power-on, rad/s.
        self.turn_on_bias = float(bias.normal(0.0, params.turn_on_bias_std))
        self._bias = self.turn_on_bias
        cal_bias = self._walk(params.calibration_samples, params.calibration_interval)
        raw = self.raw(cal_bias + params.white_noise_std * noise.standard_normal(params.calibration_samples))
        #: The raw int16 readings of the start-up calibration, for a firmware to calibrate on.
        self.calibration_raw = raw
        #: The ESP32's bias estimate, rad/s: its firmware's own calibration (the mean of the
        #: readings, lidarmap_fw::GyroCalibrator) in this model's sensitivity.
        self.bias_estimate = float(
            _core.gyro_calibration_bias_dps(raw) * _core.MPU6050_LSB_PER_DPS / params.sensitivity
        )
        self._yaw = 0.0

    def _walk(self, n: int, dt: float) -> np.ndarray:
        """The next n values of the bias random walk, dt seconds apart, rad/s."""
        steps = self.params.bias_random_walk * math.sqrt(dt) * self._bias_rng.standard_normal(n)
        path = np.cumsum(np.concatenate(([self._bias], steps)))[1:]
        if n:
            self._bias = float(path[-1])
        return path

    def raw(self, rate: np.ndarray) -> np.ndarray:
        """The int16 register value for a sensed rate (rad/s): quantised and saturated."""
        return np.clip(np.round(rate * self.params.sensitivity), *_INT16).astype(np.int16)

    def read(self, true_rate: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Readings for the true yaw rates (rad/s) at consecutive sample times.

        Returns (rate, yaw, bias): the calibrated rate raw / sensitivity - bias_estimate
        (rad/s), the ESP32's yaw integrated from it over 1 / sample_rate per reading and
        wrapped to [0, 2 pi) (rad), and the true bias at each reading (rad/s).
        """
        p = self.params
        n = true_rate.shape[0]
        dt = 1.0 / p.sample_rate
        bias = self._walk(n, dt)
        raw = self.raw(true_rate + bias + p.white_noise_std * self._noise_rng.standard_normal(n))
        rate = raw / p.sensitivity - self.bias_estimate
        acc = np.cumsum(np.concatenate(([self._yaw], rate * dt)))[1:]
        if n:
            self._yaw = float(acc[-1])
        return rate, wrap_2pi(acc), bias


# --------------------------------------------------------------------------- encoders
@dataclass(frozen=True)
class EncoderParams:
    """LM393 slot encoders on both wheels.

    Attributes
    ----------
    slots : pulses per wheel turn (slots in the disc; 20 by default).
    sample_rate : how often the cumulative counts are read out, Hz.
    """

    slots: int = 20
    sample_rate: float = 50.0

    def __post_init__(self) -> None:
        check(self, "slots", "", low=1, integer=True)
        check(self, "sample_rate", "Hz", positive=True)


class Lm393Encoders:
    """Whole pulses of the two slotted discs. The disc's position within a slot at t = 0
    is random (drawn from ``rng``), so the first pulse comes after less than a slot."""

    def __init__(self, params: EncoderParams, rng: np.random.Generator):
        self.params = params
        self._phase = rng.random(2)
        self._signed = np.zeros(2, dtype=np.int64)  # single channel: the counts so far

    def ticks(self, wheel_angles: np.ndarray) -> np.ndarray:
        """Cumulative signed pulses ((N, 2) int64) for wheel rotations since the start
        ((N, 2), rad; columns left, right): encoders that know the direction."""
        return np.floor(wheel_angles * (self.params.slots / _TWO_PI) + self._phase).astype(np.int64)

    def single_channel(self, travel: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Cumulative pulses ((N, 2) int64) as the UNO counts them: the pulses of the unsigned
        wheel rotation ``travel`` ((N, 2) rad since the start, at consecutive times whose
        first row is the last row of the previous call) each signed by the commanded
        ``direction`` (2,) in force. Row 0 is the count carried from the previous call."""
        pulses = np.floor(travel * (self.params.slots / _TWO_PI) + self._phase).astype(np.int64)
        steps = np.diff(pulses, axis=0) * np.asarray(direction, dtype=np.int64)
        out = np.vstack([self._signed, self._signed + np.cumsum(steps, axis=0)])
        self._signed = out[-1].copy()
        return out
