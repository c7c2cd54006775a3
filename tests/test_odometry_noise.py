"""The default preset's wheel-odometry noise, and what it buys: corrected beats predicted."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lidarmap._core import unicycle_motion
from lidarmap.accuracy.metrics import trajectory_ate
from lidarmap.config import ConfigError, MapperConfig
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping.motion import odometry_sigmas
from lidarmap.mapping.pipeline import feed_recording
from lidarmap.sim import load_scenario

RATES = (4e-4, 5e-3, 0.035)
TRACK = 0.135


def variances(v, w, T, steps):
    d = np.asarray(unicycle_motion(np.zeros(3), v, w, T / steps))
    return steps * odometry_sigmas(d, RATES, TRACK) ** 2


def test_the_noise_grows_with_the_motion_not_with_how_it_is_cut():
    np.testing.assert_allclose(variances(0.4, 0.0, 1.0, 10), variances(0.4, 0.0, 1.0, 1000), rtol=1e-9)
    np.testing.assert_allclose(variances(0.4, 0.0, 1.0, 1)[[0, 2]], [4e-4 * 0.4, 5e-3 * 0.4], rtol=1e-12)
    # A turn in place: the wheels roll L/2 per radian, the centre does not move.
    turn = variances(0.0, 2 * np.pi, 1.0, 100)
    assert turn[0] == pytest.approx(4e-4 * TRACK / 2 * 2 * np.pi, rel=1e-9)
    assert turn[2] == pytest.approx((5e-3 * TRACK / 2 + 0.035) * 2 * np.pi, rel=1e-9)
    assert not variances(0.0, 0.0, 1.0, 10).any()  # standing still: no noise


def test_the_setting_is_checked():
    c = MapperConfig.preset("default")
    assert c.ekf.odometry_noise == list(RATES)
    assert MapperConfig.preset("thesis").ekf.odometry_noise is None
    with pytest.raises(ConfigError, match="ekf.odometry_noise"):
        MapperConfig.from_dict({"ekf": {"odometry_noise": [1e-4, -1.0, 0.0]}})
    with pytest.raises(ConfigError, match="ekf.odometry_noise"):
        MapperConfig.from_dict({"ekf": {"odometry_noise": ["a", "b", "c"]}})
    assert MapperConfig.from_dict({"ekf": {"odometry_noise": None}}).ekf.odometry_noise is None


def mapped(name, seed, config=None, duration=None):
    sc = load_scenario(name)
    rec = sc.run(seed=seed)
    if duration is not None:
        rec = rec.between(0.0, duration)
    m = Mapper(config, start=sc.start)
    feed_recording(m, rec)
    return m, rec.truth.trajectory


def heading_rmse(est, truth):
    th = np.interp(est[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    return float(np.sqrt(np.mean((np.unwrap(est[:, 3]) - th) ** 2)))


@pytest.mark.parametrize("seed", [0, 1])
def test_scenario_b_corrected_keeps_the_heading_that_dead_reckoning_loses(seed):
    m, truth = mapped("thesis-b", seed)
    assert heading_rmse(m.predicted, truth) > 0.1  # the 5-10 % wider turn track, the turning slip
    assert heading_rmse(m.corrected, truth) < 0.02


def test_office_corrected_beats_predicted_and_the_thesis_q_dt_path_is_kept():
    m, truth = mapped("office-loop", 0, duration=45.0)
    pred, corr = (trajectory_ate(t, truth).translation.rmse for t in (m.predicted, m.corrected))
    assert corr < 0.05 < pred
    assert corr < 0.3 * pred
    # odometry_noise None predicts with Q dt: the default Q per second is far wider than the
    # motion model for this run, and so the filter is.
    c = MapperConfig.preset("default")
    c.ekf = dataclasses.replace(c.ekf, odometry_noise=None)
    q, _ = mapped("office-loop", 0, c, duration=10.0)
    w, _ = mapped("office-loop", 0, None, duration=10.0)
    assert np.trace(q.covariances[-1][:2, :2]) > np.trace(w.covariances[-1][:2, :2])
