"""Online odometry calibration (lidarmap.mapping.calibration) against known errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.mapping.calibration import PARAMETERS, OdometryCalibration
from lidarmap.mapping.mapper import Mapper
from lidarmap.se2 import compose, inverse
from lidarmap.synthetic import cast_rays, room_segments

TRUTH = dict(c=0.04, b=0.06, e=-0.03)  # turn scale error, drift rad/m, distance scale error


def _true_step(d, th):
    return (1 + TRUTH["e"]) * d, (1 + TRUTH["c"]) * th + TRUTH["b"] * d


def test_the_estimate_converges_to_the_true_errors():
    rng = np.random.default_rng(0)
    cal = OdometryCalibration(PARAMETERS)
    for _ in range(400):
        d, th = rng.uniform(0.1, 1.0), rng.normal(0.0, 0.4)
        md, mth = _true_step(d, th)
        cal.observe((d, th), (md + rng.normal(0, 0.005), mth + rng.normal(0, math.radians(0.3))), (2.5e-5, 3e-5))
    assert cal.rotation_scale == pytest.approx(1 + TRUTH["c"], abs=0.01)
    assert cal.drift == pytest.approx(TRUTH["b"], abs=0.005)
    assert cal.distance_scale == pytest.approx(1 + TRUTH["e"], abs=0.003)
    # The correction undoes the error.
    assert cal.correct(0.5, 0.2) == pytest.approx(_true_step(0.5, 0.2), abs=3e-3)


def test_an_outlier_is_left_out():
    rng = np.random.default_rng(1)
    cal = OdometryCalibration(PARAMETERS)
    for _ in range(100):
        d, th = rng.uniform(0.1, 1.0), rng.normal(0.0, 0.4)
        cal.observe((d, th), _true_step(d, th), (2.5e-5, 3e-5))
    before = cal.p.copy()
    assert not cal.observe((0.5, 0.0), (0.5, math.radians(30.0)), (2.5e-5, 3e-5))  # a slip or a bad match
    assert cal.gated == 1 and np.array_equal(cal.p, before)
    assert not cal.observe((0.5, 0.0), (float("nan"), 0.0), (2.5e-5, 3e-5))


def test_no_motion_no_information():
    cal = OdometryCalibration(PARAMETERS)
    for _ in range(50):
        cal.observe((0.0, 0.0), (0.0, 0.001), (2.5e-5, 3e-5))
    # A robot standing still says nothing about the scales or the drift.
    assert abs(cal.drift) < 1e-9 and abs(cal.distance_scale - 1) < 1e-9 and abs(cal.rotation_scale - 1) < 1e-9


def _laps(n_laps=3, step=0.3):
    """A stadium path (3 m straights, half circles of 2 m radius) driven n_laps times
    counter-clockwise in a 12 m x 8.4 m room: poses (N, 3) about ``step`` m apart."""
    per = 2 * 3.0 + 2 * math.pi * 2.0
    out = []
    for u in np.arange(0.0, n_laps * per, step):
        u = u % per
        if u < 3.0:  # bottom straight, heading +x
            out.append((-1.5 + u, -2.0, 0.0))
        elif u < 3.0 + 2 * math.pi:  # right half circle
            a = (u - 3.0) / 2.0 - math.pi / 2
            out.append((1.5 + 2.0 * math.cos(a), 2.0 * math.sin(a), a + math.pi / 2))
        elif u < 6.0 + 2 * math.pi:  # top straight, heading -x
            out.append((1.5 - (u - 3.0 - 2 * math.pi), 2.0, math.pi))
        else:  # left half circle
            a = (u - 6.0 - 2 * math.pi) / 2.0 + math.pi / 2
            out.append((-1.5 + 2.0 * math.cos(a), 2.0 * math.sin(a), a + math.pi / 2))
    return np.array(out)


def _run(calibrate: bool, estimate=("drift",)):
    truth = _laps()
    segs = room_segments(6.0)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    rng = np.random.default_rng(3)
    odometry = [truth[0]]
    for a, b in zip(truth[:-1], truth[1:]):
        dx, dy, dth = compose(inverse(a), b)
        # The odometry reads what a robot with these errors would: the inverse of _true_step.
        d = dx / (1 + TRUTH["e"])
        th = (dth - TRUTH["b"] * d) / (1 + TRUTH["c"])
        odometry.append(compose(odometry[-1], np.array([d, dy / (1 + TRUTH["e"]), th])))
    cfg = MapperConfig.preset("default")
    cfg.loop.enabled = False
    cfg.ekf.calibrate_odometry = calibrate
    m = Mapper(cfg, start=truth[0])
    if calibrate:
        m.calibration = OdometryCalibration(estimate)
    for k, (p, odo) in enumerate(zip(truth, odometry)):
        r = cast_rays(segs, p[:2], p[2] + angles) + rng.normal(0, 0.01, angles.size)
        r[~np.isfinite(r)] = 0.0
        m.add_scan(0.2 * k, r, angles, odometry=odo)
    err = np.hypot(*(m.corrected[:, 1:3] - truth[:, :2]).T)
    return m, float(np.sqrt(np.mean(err**2)))


def test_the_mapper_learns_a_drifting_robots_odometry():
    """A robot whose odometry turns 0.06 rad per metre driven, scales turns by 1/1.04 and
    distances by 1/0.97: a calibration of the drift and the distance scale finds both (the
    turn scale is left to the unit test above: laps of one direction hardly separate it from
    the drift), and the corrected track is at least as good as without it."""
    m, ate = _run(True, ("drift", "distance_scale"))
    cal = m.calibration
    assert cal.updates > 8
    # Without a turn scale the drift takes the turns' error too: per metre of a lap, c 2 pi / lap.
    lap = 2 * 3.0 + 2 * math.pi * 2.0
    assert cal.drift == pytest.approx(TRUTH["b"] + TRUTH["c"] * 2 * math.pi / lap, abs=0.01), cal
    assert cal.distance_scale == pytest.approx(1 + TRUTH["e"], abs=0.01), cal
    # The raw dead reckoning is kept as the "predicted" trajectory.
    _, ate_off = _run(False)
    assert ate <= ate_off * 1.1 + 0.002, (ate, ate_off)
    assert m.predicted.shape == m.corrected.shape


def test_the_thesis_preset_and_scan_only_mapping_do_not_calibrate():
    assert Mapper(MapperConfig.preset("thesis")).calibration is None
    cfg = MapperConfig.preset("default")
    cfg.robot.odometry = False
    assert Mapper(cfg).calibration is None


def test_the_mappers_calibration_estimates_the_drift_alone():
    """The default: the drift only (a scan sees heading changes wherever it sees a wall); the
    turn and distance scales stay 1. On the drifting robot it still finds the drift."""
    m, ate = _run(True)
    assert m.calibration.estimate == ("drift",)
    assert m.calibration.rotation_scale == 1.0 and m.calibration.distance_scale == 1.0
    lap = 2 * 3.0 + 2 * math.pi * 2.0
    assert m.calibration.drift == pytest.approx(TRUTH["b"] + TRUTH["c"] * 2 * math.pi / lap, abs=0.015), m.calibration
    with pytest.raises(ValueError, match="estimate"):
        OdometryCalibration(("wheel_radius",))


def test_a_saved_session_keeps_the_calibration(tmp_path):
    from lidarmap.mapping.session import load_session, save_session

    m, _ = _run(True)
    save_session(m, tmp_path)
    again = load_session(tmp_path)
    assert again.calibration.drift == m.calibration.drift and again.calibration.updates == m.calibration.updates
    assert np.array_equal(again.calibration.P, m.calibration.P)
    with pytest.raises(ValueError, match="calibration state"):
        again.calibration.restore({"p": [0.0, float("nan"), 0.0], "P": np.eye(3).tolist(), "noise": [1e-4, 1e-4]})
