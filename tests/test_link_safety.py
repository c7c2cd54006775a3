"""Safety and access over loopback sockets: the virtual robot's 500 ms watchdog, heartbeats,
the pre-shared key (wrong keys and replays refused, a stop always obeyed), and reconnection
with back-off after the server goes away."""

import socket
import time

import numpy as np
import pytest

from _link_helpers import collect, wait_until
from lidarmap import protocol as proto
from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario

FORWARD = 0.4398  # m/s, the thesis robot's command 1 (120 RPM, r = 35 mm)


def _server(protocol="framed", **kw):
    return SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol=protocol, **kw)


class RawClient:
    """A bare TCP client that sends frames by hand and reads what comes back."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.decoder = proto.FrameDecoder()
        self.messages = []

    def send(self, data):
        self.sock.sendall(data)

    def read(self, seconds):
        deadline = time.monotonic() + seconds
        self.sock.settimeout(0.05)
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            if not data:
                break
            # text lines come before the switch to frames; the decoder counts them as garbage
            self.messages += self.decoder.feed(data)
        return self.messages

    def acks(self):
        return [(m.acked_seq, m.result) for m in self.messages if isinstance(m, proto.CommandAck)]

    def close(self):
        self.sock.close()


# ------------------------------------------------------------------ watchdog and heartbeats
def test_watchdog_stops_the_robot_when_the_client_goes_silent():
    with _server("text", keep=True) as server:
        client = RawClient(server.port)
        p0 = server.pose()
        client.send(b"1\n")  # the thesis's way: one line, then silence
        assert wait_until(lambda: server.moving, 2.0)
        assert wait_until(lambda: not server.moving, 5.0)
        time.sleep(0.3)  # the motors' lag dies out (50 ms time constant)
        p1 = server.pose()
        time.sleep(0.3)
        p2 = server.pose()
        trips = server.stats()["watchdog_trips"]
        commands = server.call(lambda s: Recording.concatenate(server.history).commands)
        client.close()
    # on the robot's clock (the simulator's): the UNO's watchdog stopped it 500 ms after the
    # line, within one server tick, however loaded the machine
    assert list(commands.code) == [1, 0] and trips == 1
    tripped_after = commands.t[1] - commands.t[0]
    assert 0.5 <= tripped_after <= 0.52
    travelled = p1[0] - p0[0]
    assert FORWARD * 0.5 * 0.75 < travelled < FORWARD * 0.6  # about 0.5 s of forward motion
    assert np.hypot(*(p2[:2] - p1[:2])) < 1e-3  # then standing still


def test_heartbeats_keep_the_robot_moving_and_do_not_restart_it():
    with _server("framed") as server:
        with RobotLink("127.0.0.1", server.port) as link:
            assert link.wait_settled(1.0) and link.protocol == "framed"
            assert link.command(1)
            assert wait_until(lambda: server.moving, 2.0)
            p0, t0 = server.call(lambda s: (s.pose.copy(), s.time))
            beats0, w0 = server.stats()["heartbeats"], time.monotonic()
            time.sleep(1.5)
            p1, t1 = server.call(lambda s: (s.pose.copy(), s.time))
            beats, wall = server.stats()["heartbeats"] - beats0, time.monotonic() - w0
            assert server.moving and server.stats()["watchdog_trips"] == 0
            # the link goes silent (no heartbeats): the watchdog stops the robot
            link._heartbeat = lambda: None
            assert wait_until(lambda: not server.moving, 3.0)
            assert server.stats()["watchdog_trips"] == 1
            status = collect(link, 3.0, until=lambda r: link.status is not None and link.status.watchdog_tripped)
            assert link.status.watchdog_tripped
        # full speed all the while, measured on the robot's clock (not the test's sleep)
        travelled = p1[0] - p0[0]
        assert FORWARD * (t1 - t0) * 0.85 < travelled < FORWARD * (t1 - t0) * 1.05
        # heartbeats every 100 ms: never fewer than one per watchdog period (else it would
        # have tripped), never more than one per 100 ms; counted over the real elapsed time
        assert wall / 0.5 - 1 <= beats <= wall / 0.1 + 2
        assert len(status.lidar) > 0
    # a heartbeat after the trip does not restart the robot; a new command does
    with _server("framed") as server:
        c = RawClient(server.port)
        c.send(proto.encode_discrete_command(1, 0, 1))
        assert wait_until(lambda: server.moving, 3.0)
        assert wait_until(lambda: not server.moving, 1.5)
        c.send(proto.encode_heartbeat(2, 0))
        time.sleep(0.1)
        assert not server.moving
        c.send(proto.encode_discrete_command(3, 0, 4))
        assert wait_until(lambda: server.moving, 3.0)
        c.close()
        assert wait_until(lambda: not server.moving, 3.0)  # and a disconnection stops it at once


# ------------------------------------------------------------------ pre-shared key
def test_wrong_or_missing_key_is_refused_and_the_robot_stays():
    with _server("framed", key="secret") as server:
        for key, result in ((b"wrong", "bad_tag"), (None, "missing_tag")):
            p0 = server.pose()
            with RobotLink("127.0.0.1", server.port, key=key) as link:
                assert link.wait_settled(3.0) and link.command(1)
                assert wait_until(lambda: link.stats()["acks"][result] >= 1, 3.0)
                time.sleep(0.3)
                assert not server.moving
                assert link.stats()["acks"]["accepted"] == 0
            assert np.hypot(*(server.pose()[:2] - p0[:2])) < 1e-6
        refused = server.stats()["auth_failures"]
        assert refused >= 2
        # text motion lines carry no tag: ignored
        c = RawClient(server.port)
        c.send(b"1\n")
        time.sleep(0.2)
        assert not server.moving and server.stats()["ignored_text_commands"] == 1
        c.close()


def test_right_key_drives_and_keeps_driving():
    with _server("framed", key="secret") as server:
        with RobotLink("127.0.0.1", server.port, key="secret") as link:
            p0 = server.pose()
            assert link.command(1)
            time.sleep(1.0)
            assert server.moving
            s, sent = server.stats(), link.stats()["heartbeats_sent"]
            # every tagged heartbeat the link sent was accepted (one may still be on its way)
            assert s["commands_refused"] == 0 and s["auth_failures"] == 0
            assert sent >= 1 and sent - 1 <= s["heartbeats"] <= sent
            link.stop()
            assert wait_until(lambda: not server.moving, 3.0)
        assert server.pose()[0] - p0[0] > FORWARD * 0.8
        # a second session with the same key starts above the first one's numbers, or catches up
        with RobotLink("127.0.0.1", server.port, key="secret") as link:
            assert link.command(4)
            assert wait_until(lambda: server.moving, 3.0)
            assert wait_until(lambda: link.stats()["acks"]["accepted"] >= 1, 3.0)


def test_replayed_sequence_numbers_are_refused_but_a_stop_is_obeyed():
    key = b"secret"
    with _server("framed", key=key) as server:
        c = RawClient(server.port)
        forward = proto.encode_discrete_command(100, 0, 1, key=key)
        c.send(proto.encode_ping(1, 0))
        c.send(forward)
        assert wait_until(lambda: server.moving, 3.0)
        c.send(proto.encode_discrete_command(101, 0, 0, key=key))
        assert wait_until(lambda: not server.moving, 3.0)
        c.send(forward)  # recorded and sent again
        c.send(proto.encode_velocity_command(99, 0, 0.2, 0.0, key=key))  # an older number
        c.read(0.3)
        assert not server.moving
        assert c.acks()[-2:] == [(100, "replay"), (99, "replay")]
        c.send(proto.encode_discrete_command(102, 0, 1, key=key))
        assert wait_until(lambda: server.moving, 3.0)
        c.send(proto.encode_discrete_command(5, 0, 0))  # untagged and old, but a stop
        assert wait_until(lambda: not server.moving, 3.0)
        c.read(0.2)
        assert c.acks()[-1] == (5, "missing_tag")
        c.close()


def test_a_session_below_the_robots_last_number_catches_up(monkeypatch):
    from lidarmap.link import client as client_module

    key = b"secret"
    with _server("framed", key=key) as server:
        c = RawClient(server.port)
        c.send(proto.encode_ping(1, 0) + proto.encode_discrete_command(5_000_000, 0, 0, key=key))
        c.read(0.2)
        assert c.acks() == [(5_000_000, "accepted")]
        c.close()
        # a host whose numbers start far below what the robot has accepted (it did not reboot)
        monkeypatch.setattr(client_module, "initial_seq", lambda: 1)
        with RobotLink("127.0.0.1", server.port, key=key) as link:
            assert link.command(1)
            assert wait_until(lambda: server.moving, 5.0)  # refused as a replay, then sent again higher up
            s = link.stats()
        assert s["acks"]["replay"] >= 1 and 1 <= s["replay_jumps"] <= 16


# ------------------------------------------------------------------ reconnection
def test_server_restarted_mid_run_the_link_reconnects_and_loses_nothing():
    sim = load_scenario("thesis-a").simulator(seed=3)
    first = SimRobotServer(sim, protocol="framed", keep=True).start()
    port = first.port
    with RobotLink("127.0.0.1", port, backoff=(0.05, 1.0)) as link:
        before = collect(link, 2.0, until=lambda r: len(r.lidar) > 2500)
        first.stop()
        assert wait_until(lambda: not link.connected, 1.0)
        down = collect(link, 0.6)  # what was in flight, then nothing while the robot is away
        failed = link.stats()["failed_attempts"]
        second = SimRobotServer(sim, port=port, protocol="framed", keep=True).start()
        t_up = time.monotonic()
        assert wait_until(lambda: link.connected, 3.0)
        after = collect(link, 2.0, until=lambda r: len(r.lidar) > 2500)
        reconnect_time = link.last_reconnect_time
        s = link.stats()
        second.stop()
    got = Recording.concatenate([before, down, after])
    truth = Recording.concatenate(first.history + second.history)
    assert s["reconnects"] == 1 and s["disconnects"] >= 1
    assert 2 <= failed <= 5  # attempts 0.05, 0.1, 0.2, 0.4 s apart: exponential back-off
    assert (np.diff(got.lidar.t) > 0).all()
    # every sample the first server sent after the link connected arrived
    t_first_part = Recording.concatenate([before, down]).lidar.t
    sent = truth.lidar.t[(truth.lidar.t >= t_first_part[0]) & (truth.lidar.t <= t_first_part[-1])]
    np.testing.assert_allclose(t_first_part, sent, atol=1e-6)
    assert len(after.lidar) > 2500
    assert reconnect_time < 1.5 and time.monotonic() - t_up < 5
    print(f"reconnected {reconnect_time:.3f} s after the drop ({failed} failed attempts while the robot was away)")


def test_rebooted_robot_clock_is_shifted_so_times_keep_increasing():
    first = SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol="framed").start()
    port = first.port
    with RobotLink("127.0.0.1", port, backoff=(0.05, 0.2)) as link:
        time.sleep(1.0)  # the first robot's clock reaches 1 s
        before = collect(link, 0.3)
        first.stop()
        assert wait_until(lambda: not link.connected, 1.0)
        # a new simulator: the robot's clock starts again at 0
        second = SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=port, protocol="framed").start()
        assert wait_until(lambda: link.connected, 3.0)
        after = collect(link, 1.0, until=lambda r: len(r.lidar) > 1000)
        second.stop()
    got = Recording.concatenate([before, after])
    assert (np.diff(got.lidar.t) > 0).all() and (np.diff(got.gyro.t) > 0).all()
    gap = after.lidar.t[0] - before.lidar.t[-1]
    assert 0 < gap < 1.0


def test_text_link_reconnects_and_stays_text():
    sim = load_scenario("thesis-b").simulator(seed=0)
    first = SimRobotServer(sim, protocol="text").start()
    port = first.port
    with RobotLink("127.0.0.1", port, detect_timeout=0.2) as link:
        before = collect(link, 1.0, until=lambda r: len(r.lidar) > 500)
        first.stop()
        assert wait_until(lambda: not link.connected, 1.0)
        second = SimRobotServer(sim, port=port, protocol="text").start()
        assert wait_until(lambda: link.connected, 3.0)
        assert link.protocol == "text"  # no PING this time: the time base is the host's
        after = collect(link, 1.0, until=lambda r: len(r.lidar) > 500)
        second.stop()
    assert len(before.lidar) > 500 and len(after.lidar) > 500
    assert after.lidar.t[0] > before.lidar.t[-1]


def test_reconnect_off_ends_the_link_when_the_robot_goes():
    with _server("framed") as server:
        link = RobotLink("127.0.0.1", server.port, reconnect=False)
        collect(link, 0.3)
        server.drop_client()
        assert wait_until(lambda: not link._thread.is_alive(), 2.0)
        assert not link.connected and not link.command(1)
        link.close()
        with pytest.raises(ConnectionError, match="closed"):
            link.command(1)
