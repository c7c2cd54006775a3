"""A recording: the time-stamped streams of one run, as NumPy arrays.

The virtual robot produces a :class:`Recording`, a log file reads back into one
(:func:`lidarmap.log.read_log`), and the mapper consumes one. Each stream is a small
dataclass of equal-length 1-D arrays whose columns, dtypes and units are declared once in
``COLUMNS`` (the log format writes that declaration into its header). Times are seconds
on the robot's clock, from the start of the run.

Streams
-------
lidar     :class:`LidarSamples`  t, angle, range, quality (one row per LiDAR sample)
gyro      :class:`GyroReadings`  t, rate, yaw (one row per gyro reading)
encoders  :class:`EncoderTicks`  t, left, right (cumulative wheel encoder pulses)
commands  :class:`Commands`      t, code, v, omega (motion commands as they were given)
truth     :class:`GroundTruth`   t, x, y, theta, v, omega, wheel_left, wheel_right
received  :class:`Received`      t, lidar, gyro, encoders, commands (the chunks a live link
                                 delivered: when, and how many rows of each stream)

A live run is fed to the mapper chunk by chunk as the link delivers it; a recording of it
keeps those chunks in ``received``, and :meth:`Recording.chunks` gives them back, so that
a replay feeds the mapper exactly what the live run fed it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Dict, Iterable, List, NamedTuple, Tuple, Type, TypeVar

import numpy as np

__all__ = [
    "Column",
    "Commands",
    "EncoderTicks",
    "GroundTruth",
    "GyroReadings",
    "LidarSamples",
    "Received",
    "Recording",
    "STREAMS",
    "VELOCITY_COMMAND",
]

#: ``Commands.code`` of a (v, omega) command; 0-4 are the thesis's discrete commands.
VELOCITY_COMMAND = -1


class Column(NamedTuple):
    """One column of a stream: its name, NumPy dtype string (little-endian), unit and meaning."""

    name: str
    dtype: str
    unit: str
    doc: str


T = TypeVar("T", bound="_Stream")


class _Stream:
    """Base of the stream dataclasses: equal-length, contiguous 1-D columns of fixed dtypes."""

    NAME: ClassVar[str]
    COLUMNS: ClassVar[Tuple[Column, ...]]

    def __post_init__(self) -> None:
        n = None
        for col in self.COLUMNS:
            value = getattr(self, col.name)
            if (
                type(value) is np.ndarray
                and value.dtype == col.dtype
                and value.ndim == 1
                and value.flags.c_contiguous
                and (n is None or value.shape[0] == n)
            ):
                n = value.shape[0]  # already in the column's layout: kept as it is
                continue
            arr = np.asarray(value)
            if arr.ndim != 1:
                raise ValueError(f"{self.NAME}.{col.name} must be one-dimensional, got shape {arr.shape}")
            if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
                raise TypeError(f"{self.NAME}.{col.name} must hold numbers, got dtype {arr.dtype}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"{self.NAME}: column {col.name} has {arr.shape[0]} rows, expected {n}")
            target = np.dtype(col.dtype)
            if np.issubdtype(target, np.integer) and not np.issubdtype(arr.dtype, np.integer) and arr.size:
                if not np.array_equal(arr, np.round(arr)):
                    raise ValueError(f"{self.NAME}.{col.name} must hold whole numbers")
            object.__setattr__(self, col.name, np.ascontiguousarray(arr, dtype=target))

    def __len__(self) -> int:
        return int(getattr(self, self.COLUMNS[0].name).shape[0])

    @classmethod
    def empty(cls: Type[T]) -> T:
        """A stream with no rows."""
        return cls(**{c.name: np.empty(0, dtype=c.dtype) for c in cls.COLUMNS})

    @classmethod
    def concatenate(cls: Type[T], parts: Iterable[T]) -> T:
        """The rows of ``parts`` one after the other."""
        parts = list(parts)
        if not parts:
            return cls.empty()
        return cls(**{c.name: np.concatenate([getattr(p, c.name) for p in parts]) for c in cls.COLUMNS})

    def columns(self) -> Dict[str, np.ndarray]:
        """The columns by name (the arrays themselves, not copies)."""
        return {c.name: getattr(self, c.name) for c in self.COLUMNS}

    def between(self: T, t0: float, t1: float) -> T:
        """The rows with t0 <= t < t1 (s)."""
        keep = (self.t >= t0) & (self.t < t1)  # type: ignore[attr-defined]
        return type(self)(**{k: v[keep] for k, v in self.columns().items()})

    def equals(self, other: Any) -> bool:
        """True when ``other`` is the same stream type with bit-identical columns."""
        return type(other) is type(self) and all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(self.columns().values(), other.columns().values())
        )


@dataclass(frozen=True, eq=False)
class LidarSamples(_Stream):
    """LiDAR samples, one row per measurement, each with its own time, so the motion during
    a revolution is in the data. ``angle`` is the bearing in the sensor frame,
    counter-clockwise from the sensor's forward axis (x forward, y left), in [0, 2 pi);
    ``range`` is 0 where the sensor reported no distance (no return, out of range, dropout)."""

    NAME: ClassVar[str] = "lidar"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "sample time"),
        Column("angle", "<f8", "rad", "bearing in the sensor frame, counter-clockwise, [0, 2 pi)"),
        Column("range", "<f8", "m", "measured distance; 0 = no distance reported"),
        Column("quality", "|u1", "1", "signal quality 0-255; 0 where range is 0"),
    )
    t: np.ndarray
    angle: np.ndarray
    range: np.ndarray
    quality: np.ndarray


@dataclass(frozen=True, eq=False)
class GyroReadings(_Stream):
    """Gyro Z readings as the ESP32 computes them: the calibrated rate and the yaw it
    integrates from it, wrapped to [0, 2 pi) (the firmware's [0, 360) degrees)."""

    NAME: ClassVar[str] = "gyro"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "reading time"),
        Column("rate", "<f8", "rad/s", "yaw rate after the start-up bias calibration"),
        Column("yaw", "<f8", "rad", "integrated yaw, wrapped to [0, 2 pi)"),
    )
    t: np.ndarray
    rate: np.ndarray
    yaw: np.ndarray


@dataclass(frozen=True, eq=False)
class EncoderTicks(_Stream):
    """Cumulative wheel encoder pulse counts since the start, signed by the direction the
    wheel turned (the LM393 has one channel; the direction is the one the motor is driven in)."""

    NAME: ClassVar[str] = "encoders"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "reading time"),
        Column("left", "<i8", "pulse", "cumulative pulses of the left wheel"),
        Column("right", "<i8", "pulse", "cumulative pulses of the right wheel"),
    )
    t: np.ndarray
    left: np.ndarray
    right: np.ndarray


@dataclass(frozen=True, eq=False)
class Commands(_Stream):
    """Motion commands in the order given. ``code`` 0 stop, 1 forward, 2 backward, 3 left,
    4 right (the thesis's keys) or -1 (:data:`VELOCITY_COMMAND`) for a (v, omega) command;
    ``v`` and ``omega`` are the nominal speeds the command asks for."""

    NAME: ClassVar[str] = "commands"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "time the command took effect"),
        Column("code", "|i1", "1", "0-4 discrete command, -1 velocity command"),
        Column("v", "<f8", "m/s", "nominal linear speed"),
        Column("omega", "<f8", "rad/s", "nominal turn rate, counter-clockwise positive"),
    )
    t: np.ndarray
    code: np.ndarray
    v: np.ndarray
    omega: np.ndarray


@dataclass(frozen=True, eq=False)
class GroundTruth(_Stream):
    """The true state of the robot (simulation only), in the world frame."""

    NAME: ClassVar[str] = "truth"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "time"),
        Column("x", "<f8", "m", "robot position x, world frame"),
        Column("y", "<f8", "m", "robot position y, world frame"),
        Column("theta", "<f8", "rad", "robot heading, (-pi, pi]"),
        Column("v", "<f8", "m/s", "true linear speed"),
        Column("omega", "<f8", "rad/s", "true turn rate"),
        Column("wheel_left", "<f8", "rad", "true rotation of the left wheel since the start"),
        Column("wheel_right", "<f8", "rad", "true rotation of the right wheel since the start"),
    )
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    wheel_left: np.ndarray
    wheel_right: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) array of (x, y, theta)."""
        return np.column_stack([self.x, self.y, self.theta])

    @property
    def trajectory(self) -> np.ndarray:
        """(N, 4) rows [t s, x m, y m, theta rad], the layout lidarmap.evaluation takes."""
        return np.column_stack([self.t, self.x, self.y, self.theta])


@dataclass(frozen=True, eq=False)
class Received(_Stream):
    """The chunks a live source delivered, one row each, in order: when the chunk was handed
    on (the link's clock: s of the host's monotonic clock since the link started -- not the
    robot's clock of the other streams) and how many rows of each stream it held. The rows of
    a stream are the concatenation of its chunks, so the counts cut them back into chunks."""

    NAME: ClassVar[str] = "received"
    COLUMNS: ClassVar[Tuple[Column, ...]] = (
        Column("t", "<f8", "s", "when the chunk was handed on, link clock (host)"),
        Column("lidar", "<i8", "1", "lidar rows in the chunk"),
        Column("gyro", "<i8", "1", "gyro rows in the chunk"),
        Column("encoders", "<i8", "1", "encoder rows in the chunk"),
        Column("commands", "<i8", "1", "command rows in the chunk"),
    )
    t: np.ndarray
    lidar: np.ndarray
    gyro: np.ndarray
    encoders: np.ndarray
    commands: np.ndarray

    #: The streams whose rows the chunks count.
    COUNTED: ClassVar[Tuple[str, ...]] = ("lidar", "gyro", "encoders", "commands")


#: The known streams by name, in the order a recording holds them.
STREAMS: Dict[str, Type[_Stream]] = {
    cls.NAME: cls for cls in (LidarSamples, GyroReadings, EncoderTicks, Commands, GroundTruth, Received)
}


@dataclass(eq=False)
class Recording:
    """The streams of one run (each possibly empty) and its metadata.

    ``meta`` is a JSON-compatible dict: for a simulated run the scenario, seed, sensor
    and robot parameters and the world; for a log, the header's ``meta``.
    """

    lidar: LidarSamples = field(default_factory=LidarSamples.empty)
    gyro: GyroReadings = field(default_factory=GyroReadings.empty)
    encoders: EncoderTicks = field(default_factory=EncoderTicks.empty)
    commands: Commands = field(default_factory=Commands.empty)
    truth: GroundTruth = field(default_factory=GroundTruth.empty)
    received: Received = field(default_factory=Received.empty)
    meta: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, cls in STREAMS.items():
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"Recording.{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")

    def streams(self) -> Dict[str, _Stream]:
        """The streams by name."""
        return {name: getattr(self, name) for name in STREAMS}

    @classmethod
    def concatenate(cls, parts: Iterable["Recording"], meta: Dict[str, Any] | None = None) -> "Recording":
        """The parts one after the other, stream by stream (``meta``: the first part's by default)."""
        parts = list(parts)
        kw = {name: stream_cls.concatenate(getattr(p, name) for p in parts) for name, stream_cls in STREAMS.items()}
        if meta is None:
            meta = dict(parts[0].meta) if parts else {}
        return cls(meta=meta, **kw)

    def between(self, t0: float, t1: float) -> "Recording":
        """Every stream cut to t0 <= t < t1 (s, the robot's clock); ``received`` is left
        empty (its chunks do not survive the cut, and its times are the host's)."""
        cut = {n: s.between(t0, t1) for n, s in self.streams().items() if n != Received.NAME}
        return dataclasses.replace(self, received=Received.empty(), **cut)

    def chunks(self) -> List["Recording"]:
        """The chunks the live source delivered (by :attr:`received`), in order, each a
        Recording without ``truth`` and ``received`` -- what the live run fed the mapper.
        Raises ValueError when the counts do not add up to the streams' rows (a log that
        lost rows); callers then cut by time instead."""
        rec = self.received
        for name in Received.COUNTED:
            counts = getattr(rec, name)
            if (counts < 0).any() or int(counts.sum()) != len(getattr(self, name)):
                raise ValueError(
                    f"the received chunks count {int(counts.sum())} {name} rows, the recording "
                    f"holds {len(getattr(self, name))}"
                )
        edges = {n: np.concatenate([[0], np.cumsum(getattr(rec, n))]) for n in Received.COUNTED}
        return [
            Recording(**{n: _rows(getattr(self, n), int(edges[n][k]), int(edges[n][k + 1])) for n in Received.COUNTED})
            for k in range(len(rec))
        ]

    @property
    def start_time(self) -> float:
        """The earliest time of the robot-clock streams, s (0 when empty)."""
        ts = [s.t[0] for n, s in self.streams().items() if len(s) and n != Received.NAME]  # type: ignore[attr-defined]
        return float(min(ts)) if ts else 0.0

    @property
    def duration(self) -> float:
        """Time spanned by all streams but ``received``, s (0 when empty)."""
        ts = [s.t for n, s in self.streams().items() if len(s) and n != Received.NAME]  # type: ignore[attr-defined]
        if not ts:
            return 0.0
        return float(max(t[-1] for t in ts) - min(t[0] for t in ts))

    def equals(self, other: Any, *, meta: bool = True) -> bool:
        """True when every stream is bit-identical (and, with ``meta``, the metadata is equal)."""
        if not isinstance(other, Recording):
            return False
        same = all(s.equals(getattr(other, n)) for n, s in self.streams().items())
        return same and (not meta or self.meta == other.meta)

    def __repr__(self) -> str:
        counts = ", ".join(f"{n}={len(s)}" for n, s in self.streams().items())
        return f"Recording({counts}, duration={self.duration:.3f} s)"


def _rows(stream: T, a: int, b: int) -> T:
    """Rows a to b of a stream (the whole stream object when that is all of it)."""
    if a == 0 and b == len(stream):
        return stream
    return type(stream)(**{k: v[a:b] for k, v in stream.columns().items()})
