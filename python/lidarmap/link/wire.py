"""lidarmap's framed binary protocol (``firmware/PROTOCOL.md``, part B), host side.

The codec is the robot firmware's own C++ (``firmware/lib/src/protocol.cpp``). A frame is
``EB 90 | version | type | length u16 | seq u32 | time_us u64 | payload | CRC-32``, all
little-endian, the CRC being zlib's over everything before it. On the wire LiDAR distances
are 1/4 mm and angles 1/65536 turn; this API takes and returns SI units (m, rad, s, rad/s).

>>> frame = encode_discrete_command(seq=1, time_us=0, command=1, key=b"secret")
>>> dec = FrameDecoder()
>>> msgs = dec.feed(frame)          # any chunking; garbage is skipped and counted
>>> CommandGuard(b"secret").check(msgs[0])
'accepted'
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from .. import _core
from ..core._validate import as_vector

__all__ = [
    "SAMPLE_FIELDS",
    "Field",
    "MessageSpec",
    "MESSAGES",
    "MAX_DISCRETE_COMMAND",
    "DISCRETE_COMMANDS",
    "CommandAck",
    "CommandGuard",
    "DiscreteCommand",
    "Encoders",
    "FrameDecoder",
    "Gyro",
    "Heartbeat",
    "LidarSamples",
    "MESSAGE_TYPES",
    "MAX_PAYLOAD",
    "MAX_SAMPLES_PER_BATCH",
    "Message",
    "Ping",
    "Pong",
    "PROTOCOL_VERSION",
    "SYNC",
    "Status",
    "VelocityCommand",
    "ACK_RESULTS",
    "FRAME_OVERHEAD",
    "MAX_FRAME_SIZE",
    "MAX_KEY_SIZE",
    "ROBOT",
    "TAG_SIZE",
    "STATUS_WATCHDOG_TRIPPED",
    "STATUS_KEY_REQUIRED",
    "STATUS_LIDAR_OK",
    "STATUS_GYRO_OK",
    "STATUS_GYRO_CALIBRATING",
    "STATUS_OBSERVER",
    "encode_command_ack",
    "encode_discrete_command",
    "encode_encoders",
    "encode_gyro",
    "encode_heartbeat",
    "encode_lidar_samples",
    "encode_ping",
    "encode_pong",
    "encode_status",
    "encode_velocity_command",
]

MESSAGE_TYPES: Dict[str, int] = dict(_core.PROTOCOL_MESSAGE_TYPES)
PROTOCOL_VERSION: int = _core.PROTOCOL_VERSION
MAX_PAYLOAD: int = _core.PROTOCOL_MAX_PAYLOAD
MAX_SAMPLES_PER_BATCH: int = _core.PROTOCOL_MAX_SAMPLES_PER_BATCH
SYNC: bytes = _core.PROTOCOL_SYNC
#: CommandAck.result values, in wire order (the firmware's AckResult).
ACK_RESULTS = tuple(sorted(_core.PROTOCOL_ACK_RESULTS, key=lambda name: _core.PROTOCOL_ACK_RESULTS[name]))
#: The discrete commands' names by code, 0 (stop) to MAX_DISCRETE_COMMAND (the firmware's kCommand*).
DISCRETE_COMMANDS = tuple(sorted(_core.PROTOCOL_DISCRETE_COMMANDS, key=lambda n: _core.PROTOCOL_DISCRETE_COMMANDS[n]))
MAX_DISCRETE_COMMAND: int = _core.PROTOCOL_MAX_DISCRETE_COMMAND
_named = [f"{i} ({name})" for i, name in enumerate(DISCRETE_COMMANDS)]
_COMMAND_CHOICES = ", ".join(_named[:-1]) + " or " + _named[-1]  # "0 (stop), ... or 4 (right)"
#: Status.flags bits (the firmware's kStatus* constants).
STATUS_WATCHDOG_TRIPPED: int = _core.PROTOCOL_STATUS_FLAGS["WATCHDOG_TRIPPED"]
STATUS_KEY_REQUIRED: int = _core.PROTOCOL_STATUS_FLAGS["KEY_REQUIRED"]
STATUS_LIDAR_OK: int = _core.PROTOCOL_STATUS_FLAGS["LIDAR_OK"]
STATUS_GYRO_OK: int = _core.PROTOCOL_STATUS_FLAGS["GYRO_OK"]
STATUS_GYRO_CALIBRATING: int = _core.PROTOCOL_STATUS_FLAGS["GYRO_CALIBRATING"]
STATUS_OBSERVER: int = _core.PROTOCOL_STATUS_FLAGS["OBSERVER"]
#: Bytes of a frame besides its payload (header and CRC), and the longest frame.
FRAME_OVERHEAD: int = _core.PROTOCOL_FRAME_OVERHEAD
MAX_FRAME_SIZE: int = _core.PROTOCOL_MAX_FRAME_SIZE
#: Bytes of a command's HMAC tag; the longest pre-shared key, bytes.
TAG_SIZE: int = _core.PROTOCOL_TAG_SIZE
MAX_KEY_SIZE: int = _core.PROTOCOL_MAX_KEY_SIZE
#: The robot's settings, from its firmware: ``watchdog`` (s), ``max_wheel_speed`` (m/s, the
#: protocol's speed limit), ``wheel_base`` (m), ``gyro_period``, ``status_period``,
#: ``encoder_period``, ``sample_interval`` (s), ``text_max_distance`` (m), ...
ROBOT: Dict[str, float] = {k: float(f"{v:.7g}") for k, v in _core.ROBOT_DEFAULTS.items()}  # float32 on the robot
_MAX_RANGE: float = _core.PROTOCOL_MAX_DISTANCE  # m, the largest distance the wire holds


@dataclass(frozen=True)
class Field:
    """One payload field as the firmware's message table describes it (``messages.hpp``).

    ``name`` is the firmware's struct member, ``view`` the field's name here, ``wire`` its
    type on the wire (u8, u16, u32, u64, i32, f32) and ``size`` its bytes; the view is the
    wire value / ``scale`` in ``unit`` (or a value named by the list ``unit`` names); ``min``
    and ``max`` are the wire values allowed, both included."""

    name: str
    view: str
    wire: str
    size: int
    scale: float
    unit: str
    min: Union[int, float]
    max: Union[int, float]


@dataclass(frozen=True)
class MessageSpec:
    """One message of the firmware's table: its ``type`` byte, the view class ``name``, the
    ``layout`` (``fixed``; ``command``: fields then an optional tag; ``batch``: fields, the
    first a count, then that many SAMPLE_FIELDS records), the fields' total ``size``."""

    type: int
    name: str
    snake: str
    layout: str
    size: int
    fields: Tuple[Field, ...]


#: The firmware's message table, by message name (MESSAGE_TYPES's keys), in type order.
MESSAGES: Dict[str, MessageSpec] = {
    name: MessageSpec(**{**spec, "fields": tuple(Field(**f) for f in spec["fields"])})
    for name, spec in sorted(_core.PROTOCOL_MESSAGES.items(), key=lambda item: item[1]["type"])
}
#: The fields of one LiDAR sample in a LIDAR_SAMPLES batch.
SAMPLE_FIELDS: Tuple[Field, ...] = tuple(Field(**f) for f in _core.PROTOCOL_SAMPLE_FIELDS)
_SAMPLE = {f.view: f for f in SAMPLE_FIELDS}
_BATCH = {f.view: f for f in MESSAGES["LIDAR_SAMPLES"].fields}


@dataclass(frozen=True)
class Message:
    """Fields every frame has: the sender's sequence number and clock (µs)."""

    seq: int
    time_us: int


@dataclass(frozen=True)
class LidarSamples(Message):
    """A batch of LiDAR samples; sample i was taken at ``time_us + i * sample_interval_us``.

    angles: rad in [0, 2 pi); ranges: m (0 = no return); quality: 0..255 (0 = invalid);
    revolution_start: True where a revolution starts (the X4's zero packet).
    """

    angles: np.ndarray = field(repr=False)
    ranges: np.ndarray = field(repr=False)
    quality: np.ndarray = field(repr=False)
    revolution_start: np.ndarray = field(repr=False)
    sample_interval_us: int = 0


@dataclass(frozen=True)
class Gyro(Message):
    """Gyro z: rate (rad/s, bias removed) and integrated yaw (rad, wrapped to [0, 2 pi))."""

    rate: float
    yaw: float


@dataclass(frozen=True)
class Encoders(Message):
    """Cumulative wheel encoder ticks (signed by the commanded direction) and RPM (eq. 10)."""

    left_ticks: int
    right_ticks: int
    left_rpm: float
    right_rpm: float


@dataclass(frozen=True)
class Status(Message):
    """Health: active command (0..4, 255 for (v, omega)), flag bits, LiDAR scan rate (Hz)
    and the robot's receive counters."""

    command: int
    flags: int
    scan_rate: float
    rx_frames: int
    rx_crc_errors: int
    rx_dropped_bytes: int
    auth_failures: int

    @property
    def watchdog_tripped(self) -> bool:
        return bool(self.flags & STATUS_WATCHDOG_TRIPPED)


@dataclass(frozen=True)
class DiscreteCommand(Message):
    """The thesis's commands: 0 stop, 1 forward, 2 backward, 3 left, 4 right."""

    command: int
    tag: Optional[bytes] = field(default=None, repr=False)
    payload: bytes = field(default=b"", repr=False)


@dataclass(frozen=True)
class VelocityCommand(Message):
    """Forward speed v (m/s) and turn rate omega (rad/s, counter-clockwise positive)."""

    v: float
    omega: float
    tag: Optional[bytes] = field(default=None, repr=False)
    payload: bytes = field(default=b"", repr=False)


@dataclass(frozen=True)
class Heartbeat(Message):
    """Keeps the motor watchdog (500 ms) fed while a motion command is active."""

    tag: Optional[bytes] = field(default=None, repr=False)
    payload: bytes = field(default=b"", repr=False)


@dataclass(frozen=True)
class CommandAck(Message):
    """The robot's answer to a command: ``result`` is one of ACK_RESULTS."""

    acked_seq: int
    acked_type: int
    result: str


@dataclass(frozen=True)
class Ping(Message):
    """Host clock (µs) when the ping left; the robot answers with a Pong."""

    host_send_us: int


@dataclass(frozen=True)
class Pong(Message):
    """Echoed ping time and the robot clock when the ping arrived (the frame's time_us is
    when the pong left). Clock offset robot - host =
    ((robot_receive_us - host_send_us) + (time_us - host_receive_us)) / 2."""

    host_send_us: int
    robot_receive_us: int

    def clock_offset_us(self, host_receive_us: int) -> float:
        """Robot clock minus host clock, µs, assuming symmetric delays (NTP)."""
        return ((self.robot_receive_us - self.host_send_us) + (self.time_us - host_receive_us)) / 2.0


_CLASSES = {spec.type: globals()[spec.name] for spec in MESSAGES.values()}
_TYPE_OF = {cls: t for t, cls in _CLASSES.items()}


def _message(d: Dict[str, Any]) -> Message:
    cls = _CLASSES[d.pop("type")]
    if cls is CommandAck:
        d["result"] = ACK_RESULTS[d["result"]]
    return cls(**d)


def _bytes_like(data: Any, name: str) -> None:
    if isinstance(data, str) or not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"{name} must be bytes, bytearray or memoryview, got {type(data).__name__}")


class FrameDecoder:
    """Incremental frame decoder: feed bytes in any chunks, get decoded messages back.

    Garbage is skipped, a frame with a bad CRC or an impossible length is rejected and the
    search resumes at the byte after its false start, so the frames behind it survive.
    ``capacity`` is the longest frame accepted, bytes (22 to the protocol's 1046, the default).
    Safe to share between threads: calls are serialised.
    """

    def __init__(self, capacity: int = MAX_FRAME_SIZE):
        if (
            isinstance(capacity, bool)
            or not isinstance(capacity, numbers.Integral)
            or not FRAME_OVERHEAD <= capacity <= MAX_FRAME_SIZE
        ):
            raise ValueError(
                f"capacity must be a whole number of bytes in [{FRAME_OVERHEAD}, {MAX_FRAME_SIZE}] "
                f"(the longest frame), got {capacity!r}"
            )
        self._d = _core.FrameDecoder(int(capacity))

    def feed(self, data) -> List[Message]:
        """Decode ``data`` (bytes-like); returns the messages completed by it, in order."""
        _bytes_like(data, "data")
        return [_message(d) for d in self._d.feed(data)]

    frames = property(lambda self: self._d.frames, doc="CRC-valid frames seen.")
    crc_errors = property(lambda self: self._d.crc_errors, doc="Complete frames with a bad CRC.")
    oversized = property(lambda self: self._d.oversized, doc="Length fields above the capacity.")
    bad_version = property(lambda self: self._d.bad_version, doc="Valid frames of another version.")
    dropped_bytes = property(lambda self: self._d.dropped_bytes, doc="Bytes discarded: garbage and rejected frames.")
    malformed = property(lambda self: self._d.malformed, doc="Valid frames whose payload does not fit their type.")
    unknown = property(lambda self: self._d.unknown, doc="Valid frames of an unknown type (skipped).")
    pending_bytes = property(lambda self: self._d.pending_bytes, doc="Bytes held for an incomplete frame.")


# ---------------------------------------------------------------- encoders
def _u32(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= value <= 0xFFFFFFFF:
        raise ValueError(f"{name} must be a whole number in [0, 2**32), got {value!r}")
    return int(value)


def _u64(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= value < 2**64:
        raise ValueError(f"{name} must be a whole number of microseconds in [0, 2**64), got {value!r}")
    return int(value)


def _wire_value(f: Field, value: Any) -> Union[int, float]:
    """``value``, in the field's view units, as its wire value; ValueError outside the field's
    range as the firmware's table gives it."""
    if f.wire == "f32" or f.scale != 1:
        lo, hi = f.min / f.scale, f.max / f.scale
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise ValueError(f"{f.view} must be a finite number ({f.unit}), got {value!r}")
        if not lo <= value <= hi:
            raise ValueError(f"{f.view} must be in [{lo:g}, {hi:g}] {f.unit}, got {value!r}")
        return float(value) if f.wire == "f32" else int(round(value * f.scale))
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not f.min <= value <= f.max:
        raise ValueError(f"{f.view} must be a whole number in [{f.min}, {f.max}] ({f.unit}), got {value!r}")
    return int(value)


def _encode(name: str, seq: int, time_us: int, key: Optional[bytes] = None, **views: Any) -> bytes:
    """A frame of message ``name`` from its fields' views, checked against the firmware's table."""
    spec = MESSAGES[name]
    seq, time_us = _u32(seq, "seq"), _u64(time_us, "time_us")
    values = tuple(_wire_value(f, views[f.view]) for f in spec.fields)
    return _core.encode_message(spec.type, seq, time_us, values, _key(key))


def _key(key: Optional[bytes]) -> Optional[bytes]:
    if key is None:
        return None
    if not isinstance(key, (bytes, bytearray)) or not 1 <= len(key) <= MAX_KEY_SIZE:
        raise ValueError("key must be 1 to 64 bytes (or None for an open robot)")
    return bytes(key)


def encode_lidar_samples(
    seq: int, time_us: int, angles, ranges, quality=None, revolution_start=None, sample_interval_us: int = 0
) -> bytes:
    """A LIDAR_SAMPLES frame. angles: rad (wrapped); ranges: m in [0, 16.38375] (0 = no return);
    quality: 0..255 (default 255 where ranges > 0, else 0); at most MAX_SAMPLES_PER_BATCH (170)."""
    a = as_vector(angles, "angles", finite=True)
    r = as_vector(ranges, "ranges", finite=True)
    if r.shape != a.shape:
        raise ValueError(f"ranges must have the shape of angles {a.shape}, got {r.shape}")
    if a.size > MAX_SAMPLES_PER_BATCH:
        raise ValueError(f"at most {MAX_SAMPLES_PER_BATCH} samples per batch, got {a.size}")
    if (r < 0).any() or (r > _MAX_RANGE).any():
        raise ValueError(f"ranges must be in [0, {_MAX_RANGE}] m")
    qf = _SAMPLE["quality"]
    q = np.where(r > 0, qf.max, 0).astype(np.uint8) if quality is None else np.asarray(quality)
    if q.shape != a.shape or (q.size and (q.min() < qf.min or q.max() > qf.max)):
        raise ValueError(f"quality must be integers {qf.min}..{qf.max} with the shape of angles")
    s = np.zeros(a.shape, dtype=bool) if revolution_start is None else np.asarray(revolution_start, dtype=bool)
    if s.shape != a.shape:
        raise ValueError("revolution_start must have the shape of angles")
    interval = _wire_value(_BATCH["sample_interval_us"], int(sample_interval_us))
    return _core.encode_lidar_samples(_u32(seq, "seq"), _u64(time_us, "time_us"), a, r, q.astype(np.uint8), s, interval)


def encode_gyro(seq: int, time_us: int, rate: float, yaw: float) -> bytes:
    """A GYRO frame: rate in rad/s, yaw in rad."""
    return _encode("GYRO", seq, time_us, rate=rate, yaw=yaw)


def encode_encoders(
    seq: int, time_us: int, left_ticks: int, right_ticks: int, left_rpm: float, right_rpm: float
) -> bytes:
    """An ENCODERS frame: cumulative signed ticks (int32) and RPM."""
    return _encode(
        "ENCODERS",
        seq,
        time_us,
        left_ticks=left_ticks,
        right_ticks=right_ticks,
        left_rpm=left_rpm,
        right_rpm=right_rpm,
    )


def encode_status(
    seq: int,
    time_us: int,
    command: int = 0,
    flags: int = 0,
    scan_rate: float = 0.0,
    rx_frames: int = 0,
    rx_crc_errors: int = 0,
    rx_dropped_bytes: int = 0,
    auth_failures: int = 0,
) -> bytes:
    """A STATUS frame; scan_rate in Hz (sent in 0.01 Hz)."""
    return _encode(
        "STATUS",
        seq,
        time_us,
        command=command,
        flags=flags,
        scan_rate=scan_rate,
        rx_frames=rx_frames,
        rx_crc_errors=rx_crc_errors,
        rx_dropped_bytes=rx_dropped_bytes,
        auth_failures=auth_failures,
    )


def encode_discrete_command(seq: int, time_us: int, command: int, key: Optional[bytes] = None) -> bytes:
    """A COMMAND_DISCRETE frame (0 stop .. 4 right), with an HMAC tag when ``key`` is given."""
    if (
        isinstance(command, bool)
        or not isinstance(command, numbers.Integral)
        or command not in range(len(DISCRETE_COMMANDS))
    ):
        raise ValueError(f"command must be {_COMMAND_CHOICES}, got {command!r}")
    return _encode("COMMAND_DISCRETE", seq, time_us, key, command=command)


def encode_velocity_command(seq: int, time_us: int, v: float, omega: float, key: Optional[bytes] = None) -> bytes:
    """A COMMAND_VELOCITY frame: v in m/s, omega in rad/s; tagged when ``key`` is given."""
    return _encode("COMMAND_VELOCITY", seq, time_us, key, v=v, omega=omega)


def encode_heartbeat(seq: int, time_us: int, key: Optional[bytes] = None) -> bytes:
    """A HEARTBEAT frame; tagged when ``key`` is given."""
    return _encode("HEARTBEAT", seq, time_us, key)


def encode_command_ack(
    seq: int, time_us: int, acked_seq: int, acked_type: int, result: Union[str, int] = "accepted"
) -> bytes:
    """A COMMAND_ACK frame; ``result`` is one of ACK_RESULTS (or its index)."""
    code = ACK_RESULTS.index(result) if isinstance(result, str) and result in ACK_RESULTS else result
    if isinstance(code, bool) or not isinstance(code, numbers.Integral) or not 0 <= code < len(ACK_RESULTS):
        raise ValueError(f"result must be one of {ACK_RESULTS}, got {result!r}")
    if acked_type not in _CLASSES:
        raise ValueError(f"acked_type must be a message type, got {acked_type!r}")
    return _encode("COMMAND_ACK", seq, time_us, acked_seq=acked_seq, acked_type=acked_type, result=code)


def encode_ping(seq: int, time_us: int, host_send_us: Optional[int] = None) -> bytes:
    """A PING frame carrying the host's send time (defaults to time_us)."""
    return _encode("PING", seq, time_us, host_send_us=time_us if host_send_us is None else host_send_us)


def encode_pong(seq: int, time_us: int, host_send_us: int, robot_receive_us: int) -> bytes:
    """A PONG frame: the ping's host time echoed and the robot's receive time; time_us = send time."""
    return _encode("PONG", seq, time_us, host_send_us=host_send_us, robot_receive_us=robot_receive_us)


class CommandGuard:
    """Robot-side check of motion commands and heartbeats (the firmware's CommandGuard).

    With a key, a command is accepted only with a valid HMAC-SHA256 tag over
    (seq, type, body) and a sequence number above the last accepted one; without a key,
    every well-formed command is accepted. ``check`` returns one of ACK_RESULTS.
    """

    def __init__(self, key: Optional[bytes] = None):
        self._g = _core.CommandGuard(_key(key))

    def check(self, message: Union[DiscreteCommand, VelocityCommand, Heartbeat]) -> str:
        if not isinstance(message, (DiscreteCommand, VelocityCommand, Heartbeat)):
            raise TypeError(
                f"message must be a DiscreteCommand, VelocityCommand or Heartbeat, got {type(message).__name__}"
            )
        return ACK_RESULTS[self._g.check(_TYPE_OF[type(message)], message.seq, message.payload)]

    @property
    def key_required(self) -> bool:
        return self._g.key_required

    @property
    def failures(self) -> int:
        """Commands refused so far."""
        return self._g.failures
