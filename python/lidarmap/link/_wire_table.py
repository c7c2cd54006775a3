"""The framed protocol's constants and message table, from the robot firmware.

Everything here is read from the firmware's C++ through the binding: the message table
(``firmware/lib/src/lidarmap_fw/messages.hpp``), its named values and the robot's settings.
A part of :mod:`lidarmap.link.wire`, which re-exports it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple, Union

from .. import _core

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
