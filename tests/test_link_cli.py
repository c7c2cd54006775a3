"""The live commands: teleop moving the virtual robot, ``sim-robot`` as a process killed and
restarted under a running link, ``run --serial`` against a pseudo-terminal fed with X4
packets, and live mapping end to end (these need lidarmap.mapper and skip without it)."""

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from _link_helpers import collect, wait_until
from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.link.cli import add_link_commands
from lidarmap.link.teleop import KEY_COMMANDS, curses_keys, key_to_command, teleop
from lidarmap.link.x4serial import X4Serial, open_serial
from lidarmap.log import read_log
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario
from lidarmap.x4 import X4_START_SCAN, X4_STOP
from test_x4 import build_packet, reference_angles


def parse(argv):
    parser = argparse.ArgumentParser(prog="lidarmap")
    add_link_commands(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


# ------------------------------------------------------------------ teleop
def test_key_mapping_is_the_thesis_arrows_and_esc():
    assert {k: key_to_command(k) for k in ("up", "down", "left", "right", "esc", "space")} == {
        "up": 1,
        "down": 2,
        "left": 3,
        "right": 4,
        "esc": 0,
        "space": 0,
    }
    assert key_to_command("x") is None and key_to_command(None) is None
    with pytest.raises(TypeError, match="key"):
        key_to_command(27)
    assert set(KEY_COMMANDS.values()) == {0, 1, 2, 3, 4}


def test_curses_key_source_names_the_keys():
    import curses

    class Screen:
        def __init__(self, codes):
            self.codes = list(codes)

        def keypad(self, flag):
            pass

        def timeout(self, ms):
            self.ms = ms

        def getch(self):
            return self.codes.pop(0)

    screen = Screen([curses.KEY_UP, -1, curses.KEY_LEFT, 27, ord(" "), ord("q"), curses.KEY_DOWN, curses.KEY_RIGHT])
    keys = curses_keys(screen, period=0.1)
    assert [next(keys) for _ in range(8)] == ["up", None, "left", "esc", "space", "q", "down", "right"]
    assert screen.ms == 100


def test_teleop_keys_move_the_virtual_robot_as_commanded():
    poses = {}
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol="framed", keep=True) as server:

        def keys():
            for key, hold in (("up", 0.6), ("left", 0.4), ("esc", 0.3)):
                poses[key] = server.pose()
                yield key
                for _ in range(int(hold / 0.05)):
                    time.sleep(0.05)
                    yield None
            poses["end"] = server.pose()
            yield "q"
            yield "up"  # never read: q ended the loop

        with RobotLink("127.0.0.1", server.port) as link:
            sent = teleop(link, keys())

            def commands_applied():
                return server.call(lambda s: len(Recording.concatenate(server.history).commands))

            assert wait_until(lambda: commands_applied() >= 4, 1.0)
        codes = list(Recording.concatenate(server.history).commands.code)
    assert sent == 3 and codes == [1, 3, 0, 0]  # the three keys, then the stop on the way out
    # the motion between the commands, on the robot's clock (the keys' wall-clock holds
    # stretch on a loaded machine; the simulator's record does not)
    rec = Recording.concatenate(server.history)
    t_up, t_left, t_esc = rec.commands.t[:3]
    x, y = np.interp([t_up, t_left], rec.truth.t, rec.truth.x), np.interp([t_up, t_left], rec.truth.t, rec.truth.y)
    theta = np.unwrap(rec.truth.theta)
    forward, drift = x[1] - x[0], y[1] - y[0]
    assert 0.4398 * (t_left - t_up - 0.1) < forward < 0.4398 * (t_left - t_up) * 1.05 and abs(drift) < 0.02
    turned = np.interp(t_esc, rec.truth.t, theta) - np.interp(t_left, rec.truth.t, theta)
    assert 6.516 * (t_esc - t_left - 0.1) < turned < 6.516 * (t_esc - t_left) * 1.05  # counter-clockwise: left
    assert np.hypot(*(poses["end"][:2] - poses["esc"][:2])) < 0.01  # Esc stopped it


def test_teleop_sends_a_stop_when_interrupted():
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol="framed") as server:

        def keys():
            yield "down"
            time.sleep(0.2)
            raise KeyboardInterrupt

        with RobotLink("127.0.0.1", server.port) as link:
            with pytest.raises(KeyboardInterrupt):
                teleop(link, keys())
            assert wait_until(lambda: not server.moving, 0.5)
            assert server.stats()["watchdog_trips"] == 0  # stopped by the command, not the watchdog


def test_teleop_command_needs_a_terminal(capsys, monkeypatch):
    monkeypatch.setattr(sys.stdin, "isatty", lambda: False, raising=False)
    args = parse(["teleop", "--connect", "127.0.0.1:9"])
    assert args.func(args) == 2
    assert "needs a terminal" in capsys.readouterr().err


def test_a_key_with_the_text_protocol_is_refused_before_connecting(capsys, tmp_path):
    pytest.importorskip("lidarmap.mapper")
    args = parse(["run", "--connect", "127.0.0.1:9", "--protocol", "text", "--key", "k", "--out", str(tmp_path)])
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("lidarmap run: error: ") and err.count("\n") == 1
    assert "framed protocol" in err and "cannot connect" not in err


# ------------------------------------------------------------------ sim-robot as a process
def _start_sim_robot(port, *extra):
    proc = subprocess.Popen(
        [sys.executable, "-m", "lidarmap.link", "sim-robot", "--scenario", "thesis-a", "--port", str(port), *extra],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    m = re.search(r"on 127\.0\.0\.1:(\d+)", line)
    assert m, f"unexpected first line {line!r}"
    return proc, int(m.group(1))


def test_sim_robot_process_killed_and_restarted_mid_run():
    proc, port = _start_sim_robot(0)
    second = None
    try:
        with RobotLink("127.0.0.1", port, backoff=(0.05, 0.5)) as link:
            before = collect(link, 3.0, until=lambda r: len(r.lidar) > 1000)
            proc.kill()  # no clean shutdown
            proc.wait(5)
            assert wait_until(lambda: not link.connected, 2.0)
            second, port2 = _start_sim_robot(port)
            assert port2 == port
            assert wait_until(lambda: link.connected, 5.0)
            after = collect(link, 3.0, until=lambda r: len(r.lidar) > 1000)
            s = link.stats()
        assert len(before.lidar) > 1000 and len(after.lidar) > 1000
        assert s["reconnects"] == 1 and s["disconnects"] >= 1
        got = Recording.concatenate([before, after])
        assert (np.diff(got.lidar.t) > 0).all()  # the restarted robot's clock is shifted on
        second.send_signal(signal.SIGTERM)  # clean shutdown
        assert second.wait(5) == 0
    finally:
        for p in (proc, second):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(5)


def test_sim_robot_refuses_a_bad_scenario(capsys):
    args = parse(["sim-robot", "--scenario", "no-such-scenario", "--port", "0"])
    assert args.func(args) == 1
    assert "no scenario named" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse(["sim-robot", "--scenario", "thesis-a", "--port", "70000"])
    with pytest.raises(SystemExit):
        parse(["run", "--connect", "nohostport", "--out", "x"])
    args = parse(["sim-robot", "--scenario", "thesis-a", "--port", "0", "--rate", "1e9"])
    assert args.func(args) == 1  # refused before the port opens, not a server that dies
    assert "rate must be in [0.01, 20.0]" in capsys.readouterr().err


# ------------------------------------------------------------------ the X4 on a serial port
def _x4_revolutions(count, packets=10, samples=40, seed=0):
    """Packets of ``count`` revolutions (a zero packet first in each) and their reference
    angles (rad, the X4's clockwise frame) and ranges (m)."""
    rng = np.random.default_rng(seed)
    data, angles, ranges = [], [], []
    for _ in range(count):
        data.append(build_packet(0xA1, 0.0, 0.0, [500.0]))  # zero packet: 8 Hz
        angles.append(reference_angles(0.0, 0.0, [500.0]))
        ranges.append([0.5])
        for k in range(packets):
            fsa, lsa = k * 36.0 + 0.5, k * 36.0 + 35.5
            d = np.round(rng.uniform(200, 3000, samples) * 4) / 4 * (rng.random(samples) > 0.1)
            data.append(build_packet(0x00, fsa, lsa, d))
            angles.append(reference_angles(fsa, lsa, d))
            ranges.append(d / 1000.0)
    return data, np.concatenate(angles), np.concatenate(ranges)


class Pty:
    """A pseudo-terminal: the X4 side writes to ``master``, the program opens ``path``."""

    def __init__(self):
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)

    def read_command(self, timeout=2.0):
        import select

        ready, _, _ = select.select([self.master], [], [], timeout)
        return os.read(self.master, 64) if ready else b""

    def close(self):
        os.close(self.master)
        os.close(self._slave)


def _feed_x4(pty, packets, garbage=b""):
    """Wait for the start command, then send the packets (and some garbage) like an X4."""
    cmd = pty.read_command()
    for i, p in enumerate(packets):
        os.write(pty.master, p + (garbage if i % 5 == 2 else b""))
    return cmd


def test_x4_serial_source_decodes_packets_from_a_pty(tmp_path):
    pytest.importorskip("serial")
    packets, angles, ranges = _x4_revolutions(5)
    pty = Pty()
    try:
        started = {}
        feeder = threading.Thread(target=lambda: started.update(cmd=_feed_x4(pty, packets, b"\x00\xaa\x13")))
        feeder.start()
        with X4Serial(pty.path, record=tmp_path / "x4.lmlog") as lidar:
            got = collect(lidar, 5.0, until=lambda r: len(r.lidar) >= len(angles))
            feeder.join(2.0)
            stats = lidar.stats()
        stop = pty.read_command(1.0)
        got = Recording.concatenate([got, lidar.poll()])
    finally:
        pty.close()
    assert started["cmd"] == X4_START_SCAN and stop.endswith(X4_STOP)
    assert len(got.lidar) == len(angles)
    # bearings counter-clockwise: the X4's clockwise angles negated
    err = np.angle(np.exp(1j * (got.lidar.angle + angles)))
    assert np.max(np.abs(err)) < 1e-9
    np.testing.assert_allclose(got.lidar.range, ranges, atol=1e-12)
    np.testing.assert_array_equal(got.lidar.quality, np.where(ranges > 0, 255, 0))
    assert (np.diff(got.lidar.t) > 0).all()
    assert stats["packets"] == len(packets) and stats["revolutions"] == 5 and stats["scan_rate"] == 8.0
    assert stats["dropped_bytes"] >= 3 * (len(packets) // 5)
    assert read_log(tmp_path / "x4.lmlog").equals(got, meta=False)


def test_bad_sample_rate_is_refused_before_the_port_is_opened():
    for bad, error in ((0.0, ValueError), (float("inf"), ValueError), ("5000", TypeError)):
        with pytest.raises(error, match="sample_rate"):
            X4Serial("/dev/no-such-port", sample_rate=bad)


def test_missing_pyserial_is_a_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(ImportError, match=r"pip install 'lidarmap\[serial\]'"):
        open_serial("/dev/ttyUSB0")


# ------------------------------------------------------------------ live mapping (needs the mapper)
def _known_cells(mapper):
    return int((mapper.grid.log_odds != 0).sum())


@pytest.mark.parametrize("protocol", ["framed", "text"])
def test_run_connect_maps_the_virtual_robot(tmp_path, protocol):
    pytest.importorskip("lidarmap.mapper")
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol=protocol) as server:
        out, log = tmp_path / "out", tmp_path / "run.lmlog"
        args = parse(
            [
                "run",
                "--connect",
                f"127.0.0.1:{server.port}",
                "--no-window",
                "--duration",
                "2.5",
                "--out",
                str(out),
                "--record",
                str(log),
            ]
        )
        assert args.func(args) == 0
    for name in ("map.pgm", "map.yaml", "map.png", "config.yaml"):
        assert (out / name).is_file(), name
    rec = read_log(log)
    assert rec.meta["log_complete"] and len(rec.lidar) > 1000
    from lidarmap.grid import OccupancyGrid

    grid = OccupancyGrid.load(out / "map.yaml")
    assert (grid.probability() > 0.6).sum() > 5  # the boards are in the map


def test_map_keeps_growing_across_a_reconnection():
    pytest.importorskip("lidarmap.mapper")
    from lidarmap.config import MapperConfig
    from lidarmap.mapper import Mapper

    def drive(link, mapper, seconds):
        link.command(1)  # forward along the boards
        revolutions, deadline = 0, time.monotonic() + seconds
        while time.monotonic() < deadline:
            revolutions += mapper.feed(link.poll(0.1))
        return revolutions

    sim = load_scenario("thesis-a").simulator(seed=0)
    first = SimRobotServer(sim, protocol="framed").start()
    port = first.port
    mapper = Mapper(MapperConfig.preset("default"), start=(0.0, 0.0, 0.0))
    with RobotLink("127.0.0.1", port, backoff=(0.05, 0.2)) as link:
        assert drive(link, mapper, 1.0) >= 5
        known_before = _known_cells(mapper)
        first.stop()  # the robot stops (the link has gone)
        assert wait_until(lambda: not link.connected, 1.0)
        second = SimRobotServer(sim, port=port, protocol="framed").start()
        assert wait_until(lambda: link.connected, 3.0)
        assert drive(link, mapper, 1.0) >= 5
        link.stop()
        second.stop()
    mapper.finish()
    assert _known_cells(mapper) > known_before
    assert sim.pose[0] > 0.6  # it drove on after the reconnection


def test_run_serial_maps_from_a_pty(tmp_path, capsys):
    pytest.importorskip("serial")
    pytest.importorskip("lidarmap.mapper")
    packets, angles, ranges = _x4_revolutions(16)
    pty = Pty()
    try:
        feeder = threading.Thread(target=_feed_x4, args=(pty, packets), daemon=True)
        feeder.start()
        out, log = tmp_path / "out", tmp_path / "x4.lmlog"
        args = parse(
            ["run", "--serial", pty.path, "--no-window", "--duration", "1.5", "--out", str(out), "--record", str(log)]
        )
        assert args.func(args) == 0
        feeder.join(2.0)
    finally:
        pty.close()
    assert (out / "map.pgm").is_file() and list(out.glob("trajectory_*.tum"))
    # every sample the X4 sent reached the mapper and the log, as sent
    assert f" {len(angles)} samples in " in capsys.readouterr().out
    rec = read_log(log)
    np.testing.assert_allclose(rec.lidar.range, ranges, atol=1e-12)
    assert np.max(np.abs(np.angle(np.exp(1j * (rec.lidar.angle + angles))))) < 1e-9


def test_map_live_maps_the_chunks_as_one_feed_would_and_draws_them():
    pytest.importorskip("lidarmap.mapper")
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from lidarmap.config import MapperConfig
    from lidarmap.link.live import LiveView, map_live
    from lidarmap.mapper import Mapper

    rec = load_scenario("thesis-a").simulator(seed=0).advance(3.0)
    chunks = [rec.between(t, t + 0.25) for t in np.arange(0.0, 3.0, 0.25)]

    class Source:  # a live source whose user presses Ctrl-C once it has sent everything
        def poll(self, timeout):
            if not chunks:
                raise KeyboardInterrupt
            return chunks.pop(0)

    mapper = Mapper(MapperConfig.preset("default"), start=(0.0, 0.0, 0.0))
    view = LiveView(mapper)
    try:
        summary = map_live(Source(), mapper, view=view, poll_timeout=0.0)
        assert view.open and len(view.ax.images) == 1
        assert view.ax.images[0].get_array().size > 0
    finally:
        plt.close(view.fig)
    reference = Mapper(MapperConfig.preset("default"), start=(0.0, 0.0, 0.0))
    revolutions = reference.feed(rec.between(0.0, 3.0)) + reference.finish()
    reference.close_loops()
    assert summary["interrupted"] and summary["chunks"] == 12
    assert summary["lidar_samples"] == len(rec.between(0.0, 3.0).lidar)
    assert summary["revolutions"] == revolutions >= 10
    # the same map and trajectory as one feed of the whole run (up to summation order)
    np.testing.assert_allclose(mapper.grid.log_odds, reference.grid.log_odds, atol=1e-9)
    np.testing.assert_allclose(mapper.corrected, reference.corrected, atol=1e-9)
