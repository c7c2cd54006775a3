"""Loop closure: closures measured against the truth, the optimised graph against the truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lidarmap.config import LoopConfig, MapperConfig
from lidarmap.mapper import Mapper
from lidarmap.loops import close_loops, find_closures
from lidarmap.mapping.loops import loop_gates
from lidarmap.se2 import compose, inverse
from lidarmap.synthetic import room_segments, scan


def _two_laps(drift_per_step=(0.0, 0.0, math.radians(0.15)), n=80, seed=0, noise=0.01):
    """Keyframes on a 1.6 m circle in a 8 m room, driven twice (n per lap), with the scans
    each keyframe sees (range noise ``noise`` m), and estimates that drift by
    ``drift_per_step`` per keyframe."""
    rng = np.random.default_rng(seed)
    segs = room_segments(4.0)
    truth = []
    for k in range(2 * n):
        a = 2 * np.pi * k / n
        truth.append(np.array([1.6 * math.cos(a) - 0.5, 1.6 * math.sin(a) - 0.3, a + np.pi / 2]))
    scans = [scan(p, n=360, noise=noise, segments=segs, rng=rng) for p in truth]
    est = [truth[0]]
    for k in range(1, 2 * n):
        step = compose(inverse(truth[k - 1]), truth[k])
        est.append(compose(compose(est[-1], step), np.asarray(drift_per_step)))
    return np.array(truth), np.array(est), scans


def test_closures_measure_the_true_relative_pose_not_the_drifted_estimate():
    truth, est, scans = _two_laps()
    cfg = LoopConfig()
    found = find_closures(est, scans, cfg)
    assert len(found) >= 20  # most of the second lap sees the first one again (one search in 3 keyframes)
    for c in found:
        assert c.new - c.old >= cfg.min_separation
        want = compose(inverse(truth[c.old]), truth[c.new])
        drifted = compose(inverse(est[c.old]), est[c.new])
        err = np.hypot(*(c.relative[:2] - want[:2]))
        # Measured: median 2 mm, worst 12 mm and 0.5 degrees (10 mm range noise).
        assert err < 0.02 and abs(c.relative[2] - want[2]) < math.radians(0.75)
        assert np.hypot(*(drifted[:2] - want[:2])) < 1.0  # the estimate was near enough to search
    worst = max(
        abs(compose(inverse(est[c.old]), est[c.new])[2] - compose(inverse(truth[c.old]), truth[c.new])[2])
        for c in found
    )
    assert worst > math.radians(5)  # ... and off by up to 12 degrees of heading


def test_closures_are_refused_where_the_scan_does_not_constrain_every_direction():
    # A corridor: two long parallel walls. Every alignment slides along it.
    segs = np.array([[-20.0, -1.0, 20.0, -1.0], [-20.0, 1.0, 20.0, 1.0]])
    rng = np.random.default_rng(1)
    poses = np.array([[0.05 * k, 0.0, 0.0] for k in range(60)])
    poses[40:] = poses[:20] + [0.02, 0.0, 0.0]  # comes back
    scans = [scan(p, n=360, noise=0.005, segments=segs, rng=rng) for p in poses]
    assert find_closures(poses, scans, dataclasses.replace(LoopConfig(), min_separation=20)) == []


def test_close_loops_pulls_the_drifted_laps_onto_the_truth():
    truth, est, scans = _two_laps()
    res = close_loops(est, scans, LoopConfig())
    before = np.hypot(*(est[:, :2] - truth[:, :2]).T).max()
    after = np.hypot(*(res.poses[:, :2] - truth[:, :2]).T).max()
    heading = np.abs(np.angle(np.exp(1j * (res.poses[:, 2] - truth[:, 2])))).max()
    assert before > 0.4
    assert after < 0.05 and heading < math.radians(1.0)
    assert res.chi2_final < res.chi2_initial and res.rounds >= 1


def test_close_loops_input_checks_and_the_thesis_preset_has_none():
    with pytest.raises(ValueError, match="one \\(N, 2\\) point set per pose"):
        close_loops(np.zeros((3, 3)), [np.zeros((5, 2))], LoopConfig())
    with pytest.raises(ValueError, match=r"poses must have shape \(K, 3\)"):
        close_loops(np.zeros((3, 2)), [np.zeros((5, 2))] * 3, LoopConfig())
    with pytest.raises(ValueError, match="poses must be finite"):
        close_loops(np.array([[0.0, np.nan, 0.0]]), [np.zeros((5, 2))], LoopConfig())
    with pytest.raises(ValueError, match=r"scans\[1\]"):
        find_closures(np.zeros((2, 3)), [np.zeros((5, 2)), np.array([[0.0, np.inf]])], LoopConfig())
    with pytest.raises(ValueError, match=r"scans\[0\] must have shape \(N, 2\)"):
        find_closures(np.zeros((1, 3)), [np.zeros((5, 3))], LoopConfig())
    with pytest.raises(TypeError, match="LoopConfig"):
        close_loops(np.zeros((1, 3)), [np.zeros((5, 2))], {"enabled": True})
    # Nothing to close: the poses come back as they were.
    res = close_loops(np.zeros((3, 3)), [np.zeros((0, 2))] * 3, LoopConfig())
    assert res.closures == [] and res.rounds == 0 and np.array_equal(res.poses, np.zeros((3, 3)))
    assert not MapperConfig.preset("thesis").loop.enabled
    with pytest.raises(ValueError, match="loop.min_fitness"):
        MapperConfig.from_dict({"loop": {"min_fitness": 2.0}})


def test_mapper_closes_the_loops_of_the_cluttered_room(tmp_path):
    """End to end: the virtual robot's cluttered room, seed 0. Measured: corrected ATE
    0.080 m, loop-closed 0.030 m with 30 closures."""
    from lidarmap.evaluation import ate, read_tum
    from lidarmap.pipeline import run_scenario

    run = run_scenario("cluttered-room", seed=0)
    m = run.mapper
    assert m.loop_result is not None and len(m.loop_result.closures) >= 10
    corrected = ate(m.corrected, run.groundtruth, align=False, max_dt=0.05, interpolate=True).translation.rmse
    closed = ate(m.optimized, run.groundtruth, align=False, max_dt=0.05, interpolate=True).translation.rmse
    assert closed < 0.045 and closed < 0.6 * corrected
    files = m.save(tmp_path)
    np.testing.assert_allclose(read_tum(files["trajectory_optimized.tum"])[:, 1:3], m.optimized[:, 1:3], atol=1e-6)
    # The thesis preset closes no loops and writes no loop-closed trajectory.
    thesis = Mapper(MapperConfig.preset("thesis"))
    assert thesis.close_loops() is None and thesis.optimized is None


def test_loop_gates_follow_the_sensor_a_sharp_one_keeps_the_configured_gates():
    truth, est, scans = _two_laps()  # 1 cm range noise
    g = loop_gates(est, scans, LoopConfig())
    cfg = LoopConfig()
    assert g.references == 100
    assert (g.min_fitness, g.max_rmse, g.max_position_sigma, g.max_heading_sigma) == (
        cfg.min_fitness,
        cfg.max_rmse,
        cfg.max_position_sigma,
        cfg.max_heading_sigma,
    )
    off = loop_gates(est, scans, dataclasses.replace(cfg, adaptive_gates=False))
    assert off.references == 0 and off.max_rmse == cfg.max_rmse


def test_loop_gates_widen_for_a_noisy_sensor_and_its_closures_are_right():
    """9 cm range noise: the configured gates (made for a sharp sensor) take 3 closures;
    the gates measured on the log's own sequential matches take about 20, each within a
    few cm of the true relative pose, and the graph lands on the truth."""
    truth, est, scans = _two_laps(noise=0.09)
    cfg = LoopConfig()
    g = loop_gates(est, scans, cfg)
    assert g.max_rmse > cfg.max_rmse and g.max_position_sigma > cfg.max_position_sigma
    fixed = find_closures(est, scans, dataclasses.replace(cfg, adaptive_gates=False))
    found = find_closures(est, scans, cfg)
    assert len(fixed) <= 6 and len(found) >= 15
    for c in found:
        want = compose(inverse(truth[c.old]), truth[c.new])
        assert np.hypot(*(c.relative[:2] - want[:2])) < 0.08 and abs(c.relative[2] - want[2]) < math.radians(1.5)
    res = close_loops(est, scans, cfg)
    assert res.gates == g
    assert np.hypot(*(res.poses[:, :2] - truth[:, :2]).T).max() < 0.1
