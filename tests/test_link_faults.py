"""Faults end cleanly: a robot that cannot be reached, goes away, or serves someone else;
SIGTERM. The limits are generous (a loaded machine passes); the figures the targets name
are measured by the same runs and printed."""

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from lidarmap.cli import build_parser
from lidarmap.errors import LinkError, RobotUnreachable
from lidarmap.io.lmlog import read_log
from lidarmap.link import LinkClosed, RobotLink, SimRobotServer
from lidarmap.sim import load_scenario

from _link_helpers import wait_until


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_robot_that_is_not_there_is_a_link_error():
    port = _free_port()
    with pytest.raises(RobotUnreachable, match=f"cannot connect to the robot at 127.0.0.1:{port}") as info:
        RobotLink("127.0.0.1", port, connect_timeout=2.0)
    assert isinstance(info.value, LinkError) and isinstance(info.value, ConnectionError)
    assert issubclass(LinkClosed, LinkError)


def test_a_closed_link_refuses_commands_with_a_link_error():
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0) as server:
        link = RobotLink("127.0.0.1", server.port)
        link.close()
        with pytest.raises(LinkError, match="closed"):
            link.command(1)


def _run_in_thread(argv):
    args = build_parser().parse_args(argv)
    result = {}
    thread = threading.Thread(target=lambda: result.update(rc=args.func(args)), daemon=True)
    thread.start()
    return thread, result


def test_run_gives_up_on_a_robot_that_went_away_and_saves(tmp_path, capsys):
    out, log = tmp_path / "out", tmp_path / "live.lmlog"
    server = SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0).start()
    thread, result = _run_in_thread(
        [
            "run",
            "--connect",
            f"127.0.0.1:{server.port}",
            "--record",
            str(log),
            "--out",
            str(out),
            "--no-window",
            "--give-up",
            "2",
        ]
    )
    try:
        assert wait_until(lambda: server.stats()["bytes_sent"] > 200_000, 30.0)  # a few revolutions
    finally:
        server.stop()
    gone = time.monotonic()
    thread.join(60.0)
    took = time.monotonic() - gone
    with capsys.disabled():
        print(f"\nrobot gone -> run saved and exited in {took:.2f} s (--give-up 2)")
    assert not thread.is_alive() and result["rc"] == 2
    assert took < 2.0 + 15.0  # the target is give-up + 2 s; a loaded machine gets slack
    err = capsys.readouterr().err
    assert "the robot is gone: reconnecting; giving up after 2 s" in err
    assert re.search(r"lidarmap run: error: the robot has been gone for \d+ s .*gave up; outputs saved", err)
    assert (out / "map.pgm").is_file() and (out / "trajectory_corrected.tum").is_file()
    assert read_log(log).meta["log_complete"]


def test_run_on_a_busy_robot_names_the_driver_and_saves_nothing(tmp_path, capsys):
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0) as server:
        links = [RobotLink("127.0.0.1", server.port) for _ in range(4)]  # every slot of the robot
        try:
            assert wait_until(lambda: all(link.stats()["lidar_samples"] > 0 for link in links), 20.0)
            assert links[2].command(3)  # the first motion command: this client drives
            assert wait_until(lambda: server.driver is not None, 10.0)
            driver = server.driver
            thread, result = _run_in_thread(
                [
                    "run",
                    "--connect",
                    f"127.0.0.1:{server.port}",
                    "--out",
                    str(tmp_path / "out"),
                    "--no-window",
                    "--give-up",
                    "5",
                ]
            )
            thread.join(60.0)
        finally:
            for link in links:
                link.close()
    assert not thread.is_alive() and result["rc"] == 2
    err = capsys.readouterr().err
    assert err.count("lidarmap run: error:") == 1 and f"BUSY robot held by {driver}" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM")
def test_sigterm_saves_the_outputs_and_the_recording(tmp_path):
    out, log = tmp_path / "out", tmp_path / "live.lmlog"
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0) as server:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lidarmap",
                "run",
                "--connect",
                f"127.0.0.1:{server.port}",
                "--record",
                str(log),
                "--out",
                str(out),
                "--no-window",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert wait_until(lambda: log.exists() and log.stat().st_size > 300_000, 60.0, period=0.1)
            proc.send_signal(signal.SIGTERM)
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(5)
    assert proc.returncode == 0, stderr
    assert "outputs in" in stdout and (out / "map.pgm").is_file() and (out / "map.yaml").is_file()
    rec = read_log(log)
    assert rec.meta["log_complete"] and len(rec.lidar) > 1000
    assert os.path.getsize(out / "trajectory_corrected.tum") > 0
