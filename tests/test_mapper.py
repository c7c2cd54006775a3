"""The mapper end to end on the virtual robot: ground truth, obstacles, one code path, config, CLI."""
from __future__ import annotations

import numpy as np
import pytest

from lidarmap.cli import main
from lidarmap.config import MapperConfig
from lidarmap.evaluation import ate, read_tum
from lidarmap.log import write_log
from lidarmap.mapper import Mapper
from lidarmap.pipeline import feed_recording, replay, run_scenario
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario


@pytest.fixture(scope="module")
def thesis_b():
    sc = load_scenario("thesis-b")
    return sc, sc.run(seed=0)


def _truth(rec):
    return np.stack([rec.truth.t, rec.truth.x, rec.truth.y, rec.truth.theta], axis=1)


def test_default_preset_tracks_ground_truth_and_measures_boards(thesis_b):
    sc, rec = thesis_b
    m = Mapper(MapperConfig.preset("default"), start=sc.start)
    feed_recording(m, rec)
    assert m.stats.revolutions == len(m.corrected) >= 35
    err = ate(m.corrected, _truth(rec), align=False, max_dt=0.05, interpolate=True).translation
    assert err.max < 0.01  # turning in place: within 1 cm all the way
    from lidarmap.obstacles import map_obstacle_distances

    got = map_obstacle_distances(m.grid, sc.sensor_start, sc.world.landmark_midpoints(sc.sensor_start))
    errors = [abs(got[name] - true) for name, true in sc.obstacle_distances().items()]
    # Measured: MAE 7.0 mm (the thesis: 16.00), the worst board 12.7 mm; the issue asks for
    # every board within 20 mm (the X4's typical error).
    assert np.mean(errors) < 0.010 and max(errors) < 0.020


def test_chunked_feed_equals_whole_feed(thesis_b):
    sc, rec = thesis_b
    whole = Mapper(start=sc.start)
    whole.feed(rec)
    whole.finish()
    parts = Mapper(start=sc.start)
    feed_recording(parts, rec, chunk=0.05)  # a live link's 50 ms polls
    np.testing.assert_allclose(parts.corrected, whole.corrected, atol=1e-9)
    np.testing.assert_array_equal(parts.grid.log_odds, whole.grid.log_odds)


def test_corrected_beats_dead_reckoning_on_the_office_loop():
    run = run_scenario("office-loop", seed=1)
    gt = run.groundtruth
    pred = ate(run.mapper.predicted, gt, align=False, max_dt=0.05, interpolate=True).translation
    corr = ate(run.mapper.corrected, gt, align=False, max_dt=0.05, interpolate=True).translation
    assert corr.rmse < 0.15 and corr.rmse < 0.5 * pred.rmse


def test_replay_of_a_recorded_log_equals_the_live_run(tmp_path, thesis_b):
    sc, rec = thesis_b
    path = write_log(tmp_path / "run.lmlog", rec)
    a = replay(path)
    b = Mapper(start=sc.start)
    feed_recording(b, rec)
    np.testing.assert_allclose(a.mapper.corrected, b.corrected, atol=1e-12)
    assert a.groundtruth is not None


def test_thesis_observation_bug_pulls_towards_the_origin():
    sc = load_scenario("thesis-a")
    rec = sc.run(seed=0)
    cfg = MapperConfig.preset("thesis")
    cfg.ekf.observation_bug = True
    m = Mapper(cfg, start=sc.start)
    feed_recording(m, rec)
    good = Mapper(MapperConfig.preset("thesis"), start=sc.start)
    feed_recording(good, rec)
    # Driving away from the origin: the bugged corrections drag x back towards 0 (the
    # thesis's small Q makes the filter trust its prediction, so the pull is centimetres).
    assert m.corrected[-1, 1] < good.corrected[-1, 1] - 0.05
    assert abs(good.corrected[-1, 1] - rec.truth.x[-1]) < 0.1


def test_config_yaml_round_trip_and_errors(tmp_path):
    for name in ("default", "thesis"):
        c = MapperConfig.preset(name)
        path = tmp_path / f"{name}.yaml"
        c.to_yaml(path)
        assert MapperConfig.from_yaml(path) == c
    (tmp_path / "bad.yaml").write_text("icp:\n  max_distanse: 0.1\n")
    with pytest.raises(ValueError, match="max_distanse"):
        MapperConfig.from_yaml(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="preset"):
        MapperConfig.preset("best")
    with pytest.raises(ValueError, match="icp.max_distance"):
        MapperConfig.from_dict({"icp": {"max_distance": -1}})


def test_bad_input_is_refused():
    m = Mapper()
    with pytest.raises(TypeError, match="Recording"):
        m.feed({"lidar": []})
    with pytest.raises(ValueError, match="same length"):
        m.add_scan(0.0, np.ones(3), np.zeros(4))
    m.add_scan(1.0, np.ones(4), np.linspace(0, 1, 4))
    with pytest.raises(ValueError, match="backwards"):
        m.add_scan(0.5, np.ones(4), np.linspace(0, 1, 4))
    with pytest.raises(TypeError, match="MapperConfig"):
        Mapper(config={"icp": {}})
    # An empty chunk and NaN ranges (no-returns) are fine.
    assert m.feed(Recording()) == 0
    m.add_scan(2.0, np.array([np.nan, 1.0, np.inf, 0.0]), np.linspace(0, 1, 4))


def test_cli_demo_writes_every_output(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--scenario", "thesis-a", "--out", str(out), "--no-window"]) == 0
    for name in ("map.pgm", "map.yaml", "map.png", "trajectory_predicted.tum", "trajectory_corrected.tum",
                 "trajectory_groundtruth.tum", "config.yaml", "obstacles.csv"):
        assert (out / name).stat().st_size > 0, name
    rows = (out / "obstacles.csv").read_text().splitlines()
    assert rows[0] == "obstacle,true_mm,map_mm,error_mm" and len(rows) == 4
    errors = [abs(float(r.split(",")[3])) for r in rows[1:]]
    assert np.mean(errors) < 20.0 and max(errors) < 35.0  # measured: MAE 10.4 mm, worst 22 mm
    assert len(read_tum(out / "trajectory_corrected.tum")) > 30
    assert "MAE" in capsys.readouterr().out
    assert main(["eval", str(out / "trajectory_corrected.tum"), "--groundtruth", str(out / "trajectory_groundtruth.tum")]) == 0
    assert main(["replay", str(tmp_path / "missing.clf")]) == 2


def test_large_maps_keep_one_cell_walls_when_drawn():
    from lidarmap.plots import _pooled

    p = np.full((3000, 2000), 0.2)
    p[1234, :] = 0.9  # a one-cell wall
    q = _pooled(p)
    assert max(q.shape) <= 800 and q.max() == pytest.approx(0.9) and q.min() == pytest.approx(0.2)
    small = np.random.default_rng(0).random((100, 100))
    assert _pooled(small) is small
