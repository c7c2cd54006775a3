"""No client can take the virtual robot down, whatever it sends and however it goes away; the
robot obeys the protocol's speed limits; no bound firmware object crashes the interpreter when
several threads use it at once. All sockets on 127.0.0.1, every wait bounded."""

import math
import socket
import struct
import threading
import time

import numpy as np
import pytest

from _link_helpers import collect, wait_until
from lidarmap import _core
from lidarmap import protocol as proto
from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.link.server import MAX_RATE, CommandLineParser
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario
from lidarmap.x4 import X4Decoder

TOP_SPEED = proto.ROBOT["max_wheel_speed"]  # m/s, the protocol's limit on a wheel


def _server(**kw):
    kw.setdefault("protocol", "framed")
    return SimRobotServer(load_scenario("thesis-a").simulator(seed=0), **kw)


def _connect(port, rcvbuf=None):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(5.0)
    s.connect(("127.0.0.1", port))
    return s


def _reset(s):
    """Close with an RST instead of a FIN."""
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()


def _velocity_frame(seq, v_bits, w_bits):
    """A COMMAND_VELOCITY frame with raw float bit patterns (NaN, inf: what no encoder makes)."""
    return _core.encode_frame(proto.MESSAGE_TYPES["COMMAND_VELOCITY"], seq, 0, struct.pack("<II", v_bits, w_bits))


def _ordinary(port, i):
    s = _connect(port)
    s.sendall(proto.encode_ping(1, 0) + proto.encode_discrete_command(2, 0, 1) + proto.encode_heartbeat(3, 0))
    s.settimeout(0.5)
    try:
        s.recv(4096)
    except socket.timeout:
        pass
    s.sendall(proto.encode_discrete_command(4, 0, 0))
    s.close()


def _reset_session(port, i):
    s = _connect(port)
    s.sendall(b"0\n" if i % 2 else b"1\n")
    _reset(s)


def _half_closed(port, i):
    s = _connect(port)
    s.sendall(proto.encode_discrete_command(1, 0, 4) if i % 2 else b"3\n")
    s.shutdown(socket.SHUT_WR)  # the FIN: the robot sees the client gone, stops, closes
    s.settimeout(2.0)
    try:
        while s.recv(65536):
            pass
    except OSError:
        pass
    s.close()


def _never_reading(port, i):
    s = _connect(port, rcvbuf=2048)
    s.sendall(proto.encode_ping(1, 0) + proto.encode_discrete_command(2, 0, 1))
    time.sleep(0.01)
    _reset(s) if i % 2 else s.close()


def _garbage(port, i):
    rng = np.random.default_rng(i)
    s = _connect(port)
    blob = rng.integers(0, 256, 4000, dtype=np.uint8).tobytes()
    s.sendall(blob + proto.SYNC + blob[:100] + b"\n\n\xeb\x90\x01")
    s.close()


def _oversized(port, i):
    s = _connect(port)
    header = proto.SYNC + bytes([1, 0x11]) + struct.pack("<H", 60000) + bytes(12)
    s.sendall(header + b"7" * 100_000 + b"\n")  # an impossible length, then a line without end
    s.sendall(proto.encode_velocity_command(5, 0, 3e38, 3e38))  # finite, huge: clamped
    s.sendall(_velocity_frame(6, 0x7FC00000, 0x7F800000))  # NaN and inf: refused as invalid
    s.sendall(_core.encode_frame(0x99, 7, 0, bytes(1024)))  # unknown type, longest payload
    s.close()


KINDS = {
    "ordinary": _ordinary,
    "reset": _reset_session,
    "half-closed": _half_closed,
    "never-reading": _never_reading,
    "garbage": _garbage,
    "oversized": _oversized,
}


def run_hostile_sessions(server, per_kind):
    """Open and drop ``per_kind`` sessions of every kind, one after another; returns their count."""
    n = 0
    for kind, session in KINDS.items():
        for i in range(per_kind):
            session(server.port, i)
            n += 1
            # at most a few connections queue in the backlog
            assert wait_until(lambda: server.stats()["clients"] >= n - 4, 10.0), f"{kind} #{i}: not served"
    return n


def test_hostile_sessions_of_every_kind_leave_the_server_serving():
    with _server(watchdog=0.2) as server:
        n = run_hostile_sessions(server, 100)
        # straight after them (the last one left a line without end): a link speaks frames
        with RobotLink("127.0.0.1", server.port, reconnect=False) as link:
            assert link.wait_settled(5.0) and link.protocol == "framed"
            assert link.command(1)
            assert wait_until(lambda: link.stats()["acks"]["accepted"] >= 1, 3.0)
        n += 1
        for _ in range(5):  # and real links that drive, then close
            with RobotLink("127.0.0.1", server.port, reconnect=False) as link:
                assert link.wait_settled(5.0) and link.command(1)
            n += 1
        assert wait_until(lambda: server.stats()["clients"] == n and not server.connected, 10.0)
        assert wait_until(lambda: not server.moving, 2.0)
        s = server.stats()
        assert server.alive and s["server_errors"] == 0 and s["client_errors"] == 0
        assert s["dropped_clients"] == n
        # the legitimate client afterwards: its stream and its commands
        with RobotLink("127.0.0.1", server.port, reconnect=False) as link:
            assert link.wait_settled(5.0) and link.protocol == "framed"
            got = collect(link, 5.0, until=lambda r: len(r.lidar) >= 2500)
            assert link.command(1)
            assert wait_until(lambda: link.stats()["acks"]["accepted"] >= 1, 2.0)
        assert len(got.lidar) >= 2500 and (np.diff(got.lidar.t) > 0).all()
        assert server.alive
    print(f"{n} hostile sessions, 0 server deaths; then {len(got.lidar)} samples")


def test_a_client_that_stops_reading_is_dropped_and_the_robot_stopped():
    with _server() as server:
        s = _connect(server.port, rcvbuf=2048)
        s.sendall(proto.encode_ping(1, 0) + proto.encode_discrete_command(2, 0, 1))
        assert wait_until(lambda: server.moving, 2.0)
        t_cmd = server.call(lambda sim: sim.time)
        # it never reads and never sends again: the watchdog stops the robot, then the
        # blocked output drops the client (the robot free for the next one)
        assert wait_until(lambda: not server.moving, 5.0)
        t_stop = server.call(lambda sim: sim.time)
        assert wait_until(lambda: not server.connected, 10.0)
        assert server.stats()["stalled_clients"] == 1
        _reset(s)
        with RobotLink("127.0.0.1", server.port, reconnect=False) as link:
            assert len(collect(link, 3.0, until=lambda r: len(r.lidar) > 500).lidar) > 500
    # stopped by the watchdog, not held until the drop (a generous bound: the machine may be loaded)
    assert t_stop - t_cmd < 2.0


def test_watchdog_stop_lands_at_its_robot_time_while_a_client_hangs():
    with _server(keep=True) as server:
        s = _connect(server.port)
        s.sendall(b"1\n")  # then silence, the connection left open (a peer that vanished)
        assert wait_until(lambda: server.moving, 2.0)
        assert wait_until(lambda: not server.moving, 5.0)
        assert server.connected  # a silent reader keeps its connection (one client at a time)
        s.close()
        assert wait_until(lambda: not server.connected, 2.0)
        c = server.call(lambda sim: Recording.concatenate(server.history).commands)
    assert list(c.code) == [1, 0]
    assert 0.5 <= c.t[1] - c.t[0] <= 0.5 + 0.02  # 500 ms of robot time, within a tick


def test_motion_is_clamped_to_the_protocols_limits():
    with _server(keep=True) as server:
        s = _connect(server.port)
        s.sendall(proto.encode_ping(1, 0) + proto.encode_velocity_command(2, 0, 1e6, 0.0))
        assert wait_until(lambda: server.moving, 2.0)
        p0, t0 = server.call(lambda sim: (sim.pose.copy(), sim.time))
        time.sleep(0.6)
        s.sendall(proto.encode_velocity_command(3, 0, 3e38, 3e38))  # one frame that once killed the server
        time.sleep(0.3)
        p1, t1 = server.call(lambda sim: (sim.pose.copy(), sim.time))
        s.sendall(proto.encode_discrete_command(4, 0, 0))
        assert wait_until(lambda: not server.moving, 2.0)
        assert server.alive
        cmds = server.call(lambda sim: Recording.concatenate(server.history).commands)
        s.close()
    # the wheels never go faster than their top speed: no 27 km in a second
    assert np.hypot(*(p1[:2] - p0[:2])) <= TOP_SPEED * 1.1 * (t1 - t0) + 0.01
    assert (np.abs(cmds.v) <= TOP_SPEED * (1 + 1e-6)).all()
    assert (np.abs(cmds.omega) <= 2 * TOP_SPEED / proto.ROBOT["wheel_base"] * (1 + 1e-6)).all()
    l, r = _core.limit_wheel_speeds(1e6, 0.0)
    assert l == pytest.approx(TOP_SPEED) and r == pytest.approx(TOP_SPEED)


def test_rate_is_bounded_with_a_clear_error():
    sim = load_scenario("thesis-a").simulator(seed=0)
    for bad in (1e9, MAX_RATE * 1.01, 1e-4):
        with pytest.raises(ValueError, match="rate must be in"):
            SimRobotServer(sim, rate=bad)
    with pytest.raises(ValueError, match="watchdog"):
        SimRobotServer(sim, watchdog=1e6)


# ------------------------------------------------------------------ threads
def _hammer(fn, threads=4):
    errors = []

    def run(k):
        try:
            fn(k)
        except Exception as exc:  # reported below
            errors.append(exc)

    ts = [threading.Thread(target=run, args=(k,)) for k in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(60.0)
    assert not any(t.is_alive() for t in ts)
    assert not errors, errors


def _x4_packet(first_deg, n=40):
    from lidarmap._core import encode_x4_packet

    return encode_x4_packet(
        False, 0, int(first_deg * 64) % 23040, int(first_deg * 64 + 64) % 23040, np.full(n, 4000, dtype=np.uint16)
    )


def test_one_x4_decoder_fed_from_four_threads():
    dec = X4Decoder()
    packet = _x4_packet(10.0)
    got = [0] * 4

    def feed(k):
        for _ in range(300):
            got[k] += len(dec.feed(packet * 5))  # whole packets per call: every one decodes
            dec.pending_bytes

    _hammer(feed)
    assert sum(got) == dec.packets == 4 * 300 * 5 and dec.checksum_errors == 0


def test_one_frame_decoder_fed_from_four_threads():
    dec = proto.FrameDecoder()
    blob = b"".join(proto.encode_gyro(i, i, 0.1, 0.2) for i in range(20)) + b"\x00garbage"
    got = [0] * 4

    def feed(k):
        for _ in range(300):
            got[k] += len(dec.feed(blob))
            dec.dropped_bytes

    _hammer(feed)
    assert sum(got) == dec.frames == 4 * 300 * 20 and dec.crc_errors == 0


def test_one_virtual_robot_and_parsers_used_from_four_threads():
    c = _core.VirtualRobotConfig()
    robot = _core.VirtualRobot(c)
    robot.calibrate(np.zeros(5000, dtype=np.int16), 0, 1000)
    parser = CommandLineParser()
    guard = proto.CommandGuard(b"k")
    cmd = proto.encode_discrete_command(1, 0, 1, key=b"k")
    (msg,) = proto.FrameDecoder().feed(cmd)
    empty_i, empty_f = np.zeros(0, dtype=np.int64), np.zeros(0)

    def use(k):
        for i in range(200):
            t = robot.time_us + 1000
            robot.receive(b"1\n" if k % 2 else proto.encode_ping(i, 0), t)
            robot.step(
                t + 1000,
                empty_i,
                empty_f,
                np.zeros(0, dtype=np.uint16),
                np.array([t + 500]),
                np.zeros(1, dtype=np.int16),
                empty_i,
                empty_i,
                empty_i,
            )
            robot.take_output()
            robot.take_motion()
            robot.counters()
            for b in b"3\n":
                parser.push(b)
            guard.check(msg)

    _hammer(use)
    # the threads' bytes interleave ("33\n" lines): the parser stays consistent, nothing crashes
    assert parser.invalid_lines <= 4 * 200 and parser.idle
    c = robot.counters()
    assert c["bytes_received"] == 2 * 200 * 2 + 2 * 200 * 30 and c["pings"] == 2 * 200  # every call whole


def test_decoder_capacity_is_bounded():
    with pytest.raises(ValueError, match="capacity"):
        proto.FrameDecoder(capacity=2**31)
    with pytest.raises(ValueError, match="capacity"):
        _core.FrameDecoder(2**31)  # refused before anything is allocated
    assert proto.FrameDecoder(capacity=proto.MAX_FRAME_SIZE).feed(proto.encode_ping(1, 0))


def test_constants_come_from_the_firmware():
    assert proto.ROBOT["watchdog"] == 0.5
    assert proto.ROBOT["max_wheel_speed"] == pytest.approx(120 * 2 * math.pi / 60 * 0.035, rel=1e-6)
    assert proto.ACK_RESULTS == ("accepted", "missing_tag", "bad_tag", "replay", "invalid", "not_driver")
    assert proto.STATUS_OBSERVER == 0x20
    assert proto.MAX_FRAME_SIZE == proto.MAX_PAYLOAD + proto.FRAME_OVERHEAD == 1046
    assert (proto.STATUS_WATCHDOG_TRIPPED, proto.STATUS_GYRO_CALIBRATING) == (1, 16)
