"""lidarmap's framed binary protocol (``firmware/PROTOCOL.md``, part B), host side.

The codec is the robot firmware's own C++ (``firmware/lib/src/protocol.cpp``), generated
from the firmware's one description of every message (``lidarmap_fw/messages.hpp``), which
is :data:`MESSAGES` here: the view classes below are tested against it and the encoders
check their arguments by it. A frame is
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

import numbers
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Union

import numpy as np

from .. import _core
from ._wire_encode import (
    _key,
    encode_command_ack,
    encode_discrete_command,
    encode_encoders,
    encode_gyro,
    encode_heartbeat,
    encode_lidar_samples,
    encode_ping,
    encode_pong,
    encode_status,
    encode_velocity_command,
)
from ._wire_table import (
    ACK_RESULTS,
    DISCRETE_COMMANDS,
    FRAME_OVERHEAD,
    MAX_DISCRETE_COMMAND,
    MAX_FRAME_SIZE,
    MAX_KEY_SIZE,
    MAX_PAYLOAD,
    MAX_SAMPLES_PER_BATCH,
    MESSAGE_TYPES,
    MESSAGES,
    PROTOCOL_VERSION,
    ROBOT,
    SAMPLE_FIELDS,
    STATUS_GYRO_CALIBRATING,
    STATUS_GYRO_OK,
    STATUS_KEY_REQUIRED,
    STATUS_LIDAR_OK,
    STATUS_OBSERVER,
    STATUS_WATCHDOG_TRIPPED,
    SYNC,
    TAG_SIZE,
    Field,
    MessageSpec,
)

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


#: Fields viewed by name: those whose unit names one of these lists (CommandAck.result).
_NAMED = {"AckResult": ACK_RESULTS}
_NAMED_FIELDS = {s.type: [(f.view, _NAMED[f.unit]) for f in s.fields if f.unit in _NAMED] for s in MESSAGES.values()}


def _message(d: Dict[str, Any]) -> Message:
    type_ = d.pop("type")
    for view, names in _NAMED_FIELDS[type_]:
        d[view] = names[d[view]]
    return _CLASSES[type_](**d)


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
