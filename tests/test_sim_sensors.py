"""Sensor models against their configured statistics and the thesis's equations."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lidarmap.odometry import (
    body_velocity,
    odometry_from_ticks,
    rpm_from_pulses,
    wheel_angular_speed,
    wheel_linear_speed,
    wheel_speeds_for,
)
from lidarmap.sim import (
    EncoderParams,
    GyroParams,
    LidarParams,
    Mpu6050Gyro,
    RobotParams,
    SimParams,
    Simulator,
    World,
    X4Lidar,
    load_scenario,
)

N = 10_000


def lidar(**kw) -> X4Lidar:
    return X4Lidar(LidarParams(**kw), np.random.default_rng(1), np.random.default_rng(2))


def box_world(hx=2.0, hy=1.5) -> World:
    return World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [2 * hx, 2 * hy]}]})


# -------------------------------------------------------------------------- LiDAR
@pytest.mark.parametrize("true_range,sigma", [(0.5, 0.02), (1.0, 0.02), (3.0, 0.035 * 3.0), (6.0, 0.035 * 6.0)])
def test_range_noise_has_the_datasheet_spread(true_range, sigma):
    x4 = lidar(dropout=0.0)
    r, q = x4.measure(np.full(N, true_range), np.ones(N))
    assert (r > 0).all() and (q == 255).all()
    assert np.std(r) == pytest.approx(sigma, rel=0.10)
    assert abs(np.mean(r) - true_range) < 4 * sigma / math.sqrt(N)


def test_dropouts_read_zero_at_the_configured_rate():
    n = 100_000
    r, q = lidar(dropout=0.01).measure(np.full(n, 2.0), np.ones(n))
    assert np.mean(r == 0) == pytest.approx(0.01, rel=0.10)
    assert (q[r == 0] == 0).all() and (q[r > 0] > 0).all()


def test_out_of_range_and_software_limit_read_zero():
    true = np.array([0.05, 0.119, 0.5, 0.98, 1.2, 9.9, 10.5, np.inf])
    r, q = lidar(dropout=0.0, sigma_near=0.0, sigma_relative=0.0).measure(true, np.ones(len(true)))
    np.testing.assert_allclose(r, [0, 0, 0.5, 0.98, 1.2, 9.9, 0, 0])
    r, _ = lidar(dropout=0.0, sigma_near=0.0, sigma_relative=0.0, range_limit=1.0).measure(true, np.ones(len(true)))
    np.testing.assert_allclose(r, [0, 0, 0.5, 0.98, 0, 0, 0, 0])
    # The limit applies to the measured value, as on the ESP32: noise can push 0.99 m over it.
    r, _ = lidar(dropout=0.0, range_limit=1.0).measure(np.full(N, 0.99), np.ones(N))
    assert (r <= 1.0).all() and 0.2 < np.mean(r == 0) < 0.5


def test_ranges_come_in_quarter_millimetres_and_quality_follows_incidence():
    r, q = lidar(dropout=0.0).measure(np.full(1000, 1.7), np.full(1000, 0.5))
    units = r / 0.00025
    np.testing.assert_allclose(units, np.round(units), atol=1e-6)
    assert (q == 128).all()  # cos 60 deg x 255, rounded


def test_sample_timing_and_bearings():
    p = LidarParams()
    assert p.samples_per_revolution == 625
    assert math.degrees(p.angular_resolution) == pytest.approx(0.576)
    x4 = lidar()
    t = x4.sample_times(0, 1250)
    np.testing.assert_allclose(np.diff(t), 1 / 5000, rtol=1e-9)
    a = x4.bearings(t)
    assert a[0] == 0 and a.min() >= 0 and a.max() < 2 * np.pi
    np.testing.assert_allclose(np.diff(a[:624]), 2 * np.pi * 8 / 5000, rtol=1e-9)
    assert a[625] == pytest.approx(0.0, abs=1e-9) or a[625] == pytest.approx(2 * np.pi, abs=1e-9)
    cw = lidar(clockwise=True).bearings(t)
    np.testing.assert_allclose(np.mod(cw + a, 2 * np.pi) % (2 * np.pi - 1e-9), 0, atol=1e-9)


def test_stationary_scan_residuals_follow_the_noise_model():
    params = SimParams().updated({"lidar": {"dropout": 0.0}})
    sim = Simulator(box_world(), (0.3, -0.2, 0.4), params, seed=5)
    run = sim.advance(2.0)  # 10 000 samples
    L = run.lidar
    true, _ = sim.world.cast(np.tile([0.3, -0.2], (len(L), 1)), 0.4 + L.angle, 10.0)
    err = L.range - true
    sigma = np.where(true <= 1.0, 0.02, 0.035 * true)
    assert len(L) == N
    assert np.std(err / sigma) == pytest.approx(1.0, rel=0.10)
    assert abs(np.mean(err / sigma)) < 4 / math.sqrt(N)


def test_each_sample_is_taken_from_the_pose_at_its_own_time():
    # Noise-free LiDAR and robot driving at a wall 3 m ahead: every reading is the range
    # from where the robot was at that sample, so a revolution is distorted by the motion.
    params = SimParams().updated(
        {
            "lidar": {"dropout": 0.0, "sigma_near": 0.0, "sigma_relative": 0.0, "resolution": 0.0},
            "robot": {
                "wheel_speed_noise": 0.0,
                "slip": 0.0,
                "slip_noise": 0.0,
                "motor_time_constant": 0.0,
                "model": "ideal",
            },
        }
    )
    world = World.from_dict({"obstacles": [{"shape": "polyline", "points": [[3, -20], [3, 20]]}]})
    sim = Simulator(world, params=params, seed=0)
    sim.command(1)
    run = sim.advance(1.0)
    L, T = run.lidar, run.truth
    ahead = ((L.angle < 0.5) | (L.angle > 2 * np.pi - 0.5)) & (L.t <= T.t[-1])  # within the truth's span
    x_at = np.interp(L.t[ahead], T.t, T.x)
    expected = (3.0 - x_at) / np.cos(L.angle[ahead])
    np.testing.assert_allclose(L.range[ahead], expected, atol=1e-9)
    # the pose at the start of each revolution would be wrong by centimetres
    rev_start = np.floor(L.t[ahead] * 8) / 8
    stale = (3.0 - np.interp(rev_start, T.t, T.x)) / np.cos(L.angle[ahead])
    assert np.abs(stale - L.range[ahead]).max() > 0.03


def test_lidar_parameters_are_checked():
    with pytest.raises(ValueError, match="6-12 Hz"):
        LidarParams(scan_rate=13.0)
    with pytest.raises(ValueError, match="dropout"):
        LidarParams(dropout=1.5)
    with pytest.raises(ValueError, match="max_range"):
        LidarParams(max_range=0.1)
    with pytest.raises(TypeError, match="sample_rate"):
        LidarParams(sample_rate="fast")
    with pytest.raises(ValueError, match="range_limit"):
        LidarParams(range_limit=-1.0)
    with pytest.raises(ValueError, match="mount"):
        LidarParams(mount=(0.0, 0.0))
    with pytest.raises(TypeError, match="clockwise"):
        LidarParams(clockwise="yes")


# --------------------------------------------------------------------------- gyro
def quiet_gyro(**kw) -> GyroParams:
    return GyroParams(**{"noise_density": 0.0, "bias_random_walk": 0.0, "turn_on_bias_std": 0.0, **kw})


def test_gyro_white_noise_matches_the_density():
    p = GyroParams(bias_random_walk=0.0)
    assert p.white_noise_std == pytest.approx(math.radians(0.005) * math.sqrt(500))
    g = Mpu6050Gyro(p, np.random.default_rng(1), np.random.default_rng(2))
    rate, _, _ = g.read(np.zeros(N))
    assert np.std(rate) == pytest.approx(p.white_noise_std, rel=0.10)
    # the readings are whole LSB of 65.5 per deg/s
    raw = (rate + g.bias_estimate) * p.sensitivity
    np.testing.assert_allclose(raw, np.round(raw), atol=1e-6)
    assert p.sensitivity == pytest.approx(65.5 * 180 / math.pi)


def test_turn_on_bias_and_startup_calibration_statistics():
    p = GyroParams()
    gyros = [Mpu6050Gyro(p, np.random.default_rng([7, i]), np.random.default_rng([8, i])) for i in range(1000)]
    b0 = np.array([g.turn_on_bias for g in gyros])
    assert np.std(b0) == pytest.approx(p.turn_on_bias_std, rel=0.10)
    # Residual after calibration: the bias at t = 0 minus the estimate. The mean of 5000
    # readings averages the white noise (sigma^2 / 5000) and lags the walking bias (q^2 T / 3).
    residual = np.array([g._bias - g.bias_estimate for g in gyros])
    T = p.calibration_samples * p.calibration_interval
    lsb = 1 / p.sensitivity
    expected = math.sqrt(
        p.white_noise_std**2 / p.calibration_samples
        + p.bias_random_walk**2 * T / 3
        + lsb**2 / 12 / p.calibration_samples
    )
    assert np.std(residual) == pytest.approx(expected, rel=0.10)
    assert abs(np.mean(residual)) < 4 * expected / math.sqrt(len(gyros))


def test_bias_random_walk_increments():
    p = GyroParams(noise_density=0.0)
    g = Mpu6050Gyro(p, np.random.default_rng(3), np.random.default_rng(4))
    _, _, bias = g.read(np.zeros(N))
    steps = np.diff(bias)
    assert np.std(steps) == pytest.approx(p.bias_random_walk * math.sqrt(1 / p.sample_rate), rel=0.10)


def test_yaw_drift_at_rest_matches_the_error_budget():
    p = GyroParams()
    T, n = 10.0, 10_000
    finals = []
    for i in range(300):
        g = Mpu6050Gyro(p, np.random.default_rng([1, i]), np.random.default_rng([2, i]))
        _, yaw, _ = g.read(np.zeros(n))
        finals.append(math.remainder(yaw[-1], 2 * math.pi))
    lsb = 1 / p.sensitivity
    residual_var = (
        p.white_noise_std**2 + lsb**2 / 12
    ) / p.calibration_samples + p.bias_random_walk**2 * p.calibration_samples * p.calibration_interval / 3
    dt = 1 / p.sample_rate
    var = residual_var * T**2 + (p.white_noise_std**2 + lsb**2 / 12) * dt * T + p.bias_random_walk**2 * T**3 / 3
    assert np.std(finals) == pytest.approx(math.sqrt(var), rel=0.10)


def test_esp32_integration_wraps_to_0_2pi():
    p = quiet_gyro()
    g = Mpu6050Gyro(p, np.random.default_rng(0), np.random.default_rng(0))
    assert g.bias_estimate == 0.0
    w = 3.0  # rad/s for 5 s: 15 rad, more than two turns
    rate, yaw, _ = g.read(np.full(5000, w))
    wq = np.round(w * p.sensitivity) / p.sensitivity
    np.testing.assert_allclose(rate, wq)
    assert yaw.min() >= 0 and yaw.max() < 2 * np.pi
    k = np.arange(1, 5001)
    np.testing.assert_allclose(np.exp(1j * yaw), np.exp(1j * k * wq / p.sample_rate), atol=1e-9)
    # a negative rate wraps from 0 to just below 2 pi
    _, yaw, _ = Mpu6050Gyro(p, np.random.default_rng(0), np.random.default_rng(0)).read(np.full(10, -1.0))
    assert 2 * np.pi - 0.011 < yaw[-1] < 2 * np.pi


def test_gyro_saturates_at_full_scale():
    p = quiet_gyro()
    assert math.degrees(p.full_scale) == pytest.approx(500.26, abs=0.01)
    rate, _, _ = Mpu6050Gyro(p, np.random.default_rng(0), np.random.default_rng(0)).read(np.array([20.0, -20.0]))
    np.testing.assert_allclose(rate, [32767 / p.sensitivity, -32768 / p.sensitivity])


def test_gyro_parameters_are_checked():
    with pytest.raises(ValueError, match="calibration_samples"):
        GyroParams(calibration_samples=0)
    with pytest.raises(ValueError, match="calibration_samples"):
        GyroParams(calibration_samples=2.5)
    with pytest.raises(ValueError, match="noise_density"):
        GyroParams(noise_density=-1.0)
    with pytest.raises(ValueError, match="sample_rate"):
        GyroParams(sample_rate=float("nan"))


# ----------------------------------------------------------------------- encoders
def test_encoder_ticks_integrate_to_the_true_wheel_travel_within_one_tick():
    sc = load_scenario("thesis-a")
    run = sc.run(seed=2)
    p, r = sc.params.encoders, sc.params.robot.wheel_radius
    tick = 2 * np.pi * r / p.slots  # wheel travel of one pulse, m
    E, T = run.encoders, run.truth
    for side, truth in (("left", T.wheel_left), ("right", T.wheel_right)):
        travel = np.interp(E.t, T.t, truth) * r
        counted = getattr(E, side) * tick
        assert np.abs(counted - travel).max() < tick
        assert getattr(E, side)[-1] > 80  # the wheels really turned (2.3 s at 2 rev/s, 20 slots: 92)


def test_encoder_ticks_are_whole_and_signed():
    sc = load_scenario("thesis-b")  # turning left in place: left wheel backwards
    run = sc.run(seed=0)
    assert run.encoders.left.dtype == np.int64
    assert run.encoders.left[-1] < -10 and run.encoders.right[-1] > 10
    assert (np.abs(np.diff(run.encoders.left)) <= 2).all()  # 40 pulses/s read at 50 Hz


def test_rpm_equations_10_to_12():
    assert rpm_from_pulses(20, 1.0, 20) == pytest.approx(60.0)  # eq. 10
    assert wheel_angular_speed(60.0) == pytest.approx(2 * np.pi)  # eq. 11
    assert wheel_linear_speed(2 * np.pi, 0.035) == pytest.approx(0.2199114857)  # eq. 12
    v, w = body_velocity(0.1, 0.3, 0.135)  # eqs. 4-5
    assert (v, w) == pytest.approx((0.2, 0.2 / 0.135))
    wl, wr = wheel_speeds_for(0.2, 0.2 / 0.135, 0.035, 0.135)
    assert (wl * 0.035, wr * 0.035) == pytest.approx((0.1, 0.3))


def test_odometry_from_ticks_recovers_the_forward_speed():
    sc = load_scenario("thesis-a")
    run = sc.run(seed=4)
    E = run.encoders
    p, rp = sc.params.encoders, sc.params.robot
    t, v, w = odometry_from_ticks(E.t, E.left, E.right, slots=p.slots, radius=rp.wheel_radius, track=rp.track)
    moving = (t > 2.5) & (t < 4.2)
    # mean over 1.7 s of 1-pulse-quantised speeds: within a few % of 120 RPM x 2 pi / 60 x r
    assert np.mean(v[moving]) == pytest.approx(rp.forward_speed, rel=0.05)
    with pytest.raises(ValueError, match="increasing"):
        odometry_from_ticks([0, 0], [0, 1], [0, 1], slots=20, radius=0.035, track=0.135)
    with pytest.raises(ValueError, match="slots"):
        odometry_from_ticks([0, 1], [0, 1], [0, 1], slots=0, radius=0.035, track=0.135)


def test_encoder_parameters_are_checked():
    with pytest.raises(ValueError, match="slots"):
        EncoderParams(slots=0)
    with pytest.raises(ValueError, match="slots"):
        EncoderParams(slots=20.5)


# -------------------------------------------------------------------------- robot
def test_thesis_command_speeds():
    p = RobotParams()
    assert p.forward_speed == pytest.approx(0.4398, abs=1e-4)  # 120 RPM, r = 35 mm
    assert p.turn_rate == pytest.approx(6.516, abs=1e-3)  # 2 v / L
    assert math.degrees(p.turn_rate) == pytest.approx(373.3, abs=0.1)
    assert p.command_velocity(1) == pytest.approx((p.forward_speed, 0.0))
    assert p.command_velocity(2) == pytest.approx((-p.forward_speed, 0.0))
    assert p.command_velocity(3) == pytest.approx((0.0, p.turn_rate))
    assert p.command_velocity(4) == pytest.approx((0.0, -p.turn_rate))
    assert p.command_velocity(0) == (0.0, 0.0)


def exact_robot(**robot) -> SimParams:
    return SimParams().updated(
        {
            "robot": {
                "wheel_speed_noise": 0.0,
                "slip": 0.0,
                "slip_noise": 0.0,
                "motor_time_constant": 0.0,
                "model": "ideal",
                **robot,
            }
        }
    )


def test_kinematics_follow_equation_6():
    sim = Simulator(box_world(20, 20), params=exact_robot(), seed=0)
    sim.command(1)
    sim.advance(1.0)
    np.testing.assert_allclose(sim.pose, [RobotParams().forward_speed, 0, 0], atol=1e-12)
    sim = Simulator(box_world(20, 20), params=exact_robot(), seed=0)
    v, w, T = 0.3, 0.8, 2.5
    sim.drive(v, w)
    sim.advance(T)
    np.testing.assert_allclose(sim.pose, [v / w * np.sin(w * T), v / w * (1 - np.cos(w * T)), w * T], atol=1e-9)


def test_slip_moves_the_robot_less_than_its_wheels_turn():
    sim = Simulator(box_world(20, 20), params=exact_robot(slip=0.1), seed=0)
    sim.command(1)
    run = sim.advance(2.0)
    wheel_travel = run.truth.wheel_left[-1] * 0.035
    assert run.truth.x[-1] == pytest.approx(0.9 * wheel_travel, rel=1e-3)
    ticks = run.encoders.left[-1] * 2 * np.pi * 0.035 / 20
    assert abs(ticks - wheel_travel) < 2 * np.pi * 0.035 / 20  # the encoder sees the wheel


def test_motor_lag_is_first_order():
    sim = Simulator(box_world(20, 20), params=exact_robot(motor_time_constant=0.05), seed=0)
    sim.command(1)
    run = sim.advance(0.5)
    T = run.truth
    expected = RobotParams().forward_speed * (1 - np.exp(-(np.floor(T.t * 1000) + 0.5) / 1000 / 0.05))
    np.testing.assert_allclose(T.v, expected, rtol=1e-9)


def test_wheel_noise_spreads_the_straight_line():
    # With the default 2 % wheel-speed noise, open-loop driving drifts: heading spread
    # across seeds is far above zero but bounded.
    ends = []
    for seed in range(20):
        sim = load_scenario("thesis-a").simulator(seed)
        sim.command(1)
        sim.advance(2.0)
        ends.append(sim.pose[2])
    assert 0.005 < np.std(ends) < 0.3


def test_robot_parameters_are_checked():
    with pytest.raises(ValueError, match="wheel_radius"):
        RobotParams(wheel_radius=0.0)
    with pytest.raises(ValueError, match="slip"):
        RobotParams(slip=2.0)
    with pytest.raises(TypeError, match="track"):
        RobotParams(track=None)
    assert dataclasses.replace(RobotParams(), track=0.2).turn_rate == pytest.approx(2 * 0.4398 / 0.2, abs=1e-3)


def test_wrap_2pi_never_returns_2pi():
    from lidarmap.sim.sensors import wrap_2pi

    a = wrap_2pi(np.array([-1e-17, -1e-300, 0.0, 2 * np.pi, -np.pi, 7.0]))
    np.testing.assert_allclose(a, [0.0, 0.0, 0.0, 0.0, np.pi, 7.0 - 2 * np.pi])
    assert (a < 2 * np.pi).all()
