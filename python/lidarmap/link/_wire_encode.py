"""The framed protocol's encoders: SI arguments checked against the firmware's message table,
then framed by the firmware's own encoder. A part of :mod:`lidarmap.link.wire`, which
re-exports the ``encode_*`` functions."""

from __future__ import annotations

import math
import numbers
from typing import Any, Optional, Union

import numpy as np

from .. import _core
from ..core._validate import as_vector
from ._wire_table import (
    _BATCH,
    _COMMAND_CHOICES,
    _MAX_RANGE,
    _SAMPLE,
    ACK_RESULTS,
    DISCRETE_COMMANDS,
    MAX_KEY_SIZE,
    MAX_SAMPLES_PER_BATCH,
    MESSAGE_TYPES,
    MESSAGES,
    Field,
)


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
    if acked_type not in MESSAGE_TYPES.values():
        raise ValueError(f"acked_type must be a message type, got {acked_type!r}")
    return _encode("COMMAND_ACK", seq, time_us, acked_seq=acked_seq, acked_type=acked_type, result=code)


def encode_ping(seq: int, time_us: int, host_send_us: Optional[int] = None) -> bytes:
    """A PING frame carrying the host's send time (defaults to time_us)."""
    return _encode("PING", seq, time_us, host_send_us=time_us if host_send_us is None else host_send_us)


def encode_pong(seq: int, time_us: int, host_send_us: int, robot_receive_us: int) -> bytes:
    """A PONG frame: the ping's host time echoed and the robot's receive time; time_us = send time."""
    return _encode("PONG", seq, time_us, host_send_us=host_send_us, robot_receive_us=robot_receive_us)
