"""The robot link over real loopback sockets: the virtual robot's server and RobotLink in both
protocols, the text line parser, and hostile byte streams (garbage, truncated frames, bad CRCs,
oversized lengths, floods)."""

import math
import socket
import struct
import time
import warnings

import numpy as np
import pytest

from _link_helpers import FakeRobot, collect, replay_to_link, wait_until
from lidarmap import protocol as proto
from lidarmap.link import RobotLink, SimRobotServer, TextLineParser, bearing_to_x4, parse_address, x4_to_bearing
from lidarmap.link.server import CommandLineParser
from lidarmap.link.text import MAX_LINE, command_line, format_sample_lines
from lidarmap.log import read_log
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario

WIRE_ANGLE = 2 * math.pi / 65536  # rad, the framed protocol's angle step
X4_ANGLE = math.radians(1 / 64)  # rad, the X4's angle step: the virtual X4 reproduces each beam within it


def angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


# ------------------------------------------------------------------ the text protocol, offline
def test_x4_angles_are_clockwise_bearings_counter_clockwise():
    # 90 deg clockwise on the X4 is 90 deg to the right: bearing 270 deg counter-clockwise.
    np.testing.assert_allclose(x4_to_bearing(np.radians([0.0, 90.0, 359.0])), np.radians([0.0, 270.0, 1.0]), atol=1e-12)
    b = np.random.default_rng(0).uniform(0, 2 * np.pi, 1000)
    np.testing.assert_allclose(x4_to_bearing(bearing_to_x4(b)), b, atol=1e-12)
    assert (x4_to_bearing(np.array([-1e-300, 2 * np.pi])) < 2 * np.pi).all()


def test_sample_lines_as_the_thesis_esp32_writes_them():
    out = format_sample_lines(
        np.array([10.0 + 1 / 128, 20.5, 30.0, 40.0]),
        np.array([523.25, 0.0, 1000.25, 1000.0]),
        np.array([0.0, 359.999999, 12.5, 720.0]),
    )
    # 1/64-degree truncation, 0 mm kept, > 1000 mm dropped, yaw 0 written as 360, 5 decimals
    assert out == b"10.00000,523.25000,360.00000\n20.50000,0.00000,360.00000\n40.00000,1000.00000,360.00000\n"
    assert (
        format_sample_lines(np.array([10.0 + 1 / 128]), np.array([1.0]), np.array([1.0]), truncate_angle=False)
        == b"10.00781,1.00000,1.00000\n"
    )
    # against the Arduino-style line of each sample, one by one
    rng = np.random.default_rng(3)
    a, d, y = rng.uniform(0, 360, 500), rng.uniform(0, 1200, 500), rng.uniform(-720, 720, 500)
    y[:3] = (0.0, -360.0, 359.999999)
    yw = np.mod(y, 360.0)
    yw = np.where(yw <= 0.0, yw + 360.0, yw)
    ref = b"".join(b"%.5f,%.5f,%.5f\n" % (ai, di, yi) for ai, di, yi in zip(a, d, yw) if di <= 1000.0)
    assert format_sample_lines(a, d, y, truncate_angle=False) == ref
    assert format_sample_lines(np.empty(0), np.empty(0), np.empty(0)) == b""


def test_line_parser_in_random_chunks_with_garbage():
    rng = np.random.default_rng(1)
    good, stream, bad_bytes = [], bytearray(), 0
    bad_lines = [
        b"garbage\n",
        b"1,2\n",
        b"1,2,3,4\n",
        b"nan,1,1\n",
        b"400,1,1\n",
        b"1,-5,1\n",
        b"\xff\xfe,1,1\n",
        b"x" * 200 + b"\n",
        b"\n",
        b"1.5,2.5,inf\n",
    ]
    for i in range(400):
        if i % 7 == 3:
            line = bad_lines[i % len(bad_lines)]
            bad_bytes += len(line)
        else:
            row = (float(rng.integers(0, 23040)) / 64, float(rng.integers(0, 4001)) / 4, float(rng.uniform(0, 360)))
            line = b"%.5f,%.5f,%.5f%s\n" % (row + (b"\r" if i % 5 == 0 else b"",))
            good.append(row)
        stream += line
    parser, got, pos = TextLineParser(), [], 0
    while pos < len(stream):
        k = int(rng.integers(1, 90))
        got.append(np.column_stack(parser.feed(bytes(stream[pos : pos + k]))))
        pos += k
    got = np.concatenate(got)
    np.testing.assert_allclose(got, np.array(good), atol=5e-6)
    assert parser.lines == len(good)
    assert parser.bad_lines == sum(1 for i in range(400) if i % 7 == 3)
    assert parser.dropped_bytes == bad_bytes
    # a partial line is held, and dropped (counted) when the connection goes
    parser.feed(b"12.5,10")
    assert parser.pending_bytes == 7
    parser.reset()
    assert parser.bad_lines == sum(1 for i in range(400) if i % 7 == 3) + 1 and parser.dropped_bytes == bad_bytes + 7


def test_line_parser_survives_a_flood_without_newlines():
    parser = TextLineParser()
    for _ in range(50):
        assert len(parser.feed(b"7" * 10000)[0]) == 0
    assert parser.pending_bytes == 0  # never more than MAX_LINE bytes held
    a, d, y = parser.feed(b"\n1.00000,2.00000,3.00000\n")
    assert list(a) == [1.0] and parser.bad_lines == 1 and parser.dropped_bytes == 500001
    assert MAX_LINE >= len(b"359.98438,16383.75000,360.00000")


def test_command_line_parser_matches_the_firmware():
    p = CommandLineParser()
    got = [p.push(b) for b in b"1\n 3\r\n\n5\n12\n" + b"x" * 40 + b"\n0\n"]
    assert [c for c in got if c is not None] == [1, 3, 0]
    assert p.invalid_lines == 3


def test_bad_arguments_are_refused_with_clear_errors():
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_address("localhost")
    with pytest.raises(ValueError, match="1-65535"):
        parse_address("localhost:99999")
    with pytest.raises(ValueError, match="port"):
        RobotLink("127.0.0.1", 0)
    with pytest.raises(ValueError, match="protocol"):
        RobotLink("127.0.0.1", 80, protocol="binary")
    with pytest.raises(ValueError, match="framed protocol"):
        RobotLink("127.0.0.1", 80, protocol="text", key="k")
    with pytest.raises(ValueError, match="key"):
        RobotLink("127.0.0.1", 80, key=b"x" * 65)
    with pytest.raises(ValueError, match="backoff"):
        RobotLink("127.0.0.1", 80, backoff=(1.0, 0.5))
    for name, bad, error in (
        ("connect_timeout", 0.0, ValueError),
        ("detect_timeout", "1", TypeError),
        ("ping_interval", math.inf, ValueError),
    ):
        with pytest.raises(error, match=name):
            RobotLink("127.0.0.1", 80, **{name: bad})
    sim = load_scenario("thesis-a").simulator(0)
    with pytest.raises(ValueError, match="protocol"):
        SimRobotServer(sim, protocol="udp")
    for name, bad, error in (
        ("rate", 0, ValueError),
        ("watchdog", -0.5, ValueError),
        ("tick", math.nan, ValueError),
        ("tick", None, TypeError),
    ):
        with pytest.raises(error, match=name):
            SimRobotServer(sim, **{name: bad})
    with pytest.raises(TypeError, match="Simulator"):
        SimRobotServer("thesis-a")
    assert [command_line(c) for c in (0, 4, np.int64(2))] == [b"0\n", b"4\n", b"2\n"]
    for code in (5, -1, True, 1.0, "1"):
        with pytest.raises(ValueError, match="code must be 0"):
            command_line(code)


def test_no_robot_is_a_connection_error(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
        RobotLink("127.0.0.1", port, connect_timeout=1.0, record=tmp_path / "x.lmlog")
    assert read_log(tmp_path / "x.lmlog").meta["log_complete"]  # the log was closed, not left open


# ------------------------------------------------------------------ sim-robot <-> RobotLink
def _sim_stream(server):
    return Recording.concatenate(server.history)


def test_framed_stream_equals_the_simulators(tmp_path):
    sim = load_scenario("office-loop").simulator(seed=2)
    with SimRobotServer(sim, protocol="framed", keep=True) as server:
        with RobotLink("127.0.0.1", server.port, record=tmp_path / "framed.lmlog") as link:
            assert link.wait_settled(2.0) and link.protocol == "framed"
            assert link.command(3)
            got = collect(link, 3.0, until=lambda r: len(r.lidar) >= 6000)
            link.stop()
            # robot clock - link clock at rate 1: the simulator's time at its last step minus that step's wall time
            expected_offset = link._t0 + server.call(lambda s: s.time - server._wall)
            offset = link.clock_offset
            got = Recording.concatenate([got, collect(link, 0.3)])
        got = Recording.concatenate([got, link.poll()])  # what came in while closing
        truth = _sim_stream(server)
    assert len(got.lidar) >= 6000
    # LiDAR: a contiguous run of the simulator's samples, time by time, through X4 packets and
    # the firmware (the X4's FSA/LSA hold 1/64 degree: each beam's angle comes back within it)
    i0 = int(np.searchsorted(truth.lidar.t, got.lidar.t[0] - 1e-7))
    ref = truth.lidar.t[i0 : i0 + len(got.lidar)]
    np.testing.assert_allclose(got.lidar.t, ref, atol=1e-6)
    assert (
        np.max(angle_diff(got.lidar.angle, truth.lidar.angle[i0 : i0 + len(ref)])) <= X4_ANGLE + WIRE_ANGLE / 2 + 1e-9
    )
    np.testing.assert_allclose(got.lidar.range, truth.lidar.range[i0 : i0 + len(ref)], atol=1e-9)  # 1/4 mm both
    # the X4 reports no intensity: the firmware sends 255 for a return, 0 for none
    np.testing.assert_array_equal(got.lidar.quality, np.where(truth.lidar.range[i0 : i0 + len(ref)] > 0, 255, 0))
    # gyro at 50 Hz: each frame holds the yaw the firmware integrated from the simulator's
    # raw readings up to the frame's time (the last reading at most 1 ms before), as float32
    j = np.searchsorted(truth.gyro.t, got.gyro.t + 1e-7, side="right") - 1
    assert (j >= 0).all() and (got.gyro.t - truth.gyro.t[j] < 1e-3 - 1e-7).all()
    np.testing.assert_allclose(got.gyro.yaw, truth.gyro.yaw[j], atol=1e-6)
    assert 40 <= len(got.gyro) / (got.gyro.t[-1] - got.gyro.t[0]) <= 60
    # encoders: the UNO's counts of the simulator's pulses every 100 ms, between the
    # simulator's own counts just before and just after each report
    assert 8 <= len(got.encoders) / (got.encoders.t[-1] - got.encoders.t[0]) <= 12
    before = np.searchsorted(truth.encoders.t, got.encoders.t + 1e-7, side="right") - 1
    after = np.minimum(before + 1, len(truth.encoders.t) - 1)
    for side in ("left", "right"):
        g, lo, hi = (
            getattr(got.encoders, side),
            getattr(truth.encoders, side)[before],
            getattr(truth.encoders, side)[after],
        )
        assert ((np.minimum(lo, hi) <= g) & (g <= np.maximum(lo, hi))).all()
    assert got.encoders.left[-1] < -10 and got.encoders.right[-1] > 10  # command 3: left back, right forward
    # the commands sent, on the robot clock, where the simulator applied them
    assert list(got.commands.code) == [3, 0]
    # applied when it arrived: after the link sent it, within the loopback's latency (generous:
    # a loaded machine delays the server's read; a late heartbeat adds the watchdog's stop)
    for t, code in zip(got.commands.t, got.commands.code):
        lag = truth.commands.t[truth.commands.code == code] - t
        assert ((-0.015 <= lag) & (lag < 1.0)).any()  # less the link clock offset's own error
    # NTP's offset is off by at most half the round trip; the expected one by up to a server
    # tick (the simulator runs in ticks). A loaded machine lengthens the round trip: the bound
    # follows it instead of a fixed 5 ms.
    assert abs(offset - expected_offset) < 0.005 + link.round_trip / 2 + server.tick
    # the log holds exactly what poll() returned
    back = read_log(tmp_path / "framed.lmlog")
    assert back.equals(got, meta=False) and back.meta["source"] == "lidarmap.link"
    assert back.meta["log_complete"]


def test_text_stream_is_the_thesis_program_lines(tmp_path):
    sim = load_scenario("thesis-b").simulator(seed=1)
    with SimRobotServer(sim, protocol="text", keep=True) as server:
        with RobotLink("127.0.0.1", server.port, detect_timeout=0.3) as link:
            assert link.wait_settled(2.0) and link.protocol == "text"
            got = collect(link, 3.0, until=lambda r: len(r.lidar) >= 3000)
            t_end = link.time()
            stats = link.stats()
        truth = _sim_stream(server)
        invalid = server.stats()
    assert len(got.lidar) >= 3000 and stats["bad_lines"] == 0 and stats["dropped_bytes"] == 0
    # the simulator's samples the ESP32 sends: those at most 1000 mm away, 0 (no return) included
    keep = truth.lidar.range <= 1.0
    ref_angle, ref_range, ref_t = truth.lidar.angle[keep], truth.lidar.range[keep], truth.lidar.t[keep]
    # the received lines are a contiguous block of them
    n = len(got.lidar)
    d = angle_diff(ref_angle, got.lidar.angle[0]) + np.abs(ref_range - got.lidar.range[0])
    i0 = next(
        i
        for i in np.flatnonzero(d < 1e-3)
        if i + n <= len(ref_range) and np.allclose(ref_range[i : i + n], got.lidar.range, atol=1e-8)
    )
    np.testing.assert_allclose(got.lidar.range, ref_range[i0 : i0 + n], atol=1e-8)  # quarter mm, 5 decimals
    # the X4 packet's 1/64 degree, then the thesis program's truncation to 1/64 degree
    assert np.max(angle_diff(got.lidar.angle, ref_angle[i0 : i0 + n])) <= 2 * X4_ANGLE + 1e-7
    assert (got.lidar.quality == 0).all()
    # the yaw of each line is the gyro's at that sample
    g = np.searchsorted(truth.gyro.t, ref_t[i0 : i0 + n], side="right") - 1
    assert np.max(angle_diff(got.gyro.yaw, truth.gyro.yaw[g])) < 1e-6
    assert np.isnan(got.gyro.rate).all()
    # stamped on arrival on the link's clock
    assert 0 <= got.lidar.t[0] and got.lidar.t[-1] <= t_end and (np.diff(got.lidar.t) >= 0).all()
    # the PING of the detection reached the thesis's program as one invalid line, nothing else
    assert invalid["text_commands"] == 0 and invalid["frames_received"] == 0


def test_auto_detects_framed_and_drops_the_text_before_the_switch():
    with SimRobotServer(load_scenario("thesis-a").simulator(0), protocol="framed") as server:
        time.sleep(0.05)
        with RobotLink("127.0.0.1", server.port) as link:
            assert link.wait_settled(1.0) and link.protocol == "framed"
            got = collect(link, 1.0, until=lambda r: len(r.lidar) > 1000)
            s = link.stats()
    assert s["frames"] > 10 and s["pongs"] >= 1 and s["dropped_bytes"] == 0
    # every text line that came before the switch (host-clock times) was dropped, none polled
    assert s["discarded_text_lines"] == s["text_lines"]
    # all samples on the robot clock: times are the simulator's (multiples of 200 us)
    np.testing.assert_allclose(got.lidar.t * 5000, np.round(got.lidar.t * 5000), atol=1e-3)


def test_commands_in_text_mode_are_repeated_as_heartbeats():
    with SimRobotServer(load_scenario("thesis-a").simulator(0), protocol="text") as server:
        with RobotLink("127.0.0.1", server.port, protocol="text") as link:
            assert link.command(1)
            time.sleep(1.0)
            n = server.stats()["text_commands"]
            moving = server.moving
            link.stop()
            assert wait_until(lambda: not server.moving, 1.0)
            with pytest.raises(ValueError, match="framed protocol"):
                link.drive(0.1, 0.0)
            n_sent = link.stats()["commands_sent"]
            for code in (5, True, 1.5):
                with pytest.raises(ValueError, match="code must be 0"):
                    link.command(code)
            assert link.stats()["commands_sent"] == n_sent  # refused before anything was sent
    assert moving and 8 <= n <= 13  # the line once, then again every 100 ms


def test_server_runs_at_its_rate_and_the_text_program_serves_one_client_at_a_time():
    with SimRobotServer(load_scenario("thesis-b").simulator(0), protocol="text", rate=2.0) as server:
        t0 = time.monotonic()
        start = server.call(lambda s: s.time)
        with RobotLink("127.0.0.1", server.port, protocol="text") as link:
            assert len(collect(link, 1.0, until=lambda r: len(r.lidar) > 100).lidar) > 100
            second = socket.create_connection(("127.0.0.1", server.port), timeout=1.0)
            second.settimeout(10.0)
            assert second.recv(100).startswith(b"BUSY robot held by 127.0.0.1:")  # then closed
            assert second.recv(100) == b""
            second.close()
        assert wait_until(lambda: server.clients == 0, 10.0)
        third = socket.create_connection(("127.0.0.1", server.port), timeout=1.0)
        third.settimeout(10.0)
        assert third.recv(100)[:1].isdigit()  # served once the first client has gone
        third.close()
        elapsed, simulated = time.monotonic() - t0, server.call(lambda s: s.time) - start
    assert simulated == pytest.approx(2.0 * elapsed, rel=0.05, abs=0.03)
    assert server.stats()["clients"] == 2 and server.stats()["busy_refusals"] == 1


# ------------------------------------------------------------------ hostile byte streams
def _batch(seq, t_us, n, first_range=0.5):
    a = np.linspace(0, 1, n, endpoint=False)
    r = first_range + 0.001 * np.arange(n)
    return proto.encode_lidar_samples(seq, t_us, a, r, sample_interval_us=200), a, r


def test_garbage_bad_crc_oversized_and_truncated_frames():
    frames, expected = [], []
    for i in range(6):
        f, a, r = _batch(i, 1_000_000 + 10_000 * i, 30, 0.3 + i)
        frames.append(f)
        expected.append(r)
    bad_crc = bytearray(frames[1])
    bad_crc[30] ^= 0xFF
    oversized = proto.SYNC + bytes([1, 1]) + struct.pack("<H", 60000) + bytes(16)
    truncated = frames[5][:40]
    garbage = b"\x00\x13garbage\xeb\x00\xeb" + bytes(range(256)) * 4

    def script(sock):
        sock.sendall(garbage + frames[0] + bytes(bad_crc) + oversized + frames[2])
        time.sleep(0.05)
        sock.sendall(frames[3][:11])
        time.sleep(0.05)
        sock.sendall(frames[3][11:] + garbage + frames[4] + truncated)
        time.sleep(0.1)

    got, s = replay_to_link(script, "framed", 120)
    np.testing.assert_allclose(got.lidar.range, np.concatenate([expected[k] for k in (0, 2, 3, 4)]), atol=1.3e-4)
    assert s["crc_errors"] == 1 and s["oversized"] >= 1
    assert s["truncated_bytes"] == 40 and s["disconnects"] == 1
    assert s["frame_dropped_bytes"] >= 2 * len(garbage) + len(bad_crc)


def test_flood_of_samples_and_noise_is_decoded_in_bounded_time():
    rng = np.random.default_rng(5)
    frames, total = [], 0
    for i in range(1500):
        frames.append(_batch(i, 200 * 170 * i, 170)[0])
        total += 170
        if i % 50 == 0:
            frames.append(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes().replace(b"\xeb", b"\x00"))
    blob = b"".join(frames)

    def script(sock):
        sock.sendall(blob)
        time.sleep(0.1)

    robot = FakeRobot(script)
    t0 = time.perf_counter()
    with RobotLink("127.0.0.1", robot.port, protocol="framed", reconnect=False) as link:
        got = collect(link, 60.0, until=lambda r: len(r.lidar) >= total)
        elapsed = time.perf_counter() - t0
        robot.join()
        s = link.stats()
    assert len(got.lidar) == total and (np.diff(got.lidar.t) > 0).all()
    assert s["frame_dropped_bytes"] == 30 * 3000 and s["crc_errors"] == 0
    assert elapsed < 60.0  # bounded, not a speed test: about 1 s on an idle machine, 8+ s on a loaded one
    print(f"flood: {total} samples ({len(blob) / 1e6:.1f} MB) in {elapsed:.2f} s = {total / elapsed:.0f} samples/s")


def test_text_garbage_and_a_cut_line_are_counted():
    lines = [b"%.5f,%.5f,%.5f\n" % (i * 0.5, 100 + i, 10.0) for i in range(100)]

    def script(sock):
        sock.sendall(b"".join(lines[:50]) + b"\xeb\x90 not a frame\n" + b"#" * 5000 + b"\n")
        sock.sendall(b"".join(lines[50:]) + b"12.5,3")

    got, s = replay_to_link(script, "text", 100)
    np.testing.assert_allclose(got.lidar.range * 1000, 100 + np.arange(100), atol=1e-9)
    np.testing.assert_allclose(
        np.degrees(x4_to_bearing(got.lidar.angle)), [(i * 0.5) % 360 for i in range(100)], atol=1e-9
    )
    assert s["bad_lines"] == 3 and s["text_dropped_bytes"] == 15 + 5001 + 6


def test_a_robot_that_never_speaks_does_not_hang_the_link():
    def script(sock):
        time.sleep(0.5)

    robot = FakeRobot(script)
    t0 = time.perf_counter()
    with RobotLink("127.0.0.1", robot.port, detect_timeout=0.2, reconnect=False) as link:
        assert link.poll(0.3).lidar.t.size == 0
        assert link.wait_settled(1.0) and link.protocol == "text"
        assert link.command(1) and link.command(0)
    robot.join()
    assert time.perf_counter() - t0 < 3.0
    # the robot got the PING (no newline in it), the newline that ends it, and the command lines
    ping_end = robot.received.index(b"\n")
    assert robot.received[:2] == proto.SYNC and ping_end == 30 and robot.received[ping_end:].startswith(b"\n1\n")


def test_log_is_on_disk_within_a_second_while_the_link_runs(tmp_path):
    path = tmp_path / "live.lmlog"
    with SimRobotServer(load_scenario("thesis-a").simulator(0), protocol="framed") as server:
        with RobotLink("127.0.0.1", server.port, record=path) as link:
            polled = collect(link, 0.5)
            time.sleep(1.0)  # everything polled above is at least 1 s old now
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a chunk may be mid-write
                on_disk = read_log(path)
            assert not on_disk.meta["log_complete"]
            assert len(on_disk.lidar) >= len(polled.lidar) > 1000
            np.testing.assert_array_equal(on_disk.lidar.t[: len(polled.lidar)], polled.lidar.t)
            rest = collect(link, 0.2)
    last = link.poll()  # what came in while closing
    back = read_log(path)
    assert back.meta["log_complete"]
    assert back.equals(Recording.concatenate([polled, rest, last]), meta=False)
