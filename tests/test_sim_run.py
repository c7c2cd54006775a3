"""Simulated runs: determinism, stepping with live commands, stream rates and the larger worlds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap.recording import VELOCITY_COMMAND, LidarSamples, Recording
from lidarmap.sim import CommandPlan, PlanStep, SimParams, Simulator, WaypointPlan, load_scenario, load_world


def test_same_seed_same_stream_different_seed_different():
    sc = load_scenario("thesis-a")
    a, b, c = sc.run(seed=11), sc.run(seed=11), sc.run(seed=12)
    assert a.equals(b)
    for name in ("lidar", "gyro", "encoders", "truth"):
        assert not getattr(a, name).equals(getattr(c, name)), name
    assert not np.array_equal(a.lidar.range, c.lidar.range)
    assert a.commands.equals(c.commands)  # the plan is the same


def test_stepping_in_any_chunks_gives_the_same_stream():
    sc = load_scenario("thesis-b")
    whole = sc.run(seed=3)
    sim = sc.simulator(seed=3)
    rng = np.random.default_rng(0)
    parts = []
    for step in sc.plan.steps:
        step.apply(sim)
        left = step.duration
        while left > 0:
            d = min(float(rng.uniform(0.0, 0.05)), left)
            parts.append(sim.advance(d))
            left -= d
    chunked = Recording.concatenate(parts, meta=whole.meta)
    for name, stream in whole.streams().items():
        assert stream.equals(getattr(chunked, name)), name


def test_live_commands_equal_the_plan_that_holds_them():
    # Commands arriving during a run, as the robot server receives them, give the same
    # stream as a plan with those commands and durations.
    world = load_world("thesis-b")
    timeline = [(0.3, 1), (0.25, 3), (0.4, ("v", 0.2, -0.7)), (0.2, 2), (0.35, 0)]
    live = Simulator(world, seed=9)
    parts = []
    for duration, cmd in timeline:
        if isinstance(cmd, tuple):
            live.drive(cmd[1], cmd[2])
        else:
            live.command(cmd)
        for _ in range(5):
            parts.append(live.advance(duration / 5))
    plan = CommandPlan(
        tuple(PlanStep(d, None, c[1], c[2]) if isinstance(c, tuple) else PlanStep(d, c) for d, c in timeline)
    )
    planned = Simulator(world, seed=9).run(plan)
    assert Recording.concatenate(parts).equals(planned, meta=False)
    cmds = planned.commands
    np.testing.assert_allclose(cmds.t, [0.0, 0.3, 0.55, 0.95, 1.15])
    np.testing.assert_array_equal(cmds.code, [1, 3, VELOCITY_COMMAND, 2, 0])
    assert cmds.v[2] == 0.2 and cmds.omega[2] == -0.7
    assert cmds.omega[1] == pytest.approx(live.params.robot.turn_rate)
    assert live.last_command == (0, 0.0, 0.0)


def test_stream_rates_and_sample_times():
    sim = Simulator(load_world("thesis-a"), seed=0)
    run = sim.advance(2.0)
    assert (len(run.lidar), len(run.gyro), len(run.encoders), len(run.truth)) == (10_000, 2000, 100, 200)
    np.testing.assert_allclose(run.lidar.t, np.arange(10_000) / 5000.0)
    np.testing.assert_allclose(run.gyro.t, np.arange(2000) / 1000.0)
    # 1000 tiny steps add up exactly: the remainder is carried
    sim = Simulator(load_world("thesis-a"), seed=0)
    n = sum(len(sim.advance(1e-4).lidar) for _ in range(1000))
    assert n == 500 and sim.time == pytest.approx(0.1)
    assert len(sim.advance(0.0).lidar) == 0


def test_gyro_yaw_follows_the_true_heading_through_a_turn():
    run = load_scenario("thesis-b").run(seed=5)
    yaw_true = np.interp(run.gyro.t, run.truth.t, np.unwrap(run.truth.theta))
    err = np.angle(np.exp(1j * (run.gyro.yaw - yaw_true)))
    assert np.abs(err).max() < math.radians(1.0)
    assert run.gyro.yaw.min() >= 0 and run.gyro.yaw.max() < 2 * np.pi


def test_the_run_meta_describes_the_run():
    sc = load_scenario("thesis-a")
    run = sc.run(seed=4)
    m = run.meta
    assert m["source"] == "lidarmap.sim" and m["seed"] == 4 and m["scenario"] == "thesis-a"
    assert m["params"]["lidar"]["range_limit"] == 1.0
    assert m["reference"]["distances"] == {"A": 0.38, "B": 0.627, "C": 0.802}
    assert SimParams.from_dict(m["params"]) == sc.params
    assert m["world"]["name"] == "thesis-a"


def test_software_limit_keeps_only_the_boards():
    run = load_scenario("thesis-a").run(seed=1)
    r = run.lidar.range
    assert r.max() <= 1.0 and (r > 0).mean() > 0.2


@pytest.mark.parametrize("name,final", [("office-loop", (9.0, 3.9)), ("cluttered-room", (6.8, 1.2))])
def test_larger_worlds_drive_their_loops_without_touching_anything(name, final):
    sc = load_scenario(name)
    run = sc.run(seed=0)
    T = run.truth
    xy = np.column_stack([T.x, T.y])
    assert sc.world.distance_to_obstacles(xy).min() > sc.params.robot.body_radius + 0.1
    assert np.hypot(*(xy[-1] - final)) < 0.15
    path_length = np.hypot(*np.diff(xy, axis=0).T).sum()
    assert path_length > 0.9 * (sc.plan.duration_from(sc.start) - 2.0) * sc.plan.speed
    assert (run.lidar.range > 0).mean() > 0.9  # a room: almost every beam returns


def test_bad_commands_and_steps_are_refused():
    sim = Simulator(load_world("thesis-a"), seed=0)
    for bad in (5, -1, True, 1.0, "1"):
        with pytest.raises(ValueError, match="code must be one of"):
            sim.command(bad)
    for v, w in ((float("nan"), 0.0), (0.0, float("inf")), ("fast", 0.0)):
        with pytest.raises(ValueError, match="must be a finite number"):
            sim.drive(v, w)
    for bad in (-0.1, float("nan"), float("inf"), "1s"):
        with pytest.raises(ValueError, match="duration"):
            sim.advance(bad)
    assert sim.time == 0.0  # nothing happened


def test_bad_simulator_arguments_are_refused():
    world = load_world("thesis-a")
    with pytest.raises(TypeError, match="world"):
        Simulator("thesis-a")
    with pytest.raises(ValueError, match="seed"):
        Simulator(world, seed=-1)
    with pytest.raises(ValueError, match="seed"):
        Simulator(world, seed=1.5)
    with pytest.raises(ValueError, match="start"):
        Simulator(world, start=(0.0, 0.0))
    with pytest.raises(TypeError, match="params"):
        Simulator(world, params={"lidar": {}})
    with pytest.raises(TypeError, match="lidar"):
        SimParams(lidar={"scan_rate": 8})
    with pytest.raises(ValueError, match="physics_rate"):
        SimParams(physics_rate=0)


def test_bad_plans_are_refused():
    with pytest.raises(ValueError, match="points"):
        WaypointPlan(points=[])
    with pytest.raises(ValueError, match="speed"):
        WaypointPlan(points=[[0, 0], [1, 0]], speed=0)
    with pytest.raises(ValueError, match="laps"):
        WaypointPlan(points=[[0, 0], [1, 0]], laps=0)
    with pytest.raises(ValueError, match="code"):
        PlanStep(1.0, 9)


def test_a_plan_that_cannot_finish_warns_and_stops():
    plan = WaypointPlan(points=[[50.0, 0.0]], timeout=2.0, hold_start=0.0, hold_end=0.0)
    sim = Simulator(load_world("thesis-a"), seed=0)
    with pytest.warns(RuntimeWarning, match="timed out"):
        run = sim.run(plan)
    assert run.duration == pytest.approx(2.0, abs=0.15)
    assert sim.last_command[0] == 0  # stopped at the end


def test_recording_streams_check_their_columns():
    with pytest.raises(ValueError, match="rows"):
        LidarSamples(t=np.zeros(3), angle=np.zeros(3), range=np.zeros(2), quality=np.zeros(3))
    with pytest.raises(ValueError, match="one-dimensional"):
        LidarSamples(t=np.zeros((3, 1)), angle=np.zeros(3), range=np.zeros(3), quality=np.zeros(3))
    with pytest.raises(ValueError, match="whole numbers"):
        LidarSamples(t=np.zeros(1), angle=np.zeros(1), range=np.zeros(1), quality=np.array([0.5]))
    with pytest.raises(TypeError, match="numbers"):
        LidarSamples(t=np.array(["a"]), angle=np.zeros(1), range=np.zeros(1), quality=np.zeros(1))
    with pytest.raises(TypeError, match="LidarSamples"):
        Recording(lidar=np.zeros(3))
