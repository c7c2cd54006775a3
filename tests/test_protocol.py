"""lidarmap.protocol: layout checked with struct/zlib/hmac, round trips, and a decoder that
survives garbage, truncation, bad CRCs, oversized lengths and floods."""

import hashlib
import hmac
import struct
import time
import zlib

import numpy as np
import pytest

from lidarmap import _core
from lidarmap import protocol as P

T = P.MESSAGE_TYPES


def parse(frame):
    """Independent reading of a frame with struct and zlib."""
    sync, ver, typ, length, seq, t = struct.unpack_from("<2sBBHIQ", frame)
    payload = frame[18 : 18 + length]
    (crc,) = struct.unpack_from("<I", frame, 18 + length)
    assert len(frame) == 22 + length
    return sync, ver, typ, seq, t, payload, crc == zlib.crc32(frame[: 18 + length])


def test_frame_layout_matches_protocol_md():
    f = P.encode_gyro(seq=0x01020304, time_us=0x1122334455667788, rate=-0.5, yaw=3.0)
    sync, ver, typ, seq, t, payload, crc_ok = parse(f)
    assert (sync, ver, typ, seq, t) == (b"\xeb\x90", 1, T["GYRO"], 0x01020304, 0x1122334455667788)
    assert payload == struct.pack("<ff", -0.5, 3.0)
    assert crc_ok


def test_lidar_samples_layout_and_round_trip():
    angles = np.array([0.0, np.pi / 2, 2 * np.pi - 1e-3, -0.25])
    ranges = np.array([1.0, 0.12345, 0.0, 10.0])
    start = np.array([True, False, False, False])
    f = P.encode_lidar_samples(5, 1000, angles, ranges, revolution_start=start, sample_interval_us=200)
    _, _, typ, _, _, payload, ok = parse(f)
    assert ok and typ == T["LIDAR_SAMPLES"]
    count, dt = struct.unpack_from("<HH", payload)
    assert (count, dt) == (4, 200)
    a1, d1, q1, fl1 = struct.unpack_from("<HHBB", payload, 4 + 6)
    assert a1 == 16384 and d1 == round(0.12345 * 4000) and q1 == 255 and fl1 == 0
    (m,) = P.FrameDecoder().feed(f)
    assert isinstance(m, P.LidarSamples) and m.seq == 5 and m.time_us == 1000 and m.sample_interval_us == 200
    np.testing.assert_allclose(np.angle(np.exp(1j * (m.angles - angles))), 0, atol=np.pi / 65536)
    np.testing.assert_allclose(m.ranges, ranges, atol=1.25e-4)  # 1/4 mm steps
    assert m.quality.tolist() == [255, 255, 0, 255]
    assert m.revolution_start.tolist() == start.tolist()
    assert (m.angles >= 0).all() and (m.angles < 2 * np.pi).all()


def test_every_message_type_round_trips():
    key = b"k" * 16
    frames = [
        P.encode_gyro(1, 10, 0.25, 6.0),
        P.encode_encoders(2, 20, -7, 1 << 30, -60.5, 120.0),
        P.encode_status(
            3,
            30,
            command=4,
            flags=P.STATUS_WATCHDOG_TRIPPED,
            scan_rate=8.12,
            rx_frames=9,
            rx_crc_errors=1,
            rx_dropped_bytes=44,
            auth_failures=2,
        ),
        P.encode_discrete_command(4, 40, 3),
        P.encode_discrete_command(5, 50, 1, key=key),
        P.encode_velocity_command(6, 60, 0.3, -1.25, key=key),
        P.encode_heartbeat(7, 70),
        P.encode_heartbeat(8, 80, key=key),
        P.encode_command_ack(9, 90, acked_seq=5, acked_type=T["COMMAND_DISCRETE"], result="replay"),
        P.encode_ping(10, 100),
        P.encode_pong(11, 110, host_send_us=100, robot_receive_us=105),
    ]
    msgs = P.FrameDecoder().feed(b"".join(frames))
    assert [m.seq for m in msgs] == list(range(1, 12))
    assert [m.time_us for m in msgs] == list(range(10, 120, 10))
    g, e, s, d0, d1, v, h0, h1, a, pi, po = msgs
    assert (g.rate, g.yaw) == (0.25, 6.0)
    assert (e.left_ticks, e.right_ticks, e.left_rpm, e.right_rpm) == (-7, 1 << 30, -60.5, 120.0)
    assert s.command == 4 and s.watchdog_tripped and s.scan_rate == pytest.approx(8.12)
    assert (s.rx_frames, s.rx_crc_errors, s.rx_dropped_bytes, s.auth_failures) == (9, 1, 44, 2)
    assert d0.command == 3 and d0.tag is None
    assert d1.command == 1 and len(d1.tag) == 32
    assert v.v == pytest.approx(0.3) and v.omega == -1.25 and len(v.tag) == 32
    assert h0.tag is None and len(h1.tag) == 32
    assert (a.acked_seq, a.acked_type, a.result) == (5, T["COMMAND_DISCRETE"], "replay")
    assert pi.host_send_us == 100
    assert (po.host_send_us, po.robot_receive_us) == (100, 105)
    # robot clock 1000 us ahead, 10 us each way: sent at 100, received at 1110, answered at 1112
    assert P.Pong(1, 1112, 100, 1110).clock_offset_us(host_receive_us=122) == pytest.approx(1000.0)


def test_tag_is_hmac_sha256_of_seq_type_body():
    key = b"secret"
    f = P.encode_velocity_command(77, 0, 0.5, 0.25, key=key)
    _, _, typ, seq, _, payload, _ = parse(f)
    body, tag = payload[:8], payload[8:]
    assert body == struct.pack("<ff", 0.5, 0.25)
    assert tag == hmac.new(key, struct.pack("<IB", 77, typ) + body, hashlib.sha256).digest()


def test_command_guard_accepts_rejects_and_stops_replays():
    key = b"pre-shared key"
    dec = P.FrameDecoder()
    guard = P.CommandGuard(key)
    ok1, ok2 = dec.feed(P.encode_discrete_command(10, 0, 1, key=key) + P.encode_heartbeat(11, 0, key=key))
    assert guard.check(ok1) == "accepted" and guard.check(ok2) == "accepted"
    assert guard.check(ok1) == "replay"
    (plain,) = dec.feed(P.encode_discrete_command(12, 0, 1))
    assert guard.check(plain) == "missing_tag"
    (forged,) = dec.feed(P.encode_discrete_command(13, 0, 1, key=b"guess"))
    assert guard.check(forged) == "bad_tag"
    assert guard.failures == 3 and guard.key_required
    assert P.CommandGuard().check(plain) == "accepted"  # an open robot, as the thesis's
    with pytest.raises(TypeError):
        guard.check(P.Gyro(1, 1, 0.0, 0.0))


def test_random_chunks_with_garbage_between_frames():
    rng = np.random.default_rng(7)
    stream, garbage, sent = bytearray(), 0, []
    for i in range(400):
        junk = rng.integers(0, 256, int(rng.integers(0, 20)), dtype=np.uint8)
        junk[::4] = 0xEB  # false sync bytes
        stream += junk.tobytes()
        garbage += junk.size
        n = int(rng.integers(0, 170))
        stream += P.encode_lidar_samples(i, i, rng.uniform(0, 6.28, n), rng.uniform(0, 10, n))
        sent.append(n)
    dec, got, pos = P.FrameDecoder(), [], 0
    while pos < len(stream):
        k = int(rng.integers(1, 3000))
        got += dec.feed(bytes(stream[pos : pos + k]))
        pos += k
    assert [m.seq for m in got] == list(range(400))
    assert [m.angles.size for m in got] == sent
    assert dec.dropped_bytes == garbage
    assert dec.pending_bytes == 0


def test_truncated_frame_is_held_not_emitted():
    f = P.encode_ping(1, 2)
    dec = P.FrameDecoder()
    assert dec.feed(f[:-3]) == []
    assert dec.pending_bytes == len(f) - 3
    assert len(dec.feed(f[-3:])) == 1


def test_bad_crc_is_counted_and_next_frame_decoded():
    bad = bytearray(P.encode_gyro(1, 1, 1.0, 1.0))
    bad[-1] ^= 0xFF
    dec = P.FrameDecoder()
    (m,) = dec.feed(bytes(bad) + P.encode_gyro(2, 2, 2.0, 2.0))
    assert m.seq == 2 and dec.crc_errors == 1 and dec.dropped_bytes == len(bad)


def test_oversized_length_is_rejected_and_resynchronised():
    bogus = b"\xeb\x90\x01\x01" + struct.pack("<H", 60000)
    dec = P.FrameDecoder()
    (m,) = dec.feed(bogus + P.encode_heartbeat(3, 3))
    assert m.seq == 3 and dec.oversized == 1 and dec.dropped_bytes == len(bogus)
    small = P.FrameDecoder(capacity=64)  # a UNO-sized decoder refuses long frames only
    got = small.feed(P.encode_lidar_samples(1, 1, np.zeros(50), np.ones(50)) + P.encode_discrete_command(2, 2, 0))
    assert [type(x) for x in got] == [P.DiscreteCommand] and small.oversized >= 1


def test_malformed_and_unknown_payloads_are_skipped_and_counted():
    dec = P.FrameDecoder()
    frames = (
        _core.encode_frame(T["GYRO"], 1, 1, b"\x00" * 7)  # wrong length for its type
        + _core.encode_frame(T["COMMAND_DISCRETE"], 2, 2, b"\x09")  # command out of range
        + _core.encode_frame(0x7F, 3, 3, b"abc")  # unknown type
        + P.encode_ping(4, 4)
    )
    (m,) = dec.feed(frames)
    assert m.seq == 4 and dec.malformed == 2 and dec.unknown == 1 and dec.frames == 4


def test_flood_of_noise_and_samples_does_not_hang():
    rng = np.random.default_rng(11)
    noise = rng.integers(0, 256, 1_000_000, dtype=np.uint8)
    noise[::50] = 0xEB
    noise[1::50] = 0x90  # a million bytes full of plausible headers
    flood = b"".join(P.encode_lidar_samples(i, i, np.zeros(170), np.ones(170)) for i in range(2000))
    dec = P.FrameDecoder()
    t0 = time.perf_counter()
    got = dec.feed(noise.tobytes())
    got += dec.feed(flood + P.encode_heartbeat(9999, 0))
    assert time.perf_counter() - t0 < 20.0
    assert isinstance(got[-1], P.Heartbeat) and got[-1].seq == 9999
    assert sum(isinstance(m, P.LidarSamples) for m in got) == 2000  # none lost behind a false header
    assert dec.dropped_bytes >= len(noise) - 1046
    assert dec.crc_errors + dec.oversized > 0


def test_bad_arguments_raise_clear_errors():
    dec = P.FrameDecoder()
    with pytest.raises(TypeError, match="data"):
        dec.feed("text")
    with pytest.raises(ValueError, match="capacity"):
        P.FrameDecoder(capacity=10)
    with pytest.raises(ValueError, match="command"):
        P.encode_discrete_command(1, 0, 5)
    with pytest.raises(ValueError, match="seq"):
        P.encode_heartbeat(-1, 0)
    with pytest.raises(ValueError, match="time_us"):
        P.encode_heartbeat(1, 2**64)
    with pytest.raises(ValueError, match="key"):
        P.encode_heartbeat(1, 0, key=b"")
    with pytest.raises(ValueError, match="key"):
        P.encode_heartbeat(1, 0, key=b"x" * 65)
    with pytest.raises(ValueError, match="v must be a finite number"):
        P.encode_velocity_command(1, 0, float("nan"), 0.0)
    with pytest.raises(ValueError, match="ranges"):
        P.encode_lidar_samples(1, 0, [0.0], [20.0])
    with pytest.raises(ValueError, match="ranges"):
        P.encode_lidar_samples(1, 0, [0.0, 1.0], [1.0])
    with pytest.raises(ValueError, match="170"):
        P.encode_lidar_samples(1, 0, np.zeros(171), np.ones(171))
    with pytest.raises(ValueError, match="angles"):
        P.encode_lidar_samples(1, 0, [np.inf], [1.0])
    with pytest.raises(ValueError, match="result"):
        P.encode_command_ack(1, 0, 1, T["HEARTBEAT"], "maybe")


def test_byte_example_of_protocol_md():
    frame = P.encode_discrete_command(seq=1, time_us=0, command=1)
    assert frame.hex(" ").upper() == "EB 90 01 10 01 00 01 00 00 00 00 00 00 00 00 00 00 00 01 90 6D 41 73"
