"""The realistic robot: per-robot systematic errors, slip that grows, single-channel encoders."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap.sim import SimParams, Simulator, World, load_scenario
from lidarmap.sim.robot import RobotErrors, RobotParams


def open_floor() -> World:
    return World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [40.0, 40.0]}]})


def test_each_robot_draws_its_errors_within_the_stated_bounds():
    p = RobotParams()
    draws = [RobotErrors.draw(p, np.random.default_rng(s)) for s in range(200)]
    radii = np.array([d.wheel_radii for d in draws])
    tracks = np.array([d.turn_track for d in draws])
    assert np.abs(radii / p.wheel_radius - 1).max() <= p.wheel_radius_error
    assert np.abs(radii[:, 0] - radii[:, 1]).max() / p.wheel_radius > 0.8 * 2 * p.wheel_radius_error  # up to ~1 %
    assert (tracks >= p.track * 1.05 - 1e-12).all() and (tracks <= p.track * 1.10 + 1e-12).all()
    ideal = RobotErrors.draw(RobotParams(model="ideal"), np.random.default_rng(0))
    assert ideal == RobotErrors((p.wheel_radius, p.wheel_radius), p.track)
    sims = [Simulator(open_floor(), seed=s) for s in (0, 1)]
    assert sims[0].robot_errors != sims[1].robot_errors
    assert Simulator(open_floor(), seed=0).robot_errors == sims[0].robot_errors  # a function of the seed
    assert sims[0].meta()["robot_errors"]["turn_track"] == sims[0].robot_errors.turn_track


def test_the_model_is_checked():
    with pytest.raises(ValueError, match="RobotParams.model must be one of"):
        RobotParams(model="perfect")
    with pytest.raises(ValueError, match="track_turn_error"):
        RobotParams(track_turn_error=-0.1)


def quiet(**robot) -> SimParams:
    return SimParams().updated({"robot": {"wheel_speed_noise": 0.0, "slip_noise": 0.0, **robot}})


def test_a_turn_in_place_falls_short_by_the_effective_track_and_the_turning_slip():
    p = quiet(
        slip=0.0, slip_per_acceleration=0.0, slip_per_turn_rate=0.0, motor_time_constant=0.0, wheel_radius_error=0.0
    )
    sim = Simulator(open_floor(), params=p, seed=3)
    sim.command(3)
    sim.advance(1.0)
    turned = sim._drive.theta
    assert turned == pytest.approx(p.robot.turn_rate * p.robot.track / sim.robot_errors.turn_track, rel=1e-9)
    # Straight ahead the track plays no part.
    sim = Simulator(open_floor(), params=p, seed=3)
    sim.command(1)
    sim.advance(1.0)
    assert sim.pose[2] == pytest.approx(0.0, abs=1e-12)
    # Turning slip: the faster the turn, the larger the fraction lost.
    lost = []
    for omega in (1.0, 4.0):
        q = quiet(
            slip=0.0, slip_per_acceleration=0.0, motor_time_constant=0.0, wheel_radius_error=0.0, track_turn_error=0.0
        )
        sim = Simulator(open_floor(), params=q, seed=0)
        sim.drive(0.0, omega)
        sim.advance(1.0)
        lost.append(1.0 - sim._drive.theta / omega)
    assert lost[0] == pytest.approx(q.robot.slip_per_turn_rate * 1.0, rel=1e-6)
    assert lost[1] == pytest.approx(q.robot.slip_per_turn_rate * 4.0, rel=1e-6)


def test_unequal_wheels_curve_a_straight_command():
    sim = Simulator(open_floor(), params=quiet(slip=0.0, slip_per_acceleration=0.0), seed=0)
    (rl, rr), _ = sim.robot_errors.wheel_radii, None
    sim.command(1)
    sim.advance(2.0)
    expected = (rr - rl) * sim.params.robot.command_wheel_speeds(1)[0] * 2.0 / sim.params.robot.track
    assert sim._drive.theta == pytest.approx(expected, rel=0.05, abs=2e-4)  # heading drift of unequal radii


def test_single_channel_encoders_count_by_the_commanded_direction():
    # Reverse while the wheels still turn forwards (motor lag): the UNO counts those pulses
    # backwards. The ideal robot's encoders know the direction.
    counts = {}
    for model in ("realistic", "ideal"):
        sim = Simulator(open_floor(), params=quiet(model=model, motor_time_constant=0.1), seed=0)
        sim.command(1)
        a = sim.advance(1.0)
        sim.command(2)
        b = sim.advance(1.0)
        counts[model] = (a.encoders.left[-1], b.encoders.left, b.truth.wheel_left)
    fwd, after, wheel = counts["realistic"]
    slots = 20 / (2 * math.pi)
    assert fwd == pytest.approx(counts["ideal"][0], abs=1)
    assert (np.diff(after) <= 0).all()  # every pulse after the reversal counts backwards
    # The wheel turned on forwards for about tau x speed before it reversed: those pulses
    # are counted backwards too, so the count ends below the wheel's true rotation.
    overrun = (wheel.max() - wheel[0]) * slots
    assert overrun > 1
    assert after[-1] < wheel[-1] * slots - overrun
    ideal_after, ideal_wheel = counts["ideal"][1], counts["ideal"][2]
    assert abs(ideal_after[-1] - ideal_wheel[-1] * slots) <= 1


def test_the_stream_does_not_depend_on_how_the_run_is_cut():
    sc = load_scenario("thesis-b")
    whole = sc.simulator(seed=2)
    whole.command(3)
    one = whole.advance(1.0)
    cut = sc.simulator(seed=2)
    cut.command(3)
    parts = [cut.advance(0.013) for _ in range(int(1.0 / 0.013))] + [cut.advance(1.0 - 0.013 * int(1.0 / 0.013))]
    left = np.concatenate([p.encoders.left for p in parts])
    np.testing.assert_array_equal(left, one.encoders.left)
    np.testing.assert_allclose(cut.pose, whole.pose, atol=1e-12)
