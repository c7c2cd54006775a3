"""The mapper end to end on the virtual robot: ground truth, obstacles, one code path, config, CLI."""

from __future__ import annotations

import numpy as np
import pytest

from lidarmap.cli import main
from lidarmap.config import MapperConfig
from lidarmap.evaluation import ate, read_tum
from lidarmap.log import write_log
from lidarmap.mapper import Mapper
from lidarmap.mapping.motion import MotionInput
from lidarmap.pipeline import feed_recording, replay, run_scenario
from lidarmap.recording import Recording
from lidarmap.sim import load_scenario


@pytest.fixture(scope="module")
def thesis_b():
    sc = load_scenario("thesis-b")
    return sc, sc.run(seed=0)


def test_default_preset_tracks_ground_truth_and_measures_boards(thesis_b):
    sc, rec = thesis_b
    m = Mapper(MapperConfig.preset("default"), start=sc.start)
    feed_recording(m, rec)
    assert m.stats.revolutions == len(m.corrected) >= 35
    err = ate(m.corrected, rec.truth.trajectory, align=False, max_dt=0.05, interpolate=True).translation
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
    for name in (
        "map.pgm",
        "map.yaml",
        "map.png",
        "trajectory_predicted.tum",
        "trajectory_corrected.tum",
        "trajectory_groundtruth.tum",
        "config.yaml",
        "obstacles.csv",
    ):
        assert (out / name).stat().st_size > 0, name
    rows = (out / "obstacles.csv").read_text().splitlines()
    assert rows[0] == "obstacle,true_mm,map_mm,error_mm" and len(rows) == 4
    errors = [abs(float(r.split(",")[3])) for r in rows[1:]]
    assert np.mean(errors) < 20.0 and max(errors) < 35.0  # measured: MAE 10.4 mm, worst 22 mm
    assert len(read_tum(out / "trajectory_corrected.tum")) > 30
    assert "MAE" in capsys.readouterr().out
    assert (
        main(["eval", str(out / "trajectory_corrected.tum"), "--groundtruth", str(out / "trajectory_groundtruth.tum")])
        == 0
    )
    assert main(["replay", str(tmp_path / "missing.clf")]) == 2


def test_large_maps_keep_one_cell_walls_when_drawn():
    from lidarmap.plots import _pooled

    p = np.full((3000, 2000), 0.2)
    p[1234, :] = 0.9  # a one-cell wall
    q = _pooled(p)
    assert max(q.shape) <= 800 and q.max() == pytest.approx(0.9) and q.min() == pytest.approx(0.2)
    small = np.random.default_rng(0).random((100, 100))
    assert _pooled(small) is small


def _stalled_odometry_run(recover: bool):
    """A robot driving an arc through a synthetic room, scan-level input: the odometry
    under-turns by 15 % and freezes for ten scans, then delivers the whole increment
    (0.8 m and 38 degrees) at once, as the MIT CSAIL log's does."""
    import dataclasses
    import math

    from lidarmap.se2 import compose, inverse
    from lidarmap.synthetic import room_segments, scan

    rng = np.random.default_rng(3)
    segs = room_segments(4.0)
    cfg = MapperConfig.preset("default")
    cfg.icp = dataclasses.replace(cfg.icp, recover=recover)
    truth = [np.array([-1.5, -0.5, 0.0])]
    for _ in range(79):
        truth.append(compose(truth[-1], np.array([0.08, 0.0, math.radians(4.5)])))
    odo = [truth[0].copy()]
    for k in range(1, len(truth)):
        odo.append(compose(odo[-1], compose(inverse(truth[k - 1]), truth[k]) * np.array([1.0, 1.0, 0.85])))
    for k in range(40, 50):
        odo[k] = odo[39]
    m = Mapper(cfg, start=truth[0])
    for k, pose in enumerate(truth):
        pts = scan(pose, n=360, noise=0.01, segments=segs, rng=rng)
        m.add_scan(0.2 * k, np.hypot(pts[:, 0], pts[:, 1]), np.arctan2(pts[:, 1], pts[:, 0]), odometry=odo[k])
    c, t = m.corrected[:, 1:], np.array(truth)
    heading = np.degrees(np.abs(np.angle(np.exp(1j * (c[:, 2] - t[:, 2])))))
    return np.hypot(*(c[:, :2] - t[:, :2]).T).max(), heading.max(), m.stats


def test_recovers_from_an_odometry_stall_and_jump():
    pos, heading, stats = _stalled_odometry_run(recover=True)
    # Measured: 3 mm and 0.06 degrees; the jump is caught by one relocalisation.
    assert pos < 0.01 and heading < 0.3
    assert stats.relocalisations >= 1 and stats.rejected == 0
    # Without the recovery the filter keeps the jump: 0.78 m and 38 degrees off.
    pos, heading, _ = _stalled_odometry_run(recover=False)
    assert pos > 0.3 and heading > 20


def test_mit_csail_relation_error_beats_published_scan_matching():
    """The README's MIT CSAIL figures for the default preset (Kummerle et al. 2009 relations;
    published scan matching 0.106 m, Cartographer 0.032 m)."""
    from _shared_data import dataset

    from lidarmap.evaluation import read_relations, relation_error

    run = replay(dataset("mit-csail/mit-csail.clf.gz"))
    rel = read_relations(dataset("mit-csail/mit-csail.relations"))
    res = relation_error(run.mapper.corrected, rel)
    assert res.matched == res.total == 1172
    short = np.abs(rel[:, 1] - rel[:, 0]) < 2.0
    assert short.sum() == 1044 and res.translation_errors_m[short].mean() < 0.03  # measured 0.025
    # The EKF's long relations swing with small changes of the settings (README: 0.055-0.123 m
    # over all relations, 0.067 m as shipped), so its bound leaves room; the loop-closed
    # trajectory is stable (0.027-0.029 m) and held to Cartographer's published 0.032 m.
    assert res.translation_mean_m < 0.15
    closed = relation_error(run.mapper.optimized, rel)
    assert closed.translation_mean_m < 0.032 and closed.translation_errors_m[~short].mean() < 0.07


def test_drawn_map_shows_a_one_cell_wall_at_the_figures_resolution():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarmap import OccupancyGrid
    from lidarmap.plots import plot_map

    g = OccupancyGrid(80.0, 0.05)  # 1600 x 1600 cells into an axes about 400 px wide
    wall = np.column_stack([np.linspace(-30, 30, 3000), np.full(3000, 10.0)])
    for _ in range(3):
        g.insert((0.0, 0.0, 0.0), wall)
    fig = plot_map(g, colorbar=False)
    ax = fig.axes[0]
    shown = ax.images[0].get_array()
    assert shown.shape[1] <= ax.get_window_extent().width and shown.shape[0] <= ax.get_window_extent().height
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    # Pixel rows of the axes at y = 10 m: the wall must be drawn dark along most of x = -30..30 m.
    inv = ax.transData.transform
    (x0, yw), (x1, _) = inv((-25.0, 10.0)), inv((25.0, 10.0))
    h = rgb.shape[0]
    band = rgb[h - int(round(yw)) - 2 : h - int(round(yw)) + 3, int(x0) : int(x1)].sum(axis=2).min(axis=0)
    plt.close(fig)
    assert np.mean(band < 200) > 0.9  # dark (sum of RGB < 200 of 765) in > 90 % of the columns


def test_growable_maps_are_drawn_cropped_to_what_was_observed():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarmap import OccupancyGrid
    from lidarmap.plots import plot_map

    g = OccupancyGrid(4.0, 0.05, growable=True)
    g.insert((0.0, 0.0, 0.0), np.array([[10.0, 3.0], [12.0, -2.0]]))  # grows the grid to x = 12 m
    fig = plot_map(g)
    x0, x1, y0, y1 = fig.axes[0].images[0].get_extent()
    plt.close(fig)
    # Observed: x 0..12.05 m (the ray from the origin, the hits), y -2..3.05 m; 1 m margin,
    # drawn unknown where it passes the grid's box.
    assert (x0, x1, y0, y1) == pytest.approx((-1.0, 13.05, -3.0, 4.05))
    fixed = OccupancyGrid(4.0, 0.05)
    fixed.insert((0.0, 0.0, 0.0), np.array([[0.5, 0.0]]))
    fig = plot_map(fixed)
    assert tuple(fig.axes[0].images[0].get_extent()) == pytest.approx(fixed.extent)  # the thesis's whole 4 m grid
    plt.close(fig)


def test_mapper_pose_arithmetic_equals_the_public_se2_functions():
    import lidarmap
    from lidarmap.se2 import _between, _compose, _wrap

    rng = np.random.default_rng(0)
    for _ in range(2000):
        a, b = rng.uniform(-10, 10, 3), rng.uniform(-10, 10, 3)
        np.testing.assert_allclose(_compose(a, b), lidarmap.compose(a, b), atol=1e-12)
        np.testing.assert_allclose(_between(a, b), lidarmap.compose(lidarmap.inverse(a), b), atol=1e-12)
    for x in (np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, 2 * np.pi, 7.0):
        assert _wrap(x) == pytest.approx(lidarmap.wrap_angle(x), abs=1e-15)


def test_deskew_turns_with_the_gyro_not_the_quantised_encoders():
    """A revolution taken while turning in place at 2 rad/s: every sample moved into the
    sensor frame at the revolution's end must land where the end pose sees it. The
    encoders claim 0.3 rad over the revolution (one slot off); the gyro has the truth."""
    from lidarmap.recording import GyroReadings
    from lidarmap.synthetic import cast_rays, room_segments

    segs = room_segments(2.0)
    w, T, n = 2.0, 0.125, 400
    t = np.linspace(0.0, T, n)
    bearing = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    heading = w * t
    r = cast_rays(segs, (0.0, 0.0), heading + bearing)
    ok = np.isfinite(r)
    t, bearing, r, heading = t[ok], bearing[ok], r[ok], heading[ok]
    pts = np.column_stack([r * np.cos(bearing), r * np.sin(bearing)])  # each in its own sensor frame
    m = Mapper()
    m._revolution_start_t, m._revolution_start_pose = 0.0, np.zeros(3)
    m._dead_reckoning = np.array([0.0, 0.0, 0.3])
    m.motion.take_gyro(
        GyroReadings(t=np.linspace(-0.1, 0.2, 31), rate=np.full(31, w), yaw=w * np.linspace(-0.1, 0.2, 31))
    )
    out = m._deskew(pts, t, T)
    # Where the end pose (heading w T) sees each world point.
    world = np.column_stack([r * np.cos(heading + bearing), r * np.sin(heading + bearing)])
    c, s = np.cos(-w * T), np.sin(-w * T)
    want = world @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(out, want, atol=1e-9)
    # With the encoders' turn rate the far points would be off by centimetres.
    m.motion = MotionInput(m.config.robot)  # no gyro
    m._corrected = []
    bad = m._deskew(pts, t, T)
    assert np.abs(bad - want).max() > 0.05
