"""The Rerun viewer: ``--viewer rerun --save-rrd F`` writes what the module promises, read back
with rerun's own RRD reader; without rerun-sdk the default window stays and rerun gives the hint."""

from __future__ import annotations

import sys
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from lidarmap.cli import main

HINT = "lidarmap demo: error: the Rerun viewer needs the rerun-sdk package: pip install 'lidarmap[viewer]'"


def _block_rerun(monkeypatch):
    for name in [k for k in sys.modules if k == "rerun" or k.startswith("rerun.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rerun", None)


def test_save_rrd_holds_scans_map_trajectories_and_covariance(tmp_path, capsys):
    pytest.importorskip("rerun", reason="rerun-sdk is the extra 'viewer'")
    from rerun.chunk import RrdReader

    rrd = tmp_path / "run.rrd"
    assert (
        main(
            [
                "demo",
                "--scenario",
                "thesis-a",
                "--out",
                str(tmp_path / "o"),
                "--no-window",
                "--viewer",
                "rerun",
                "--save-rrd",
                str(rrd),
            ]
        )
        == 0
    )
    assert f"wrote {rrd}" in capsys.readouterr().out
    rows, timelines = Counter(), set()
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] += chunk.num_rows
        timelines |= set(chunk.timeline_names)
    poses = len(np.loadtxt(tmp_path / "o" / "trajectory_corrected.tum"))
    for entity in ("/world/scan", "/world/robot", "/ekf/sigma_x", "/ekf/sigma_y", "/ekf/sigma_theta"):
        assert rows[entity] == poses, entity
    for entity in (
        "/world/map",
        "/world/trajectory/predicted",
        "/world/trajectory/corrected",
        "/world/trajectory/groundtruth",
    ):
        assert rows[entity] == 1, entity
    assert "time" in timelines


@pytest.mark.parametrize("keyframes", ["keyframes.revolutions", "_keyframe_revolution"])
def test_loop_edges_join_the_closures_keyframes(keyframes):
    from lidarmap.viz.rerun import _log_loops

    logged = []
    rr = SimpleNamespace(
        LineStrips2D=lambda strips, colors: strips,
        log=lambda path, value, static=False: logged.append((path, value, static)),
    )
    opt = np.column_stack([np.arange(12.0), np.arange(12.0), np.zeros(12), np.zeros(12)])
    m = SimpleNamespace(loop_result=SimpleNamespace(closures=[SimpleNamespace(old=0, new=2)]), optimized=opt)
    if keyframes == "_keyframe_revolution":
        m._keyframe_revolution = [1, 5, 10]
    else:
        m.keyframes = SimpleNamespace(revolutions=[1, 5, 10])
    _log_loops(rr, m)
    ((path, strips, static),) = logged
    assert path == "world/loops" and static
    np.testing.assert_array_equal(strips, [[[1.0, 0.0], [10.0, 0.0]]])


def test_without_rerun_the_default_window_stays_and_rerun_gives_the_hint(tmp_path, monkeypatch, capsys):
    _block_rerun(monkeypatch)
    assert (
        main(["demo", "--scenario", "thesis-b", "--out", str(tmp_path / "o"), "--no-window", "--viewer", "rerun"]) == 2
    )
    assert capsys.readouterr().err.splitlines() == [HINT]
    assert main(["demo", "--scenario", "thesis-b", "--out", str(tmp_path / "o"), "--no-window"]) == 0


def test_run_saves_the_live_run_for_rerun(tmp_path):
    """`lidarmap run --viewer rerun --save-rrd F` against the virtual robot: trajectories and covariance."""
    pytest.importorskip("rerun", reason="rerun-sdk is the extra 'viewer'")
    from rerun.chunk import RrdReader

    from lidarmap.link import SimRobotServer
    from lidarmap.sim import load_scenario

    rrd = tmp_path / "live.rrd"
    with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), protocol="framed") as server:
        assert (
            main(
                [
                    "run",
                    "--connect",
                    f"127.0.0.1:{server.port}",
                    "--no-window",
                    "--duration",
                    "2.5",
                    "--out",
                    str(tmp_path / "out"),
                    "--viewer",
                    "rerun",
                    "--save-rrd",
                    str(rrd),
                ]
            )
            == 0
        )
    entities = {chunk.entity_path for chunk in RrdReader(rrd).stream()}
    assert {"/world/trajectory/corrected", "/ekf/sigma_x", "/world/map"} <= entities


def test_a_live_run_without_its_revolutions_shows_the_keyframes_scans(tmp_path):
    """``run`` without --record has no revolutions to show: the keyframes' scans stand in,
    each at its revolution's corrected pose."""
    pytest.importorskip("rerun", reason="rerun-sdk is the extra 'viewer'")
    from rerun.chunk import RrdReader

    from lidarmap.mapping.pipeline import MappingRun, run_scenario
    from lidarmap.viz.rerun import log_run

    m = run_scenario("thesis-a").mapper
    rrd = log_run(MappingRun(m), save=str(tmp_path / "live.rrd"), spawn=False)
    rows = Counter()
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] += chunk.num_rows
    assert len(m.keyframes) > 0
    assert rows["/world/scan"] == len(m.keyframes) and rows["/world/robot"] == len(m.corrected)


def test_a_run_is_logged_live_as_it_maps(tmp_path):
    """``run --viewer rerun``: poses and covariance of every revolution, each keyframe's scan
    and the map while it maps, then the end of the run in the same file."""
    pytest.importorskip("rerun", reason="rerun-sdk is the extra 'viewer'")
    from rerun.chunk import RrdReader

    from lidarmap import Mapper
    from lidarmap.mapping.pipeline import MappingRun
    from lidarmap.sim import load_scenario
    from lidarmap.viz.rerun import LiveRerun

    sc = load_scenario("thesis-a")
    rec = sc.run(seed=0)
    m = Mapper(start=sc.start)
    live = LiveRerun(m, save=str(tmp_path / "live.rrd"), interval=0.0, map_interval=0.0)
    for a in np.arange(rec.start_time, rec.start_time + rec.duration, 0.5):
        m.feed(rec.between(a, a + 0.5))
        live.update()
    m.finish()
    m.close_loops()
    rrd = live.finish(MappingRun(m))
    rows = Counter()
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] += chunk.num_rows
    assert rows["/world/robot"] == len(m.corrected) == rows["/ekf/sigma_x"]
    assert rows["/world/scan"] == len(m.keyframes) > 0
    assert rows["/world/map"] >= 2 and rows["/world/trajectory/corrected"] == 1
