"""lidarmap.link.wire against one description: every message's bytes pinned (golden frames),
and the Python views, their limits and PROTOCOL.md checked against the firmware's table."""

import dataclasses
import hmac
import re
import struct
import typing
import zlib
from pathlib import Path

import numpy as np
import pytest

from lidarmap import _core
from lidarmap.link import wire as P

T = P.MESSAGE_TYPES
KEY = b"k" * 16

# Frames of every message type as the codec wrote them before it was generated from the
# firmware's message table: the wire format may not change by a byte.
GOLDEN = {
    "lidar": "eb9001011c0005000000e8030000000000000400c8000000a00fff010040ee01ff00f6ff00000000d0f5ffffff00585e223f",
    "lidar_q": "eb9001011000060000000200000000000000020000001304d00707002608000009009a089c47",
    "gyro": "eb9001020800010000000a000000000000000000803e0000c0407be2c61d",
    "encoders": "eb9001031000020000001400000000000000f9ffffff00000040000072c20000f042cf9cc919",
    "status": "eb9001041400030000001e00000000000000ff3f2c0309000000010000002c000000020000002b49188f",
    "status_max": "eb9001041400030000001e000000000000000401ffffffffffff00000000000000000000000017a14b72",
    "discrete": "eb900110010004000000280000000000000003149f49b9",
    "discrete_key": "eb900110210005000000320000000000000001ebb9bf5c5c3c63a087de7ceb7602750ec55c7dd37cbbbe0d2c2b60857ec8e1a7fbf7ef88",
    "velocity": "eb9001110800060000003c000000000000009a99993e0000a0bf319baa81",
    "velocity_key": "eb9001112800060000003c000000000000009a99993e0000a0bf452d94bbb20f625b0a68cc3807f0fe553688c5dd3e75331c5bdc7f841d4d8c780271c128",
    "heartbeat": "eb90012000000700000046000000000000008d4d76c3",
    "heartbeat_key": "eb9001202000080000005000000000000000f425e87c55fbbc2be90fb6e10e5d90d6caefe27e52b92939f629dd28f4637cb88ba9d605",
    "ack": "eb9001120600090000005a00000000000000050000001003082b9504",
    "ack_int": "eb9001120600090000005a00000000000000ffffffff20052177402c",
    "ping": "eb90012108000a000000640000000000000064000000000000002a1d51ab",
    "ping_host": "eb90012108000a0000006400000000000000ffffffffffffffff1eb396bb",
    "pong": "eb90012210000b0000006e000000000000006400000000000000690000000000000060842d55",
}


def _cases():
    return {
        "lidar": P.encode_lidar_samples(
            5,
            1000,
            np.array([0.0, np.pi / 2, 2 * np.pi - 1e-3, -0.25]),
            np.array([1.0, 0.12345, 0.0, 16.38375]),
            revolution_start=np.array([True, False, False, False]),
            sample_interval_us=200,
        ),
        "lidar_q": P.encode_lidar_samples(6, 2, [0.1, 0.2], [0.5, 0.0], quality=[7, 9]),
        "gyro": P.encode_gyro(1, 10, 0.25, 6.0),
        "encoders": P.encode_encoders(2, 20, -7, 1 << 30, -60.5, 120.0),
        "status": P.encode_status(
            3,
            30,
            command=255,
            flags=0x3F,
            scan_rate=8.125,
            rx_frames=9,
            rx_crc_errors=1,
            rx_dropped_bytes=44,
            auth_failures=2,
        ),
        "status_max": P.encode_status(3, 30, command=4, flags=1, scan_rate=655.35, rx_frames=2**32 - 1),
        "discrete": P.encode_discrete_command(4, 40, 3),
        "discrete_key": P.encode_discrete_command(5, 50, 1, key=KEY),
        "velocity": P.encode_velocity_command(6, 60, 0.3, -1.25),
        "velocity_key": P.encode_velocity_command(6, 60, 0.3, -1.25, key=KEY),
        "heartbeat": P.encode_heartbeat(7, 70),
        "heartbeat_key": P.encode_heartbeat(8, 80, key=KEY),
        "ack": P.encode_command_ack(9, 90, acked_seq=5, acked_type=T["COMMAND_DISCRETE"], result="replay"),
        "ack_int": P.encode_command_ack(9, 90, acked_seq=2**32 - 1, acked_type=T["HEARTBEAT"], result=5),
        "ping": P.encode_ping(10, 100),
        "ping_host": P.encode_ping(10, 100, host_send_us=2**64 - 1),
        "pong": P.encode_pong(11, 110, host_send_us=100, robot_receive_us=105),
    }


def test_every_message_type_encodes_to_its_golden_bytes():
    got = {name: frame.hex() for name, frame in _cases().items()}
    assert set(got) == set(GOLDEN)
    assert {P.FrameDecoder().feed(bytes.fromhex(h))[0].__class__.__name__ for h in GOLDEN.values()} == {
        cls.__name__ for cls in P._CLASSES.values()
    }
    for name in GOLDEN:
        assert got[name] == GOLDEN[name], name


# ---------------------------------------------------------------- one description
_FORMAT = {"u8": "B", "u16": "H", "u32": "I", "u64": "Q", "i32": "i", "f32": "f"}
_HEADER = ("seq", "time_us")
_COMMAND_EXTRA = ("tag", "payload")


def _view_type(f):
    if f.unit == "AckResult":  # a value the firmware's AckResult list names
        return str
    return float if f.wire == "f32" or f.scale != 1 else int


def test_view_classes_are_the_firmware_table():
    assert list(P.MESSAGES) == list(T) and [s.type for s in P.MESSAGES.values()] == list(T.values())
    assert set(P._CLASSES) == set(T.values())
    for name, spec in P.MESSAGES.items():
        cls = P._CLASSES[spec.type]
        assert cls.__name__ == spec.name and T[name] == spec.type
        assert (
            sum(f.size for f in spec.fields)
            == spec.size
            == struct.calcsize("<" + "".join(_FORMAT[f.wire] for f in spec.fields))
        )
        hints = typing.get_type_hints(cls)
        own = [f.name for f in dataclasses.fields(cls)]
        assert own[:2] == list(_HEADER)
        if spec.layout == "batch":
            count, *header = spec.fields
            assert count.view == "count" and count.max == P.MAX_SAMPLES_PER_BATCH
            assert own[2:] == [f.view for f in P.SAMPLE_FIELDS] + [f.view for f in header]
            assert all(hints[f.view] is np.ndarray for f in P.SAMPLE_FIELDS)
        else:
            extra = list(_COMMAND_EXTRA) if spec.layout == "command" else []
            assert own[2:] == [f.view for f in spec.fields] + extra, name
            header = spec.fields
        for f in header:
            assert hints[f.view] is _view_type(f), (name, f.view)


def test_named_values_are_the_firmwares():
    assert P.ACK_RESULTS == ("accepted", "missing_tag", "bad_tag", "replay", "invalid", "not_driver")
    assert P.DISCRETE_COMMANDS == ("stop", "forward", "backward", "left", "right")
    assert P.MAX_DISCRETE_COMMAND == len(P.DISCRETE_COMMANDS) - 1
    fields = {(n, f.view): f for n, s in P.MESSAGES.items() for f in s.fields}
    assert fields["COMMAND_ACK", "result"].max == len(P.ACK_RESULTS) - 1
    assert fields["COMMAND_DISCRETE", "command"].max == P.MAX_DISCRETE_COMMAND
    assert {f.unit for f in fields.values()} >= {"AckResult", "DiscreteCommand", "StatusFlag", "MessageType"}
    from lidarmap.link import drive, server, text

    # firmware constants the link uses come from the firmware, not typed again
    assert drive._NAMES == dict(enumerate(P.DISCRETE_COMMANDS))
    assert server._WATCHDOG == _core.ROBOT_DEFAULTS["watchdog"] == 0.5
    assert text.TEXT_MAX_DISTANCE_MM == 1000.0 * _core.ROBOT_DEFAULTS["text_max_distance"]
    with pytest.raises(ValueError, match=r"code must be 0 \(stop\), .* or 4 \(right\)"):
        text.command_code(P.MAX_DISCRETE_COMMAND + 1)


def _encoder(spec):
    return getattr(P, "encode_" + spec.snake)


def _base(spec):
    """A valid value for each field: its smallest, but a real type for acked_type."""
    return {f.view: (T["PING"] if f.unit == "MessageType" else _view(f, f.min)) for f in spec.fields}


def _view(f, wire_value):
    return wire_value if f.scale == 1 else wire_value / f.scale


@pytest.mark.parametrize("name", [n for n, s in P.MESSAGES.items() if s.layout != "batch"])
def test_encoders_accept_exactly_the_table_ranges(name):
    spec = P.MESSAGES[name]
    enc, dec = _encoder(spec), P.FrameDecoder()
    for f in spec.fields:
        if f.unit == "MessageType":  # any of MESSAGE_TYPES, a value set the u8 range holds
            assert (f.min, f.max) == (0, 255)
            continue
        for wire_value in (f.min, f.max):
            args = _base(spec)
            args[f.view] = _view(f, wire_value)
            (m,) = dec.feed(enc(1, 2, **args))
            got = getattr(m, f.view)
            want = P.ACK_RESULTS[wire_value] if f.unit == "AckResult" else args[f.view]
            assert got == want, (name, f.view)
        if f.wire == "f32":
            outside = [float("inf"), float("nan"), 2.0 * f.max]
        elif f.scale != 1:
            outside = [(f.min - 1) / f.scale, (f.max + 1) / f.scale]
        else:
            outside = [f.min - 1, f.max + 1]
        for bad in outside:
            args = _base(spec)
            args[f.view] = bad
            with pytest.raises(ValueError, match=f.view):
                enc(1, 2, **args)


def _frame(type_, seq, time_us, payload):
    head = struct.pack("<2sBBHIQ", P.SYNC, P.PROTOCOL_VERSION, type_, len(payload), seq, time_us) + payload
    return head + struct.pack("<I", zlib.crc32(head))


def _pack(fields, values):
    return struct.pack("<" + "".join(_FORMAT[f.wire] for f in fields), *values)


def test_every_message_type_encodes_as_the_table_says():
    """Both paths: the codec's frame against one packed with struct from the exported table."""
    rng = np.random.default_rng(3)
    for name, spec in P.MESSAGES.items():
        for keyed in (False, True) if spec.layout == "command" else (False,):
            seq, t = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
            if spec.layout == "batch":
                n = int(rng.integers(0, P.MAX_SAMPLES_PER_BATCH + 1))
                interval = int(rng.integers(0, 65536))
                a = rng.integers(0, 65536, n)
                d = rng.integers(0, 65536, n)
                q = rng.integers(0, 256, n)
                start = rng.random(n) < 0.1
                flags = start * _core.PROTOCOL_SAMPLE_FLAGS["REVOLUTION_START"]
                records = zip(a, d, q, flags)
                want_payload = _pack(spec.fields, (n, interval)) + b"".join(
                    _pack(P.SAMPLE_FIELDS, [int(x) for x in r]) for r in records
                )
                got = P.encode_lidar_samples(
                    seq, t, a * (2 * np.pi / 65536), d / 4000.0, q, start, sample_interval_us=interval
                )
            else:
                wire = []
                views = {}
                for f in spec.fields:
                    if f.wire == "f32":
                        v = float(np.float32(rng.normal(0, 100)))
                        wire.append(v)
                        views[f.view] = v
                    elif f.unit == "MessageType":
                        v = int(rng.choice(list(T.values())))
                        wire.append(v)
                        views[f.view] = v
                    else:
                        v = int(rng.integers(f.min, int(f.max) + 1, dtype=np.uint64 if f.wire == "u64" else np.int64))
                        wire.append(v)
                        views[f.view] = v if f.scale == 1 else v / f.scale
                key = KEY if keyed else None
                want_payload = _pack(spec.fields, wire)
                if key:
                    want_payload += hmac.new(key, struct.pack("<IB", seq, spec.type) + want_payload, "sha256").digest()
                if name == "PING":
                    views["host_send_us"] = int(views["host_send_us"])
                got = (
                    _encoder(spec)(seq, t, key=key, **views)
                    if spec.layout == "command"
                    else _encoder(spec)(seq, t, **views)
                )
            assert got == _frame(spec.type, seq, t, want_payload), (name, keyed)


def test_protocol_md_lists_the_table():
    text = (Path(__file__).resolve().parents[1] / "firmware" / "PROTOCOL.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `0x([0-9A-F]{2})` \| (\w+) \| [^|]+ \| ([^|]+) \|$", text, flags=re.M)
    sample = sum(f.size for f in P.SAMPLE_FIELDS)

    def size(spec):
        if spec.layout == "batch":
            return f"{spec.size} + {sample}·n"
        return f"{spec.size} (+{P.TAG_SIZE} tag)" if spec.layout == "command" else str(spec.size)

    assert [(int(code, 16), n, b.strip()) for code, n, b in rows] == [
        (s.type, n, size(s)) for n, s in P.MESSAGES.items()
    ]
