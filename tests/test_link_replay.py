"""Record -> replay is exact: a live run of the virtual robot through the link, driven while
it maps, recorded; the recording replayed gives the same trajectory and the same map.

Nothing here depends on timing: whatever the machine's load does to when the chunks arrive,
the recording holds them as they came, and the replay feeds them alike."""

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.io.lmlog import read_log, write_log
from lidarmap.io.recording import Received, Recording
from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.link.live import map_live
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping.pipeline import feed_recording, replay
from lidarmap.sim import load_scenario

# (link time s, command): forward, turn left, forward again, stop
PLAN = [(0.3, 1), (1.8, 3), (2.6, 1), (4.0, 0)]


def _live_run(scenario, log, seconds=5.0):
    with SimRobotServer(load_scenario(scenario).simulator(seed=0), port=0) as server:
        link = RobotLink("127.0.0.1", server.port, record=log)
        plan = list(PLAN)

        def drive():
            while plan and link.time() >= plan[0][0]:
                link.command(plan.pop(0)[1])

        mapper = Mapper(MapperConfig.preset("default"))
        summary = map_live(link, mapper, duration=seconds, on_step=drive)
    return mapper, summary


@pytest.mark.parametrize("scenario", ["thesis-a", "office-loop"])
def test_a_recording_of_a_live_run_replays_to_the_same_trajectory_and_map(tmp_path, scenario):
    log = tmp_path / "live.lmlog"
    live, summary = _live_run(scenario, log)
    assert summary["revolutions"] >= 20
    moved = np.ptp(live.corrected[:, 1:3], axis=0).max()
    assert moved > 0.1, "the robot was driven"
    rec = read_log(log)
    assert rec.meta["log_complete"] and len(rec.commands) >= 3 and len(rec.received) > 10
    run = replay(log, config=MapperConfig.preset("default"))
    again = run.mapper
    assert again.stats.revolutions == live.stats.revolutions
    assert np.abs(again.corrected - live.corrected).max() <= 1e-3  # the target: 1 mm; in fact equal
    np.testing.assert_array_equal(again.corrected, live.corrected)
    np.testing.assert_array_equal(again.predicted, live.predicted)
    np.testing.assert_array_equal(again.grid.log_odds, live.grid.log_odds)


def test_received_rows_cut_a_recording_back_into_its_chunks():
    rec = load_scenario("thesis-a").simulator(seed=0).advance(1.0)
    edges = [0.0, 0.13, 0.4, 0.41, 1.0 + 1e-9]
    parts = [rec.between(a, b) for a, b in zip(edges[:-1], edges[1:])]
    counts = {n: [len(getattr(p, n)) for p in parts] for n in Received.COUNTED}
    whole = Recording.concatenate(parts)
    whole.received = Received(t=np.arange(len(parts), dtype=float), **counts)
    back = whole.chunks()
    assert len(back) == len(parts)
    for got, want in zip(back, parts):
        for name in Received.COUNTED:
            assert getattr(got, name).equals(getattr(want, name)), name
    # a log that lost rows cannot be cut again: said, and the replay cuts by time instead
    whole.received = Received(t=[0.0], lidar=[1], gyro=[0], encoders=[0], commands=[0])
    with pytest.raises(ValueError, match="lidar rows"):
        whole.chunks()
    with pytest.warns(RuntimeWarning, match="received chunks cannot be used"):
        feed_recording(Mapper(), whole)


def test_a_log_whose_clock_starts_late_is_fed_whole(tmp_path):
    # The robot's clock had run 500 s before the recording began: every row is mapped
    # (pieces were cut from t = 0, so a late clock fed nothing at all).
    rec = load_scenario("thesis-a").simulator(seed=0).advance(3.0)
    late = Recording(
        **{
            n: type(s)(**{c: (v + 500.0 if c == "t" else v) for c, v in s.columns().items()})
            for n, s in rec.streams().items()
        }
    )
    path = write_log(tmp_path / "late.lmlog", late)
    a, b = replay(path).mapper, Mapper()
    feed_recording(b, rec)
    assert a.stats.revolutions == b.stats.revolutions >= 20
    np.testing.assert_allclose(a.corrected[:, 1:], b.corrected[:, 1:], atol=1e-9)
