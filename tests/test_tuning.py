"""lidarmap.tuning: the Q/R search improves the ATE, respects its limits, and checks its input."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.evaluation import ate
from lidarmap.recording import Recording
from lidarmap.tuning import (
    PARAMETERS,
    TuningRun,
    apply_values,
    ate_against_truth,
    consistency,
    evaluate_config,
    nees,
    parameter_values,
    run_mapper,
    runs_from_scenario,
    tune,
)


@pytest.fixture(scope="module")
def tiny_runs():
    """Scenario A, seed 0, its first 4 s (2 s standing, 2 s driving): 32 revolutions. (In
    seed 1 the error left is two alignments the mapper rejects as slid along the boards,
    which no Q or R changes.)"""
    return runs_from_scenario("thesis-a", seeds=[0], duration=4.0)


# ------------------------------------------------------------------ parameters


def test_apply_values_sets_the_diagonals_and_fixes_r():
    base = MapperConfig.preset("default")
    assert base.ekf.r_from_icp
    c = apply_values(base, {"q_xy": 3e-4, "q_theta": 2e-3, "r_theta": 5e-4, "gyro_variance": 7e-5})
    assert c.ekf.Q == [3e-4, 3e-4, 2e-3]
    assert c.ekf.R[2] == 5e-4 and not c.ekf.r_from_icp  # a tuned R replaces the ICP covariance
    assert c.ekf.gyro_variance == 7e-5
    assert base.ekf.Q == MapperConfig.preset("default").ekf.Q and base.ekf.r_from_icp  # the base is untouched
    assert parameter_values(c, ["q_x", "q_y", "r_theta"]) == {"q_x": 3e-4, "q_y": 3e-4, "r_theta": 5e-4}


@pytest.mark.parametrize(
    "values, match",
    [
        ({"q_xy": 0.0}, "q_xy"),
        ({"r_xy": -1e-3}, "r_xy"),
        ({"q_theta": float("nan")}, "q_theta"),
        ({"bogus": 1.0}, "unknown parameter"),
    ],
)
def test_apply_values_refuses_bad_values(values, match):
    with pytest.raises(ValueError, match=match):
        apply_values(MapperConfig.preset("default"), values)


def test_parameter_of_a_null_setting_is_refused():
    with pytest.raises(ValueError, match="gyro_variance is null"):
        parameter_values(MapperConfig.preset("thesis"), ["gyro_variance"])


# ------------------------------------------------------------------ measures


def test_ate_against_truth_interpolates_the_truth_at_each_pose():
    t = np.linspace(0.0, 10.0, 1001)  # truth at 100 Hz: a circle arc
    truth = np.column_stack([t, np.cos(0.2 * t), np.sin(0.2 * t), 0.2 * t + np.pi / 2])
    ts = np.arange(0.0625, 10.0, 0.125)  # poses between truth samples
    exact = np.column_stack([ts, np.cos(0.2 * ts), np.sin(0.2 * ts), 0.2 * ts + np.pi / 2])
    assert ate_against_truth(exact, truth) < 1e-4  # linear interpolation error of a 2 mm chord
    shifted = exact.copy()
    shifted[:, 1] += 0.05
    assert ate_against_truth(shifted, truth, align=False) == pytest.approx(0.05, abs=1e-4)
    assert ate_against_truth(shifted, truth) < 1e-4  # a rigid shift is aligned away
    assert math.isnan(ate_against_truth(exact[:1], truth))


def test_nees_by_hand():
    corrected = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, np.pi - 0.05]])
    P = np.array([np.diag([0.01, 0.04, 0.01]), [[0.02, 0.01, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.0025]]])
    truth = np.array([[0.0, 0.1, -0.2, 0.1], [1.0, 1.1, 0.1, -np.pi + 0.05]])  # heading across the wrap
    stub = types.SimpleNamespace(corrected=corrected, covariances=P)
    got = nees(stub, truth)
    e1 = np.array([0.1, 0.1, 0.1])  # wrapped: -pi + 0.05 - (pi - 0.05) = 0.1
    expected = [0.1**2 / 0.01 + 0.2**2 / 0.04 + 0.1**2 / 0.01, e1 @ np.linalg.solve(P[1], e1)]
    np.testing.assert_allclose(got[:, 1], expected, rtol=1e-12)
    np.testing.assert_allclose(got[:, 0], [0.0, 1.0])


def test_evaluation_matches_an_independent_ate(tiny_runs):
    run = tiny_runs[0]
    cfg = MapperConfig.preset("default")
    ev = evaluate_config(cfg, tiny_runs, names=["q_xy"])
    m = run_mapper(cfg, run)
    # The same ATE from lidarmap.evaluation with the truth's nearest sample (100 Hz: within
    # 5 ms, up to 2 mm at 0.44 m/s, against an ATE of about 6 mm).
    assert ev.ate == pytest.approx(ate(m.corrected, run.groundtruth, max_dt=0.006).translation.rmse, rel=0.15)
    r_nees, r_nis = consistency(m, run.groundtruth)
    assert ev.nees_ratio == pytest.approx(r_nees) and ev.nis_ratio == pytest.approx(r_nis)
    assert ev.objective == ev.ate and ev.values == {"q_xy": cfg.ekf.Q[0]}


# ------------------------------------------------------------------ the search


def test_tuning_improves_the_ate_and_the_config_round_trips(tiny_runs, tmp_path):
    result = tune(tiny_runs, budget=20.0, max_evals=15, progress=False)
    assert len(result.history) <= 15
    assert result.best.ate < 0.75 * result.start.ate  # 0.006 m -> about 0.0035 m
    assert result.best.ate == min(h.ate for h in result.history)
    # The returned configuration reproduces the best ATE, also after a YAML round trip.
    path = tmp_path / "tuned.yaml"
    result.config.to_yaml(path)
    back = MapperConfig.from_yaml(path)
    assert back.to_dict() == result.config.to_dict()
    assert evaluate_config(back, tiny_runs).ate == pytest.approx(result.best.ate, rel=1e-9)
    # The default preset predicts its encoders with odometry_noise and takes R from ICP.
    assert set(result.best.values) == {"odometry_path", "odometry_turn", "gyro_variance", "icp_covariance_scale"}
    assert "ATE" in result.summary()


def test_the_budget_and_the_evaluation_limit_stop_the_search(tiny_runs):
    r = tune(tiny_runs, budget=0.3, max_evals=50, progress=False)
    assert r.stopped == "budget" and 1 <= len(r.history) < 50
    assert r.seconds < 0.3 + 3 * max(h.seconds for h in r.history)
    r = tune(tiny_runs, budget=60, max_evals=4, parameters=["q_xy"], progress=False)
    assert r.stopped == "max_evals" and len(r.history) == 4


def test_consistency_weight_changes_the_objective(tiny_runs):
    ev0 = evaluate_config(MapperConfig.preset("default"), tiny_runs)
    ev1 = evaluate_config(MapperConfig.preset("default"), tiny_runs, consistency_weight=2.0)
    term = math.log(ev0.nees_ratio) ** 2 + math.log(ev0.nis_ratio) ** 2
    assert ev1.objective == pytest.approx(ev0.ate * (1.0 + 2.0 * term))


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(budget=0.0), ValueError, "budget"),
        (dict(max_evals=1), ValueError, "max_evals"),
        (dict(max_evals=2.5), ValueError, "max_evals"),
        (dict(consistency_weight=-1.0), ValueError, "consistency_weight"),
        (dict(parameters=[]), ValueError, "at least one"),
        (dict(parameters=["q_xy", "q_xy"]), ValueError, "twice"),
        (dict(parameters=["q_xy"], bounds={"r_xy": (1e-6, 1e-2)}), ValueError, "not tuned"),
        (dict(parameters=["q_xy"], bounds={"q_xy": (1e-2, 1e-6)}), ValueError, "low < high"),
        (dict(base="default"), TypeError, "MapperConfig"),
    ],
)
def test_bad_search_options(tiny_runs, kwargs, err, match):
    with pytest.raises(err, match=match):
        tune(tiny_runs, progress=False, **kwargs)


def test_bad_runs():
    with pytest.raises(ValueError, match="at least one"):
        tune([], progress=False)
    with pytest.raises(TypeError, match="TuningRun"):
        tune([Recording()], progress=False)
    with pytest.raises(ValueError, match="ground-truth"):
        TuningRun(Recording())
    with pytest.raises(ValueError, match="duration"):
        runs_from_scenario("thesis-a", duration=-1.0)
    with pytest.raises(ValueError, match="seeds"):
        runs_from_scenario("thesis-a", seeds=[])


def test_every_parameter_has_sane_bounds():
    base = MapperConfig.preset("default")
    for p in PARAMETERS.values():
        assert 0 < p.bounds[0] < p.bounds[1] and p.unit
        # Written and read back through the config: the value lands in its EKF field.
        v = math.sqrt(p.bounds[0] * p.bounds[1])
        c = apply_values(base, {p.name: v})
        assert parameter_values(c, [p.name]) == {p.name: v}
        assert c.ekf.r_from_icp == (not p.name.startswith("r_"))
    c = apply_values(base, {"q_y": 3e-5, "r_x": 4e-6, "icp_covariance_scale": 2.5})
    assert c.ekf.Q == [base.ekf.Q[0], 3e-5, base.ekf.Q[2]] and c.ekf.R == [4e-6, *base.ekf.R[1:]]
    assert c.ekf.icp_covariance_scale == 2.5


# ------------------------------------------------------------------ the command


def test_tune_command_writes_a_loadable_config(tmp_path, capsys):
    from lidarmap.cli import build_parser

    parser = build_parser()
    out = tmp_path / "sub" / "config.yaml"
    args = parser.parse_args(
        [
            "tune",
            "thesis-b",
            "--out",
            str(out),
            "--seeds",
            "1",
            "--duration",
            "3.5",
            "--params",
            "q_xy,r_xy",
            "--max-evals",
            "5",
            "--no-progress",
        ]
    )
    assert args.func(args) == 0
    cfg = MapperConfig.from_yaml(out)
    assert not cfg.ekf.r_from_icp and cfg.ekf.Q[0] == cfg.ekf.Q[1]
    assert "5 evaluations" in capsys.readouterr().out


# ------------------------------------------------------------------ runs from logs and windows


def test_runs_from_a_log_file(tmp_path):
    from lidarmap.log import write_log
    from lidarmap.tuning import runs_from_log

    rec = runs_from_scenario("thesis-b", seeds=[2], duration=3.0)[0].recording
    path = write_log(tmp_path / "run.lmlog", rec)
    run = runs_from_log(path)[0]
    np.testing.assert_array_equal(run.groundtruth[:, 0], rec.truth.t)
    np.testing.assert_array_equal(run.start, [rec.truth.x[0], rec.truth.y[0], rec.truth.theta[0]])
    assert len(runs_from_log(path, duration=1.0)[0].recording.lidar) < len(rec.lidar)


def test_split_run_windows_start_from_the_truth_with_the_gyro_rebased():
    from lidarmap.tuning import split_run

    run = runs_from_scenario("thesis-b", seeds=[2])[0]  # turns in place from 2 s to about 3 s
    windows = split_run(run, 1.25)
    assert [w.name for w in windows] == [
        f"thesis-b seed 2 [{a}, {b}) s" for a, b in (("0", "1.25"), ("1.25", "2.5"), ("2.5", "3.75"), ("3.75", "4.96"))
    ]
    assert sum(len(w.recording.lidar) for w in windows) == len(run.recording.lidar)
    for w in windows:
        t0 = w.recording.truth.t[0]
        np.testing.assert_allclose(w.start, run.groundtruth[run.groundtruth[:, 0] == t0, 1:4][0])
        assert min(w.recording.gyro.yaw[0], 2 * np.pi - w.recording.gyro.yaw[0]) < 0.07  # one gyro step at most

    def final_heading_error(r):
        m = run_mapper(MapperConfig.preset("default"), r)
        truth = np.interp(m.corrected[:, 0], r.groundtruth[:, 0], np.unwrap(r.groundtruth[:, 3]))
        return np.abs(np.angle(np.exp(1j * (m.corrected[-3:, 3] - truth[-3:])))).max()

    # The window that starts half-way through the turn ends with the right heading; cut naively,
    # the gyro's yaw would add the half turn made before the window.
    assert final_heading_error(windows[2]) < 0.1
    assert final_heading_error(TuningRun(run.recording.between(2.5, 3.75))) > 2.0
    with pytest.raises(ValueError, match="duration"):
        split_run(run, 0.0)


def test_a_process_pool_takes_the_same_steps_to_the_same_result(tiny_runs):
    from lidarmap.tuning import split_run

    runs = split_run(tiny_runs[0], 2.0)  # two runs: an evaluation's runs are mapped in parallel too
    serial = tune(runs, budget=600.0, max_evals=9, progress=False, jobs=1)
    pooled = tune(runs, budget=600.0, max_evals=9, progress=False, jobs=2)
    assert len(serial.history) == len(pooled.history) == 9
    assert [h.values for h in pooled.history] == [h.values for h in serial.history]
    assert [h.ates for h in pooled.history] == [h.ates for h in serial.history]
    assert [h.objective for h in pooled.history] == [h.objective for h in serial.history]
    assert pooled.best.values == serial.best.values and pooled.stopped == serial.stopped
    assert pooled.config.to_dict() == serial.config.to_dict()


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_bad_jobs(tiny_runs, jobs):
    with pytest.raises(ValueError, match="jobs"):
        tune(tiny_runs, progress=False, jobs=jobs)
