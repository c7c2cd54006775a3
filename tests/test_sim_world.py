"""Worlds and scenarios: the thesis's test bed against Tables 2-3, the ray caster against
analytic distances and brute force, and the world file format's errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml

from lidarmap import _core
from lidarmap.sim import World, list_scenarios, list_worlds, load_scenario, load_world
from lidarmap.sim.world import WORLDS_DIR

TABLE_2 = {"A": 0.380, "B": 0.627, "C": 0.802}  # thesis Table 2, scenario A (m)
TABLE_3 = {"A": 0.972, "B": 0.380, "C": 0.470, "D": 0.520, "E": 0.982}  # Table 3, scenario B
TABLE_SIZE = (2.000, 0.920)  # m
BOARD_SIZE = (0.470, 0.020)  # m


def brute_force_cast(segments, origins, angles, max_range):
    """Independent reference: every ray against every segment, in NumPy."""
    d = np.column_stack([np.cos(angles), np.sin(angles)])[:, None, :]
    a, e = segments[None, :, :2], (segments[:, 2:] - segments[:, :2])[None]
    w = a - origins[:, None, :]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        s = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    ok = (den != 0) & (s >= -1e-12) & (s <= 1 + 1e-12) & (t >= 0) & (t <= max_range)
    t = np.where(ok, t, np.inf)
    return t.min(axis=1), np.where(np.isfinite(t.min(axis=1)), t.argmin(axis=1), -1)


def rectangles_overlap(ca, cb) -> bool:
    """Separating-axis test for two convex quadrilaterals given by their corners."""
    for poly in (ca, cb):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            n = np.array([-edge[1], edge[0]])
            pa, pb = ca @ n, cb @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


# ------------------------------------------------------------------ thesis test bed
@pytest.mark.parametrize("name,table", [("thesis-a", TABLE_2), ("thesis-b", TABLE_3)])
def test_board_distances_match_the_thesis_tables(name, table):
    sc = load_scenario(name)
    dist = sc.obstacle_distances()
    assert set(dist) == set(table)
    for board, expected in table.items():
        assert dist[board] == pytest.approx(expected, abs=1e-3), board
    assert sc.reference_distances == table


@pytest.mark.parametrize("name", ["thesis-a", "thesis-b"])
def test_boards_lie_on_the_table_without_overlapping(name):
    sc = load_scenario(name)
    floor = sc.world.floor
    assert tuple(floor.size) == pytest.approx(TABLE_SIZE)
    boards = [sc.world.obstacle(n).rectangle for n in sc.world.landmark_names()]
    for b in boards:
        assert tuple(b.size) == pytest.approx(BOARD_SIZE)
        assert floor.contains(b.corners).all()
    for a, b in itertools.combinations(boards, 2):
        assert not rectangles_overlap(a.corners, b.corners)
    # The robot's footprint at the start is on the table and clear of every board.
    r = sc.params.robot.body_radius
    assert floor.contains(sc.start[:2]).all()
    assert sc.world.distance_to_obstacles(sc.start[None, :2])[0] > r


@pytest.mark.parametrize("name", ["thesis-a", "thesis-b"])
def test_every_board_midpoint_is_seen_first_within_the_1m_limit(name):
    sc = load_scenario(name)
    p = sc.sensor_start
    limit = sc.params.lidar.range_limit
    assert limit == 1.0
    mids = sc.world.landmark_midpoints(p)
    for board, mid in mids.items():
        d = mid - p
        r, seg = sc.world.cast(p[None], np.array([np.arctan2(d[1], d[0])]), 10.0)
        owner = sc.world.obstacles[sc.world.segment_owner[seg[0]]].name
        assert owner == board, f"board {board} is hidden behind {owner}"
        assert r[0] == pytest.approx(np.hypot(*d), abs=1e-9)
        assert r[0] < limit


def test_the_table_has_no_walls_so_beyond_the_boards_nothing_is_hit():
    sc = load_scenario("thesis-a")
    # Straight ahead along the path there is no board: no hit at any range.
    r, seg = sc.world.cast(np.zeros((1, 2)), np.zeros(1), 100.0)
    assert seg[0] == -1 and np.isinf(r[0])
    assert all(o.rectangle is not None for o in sc.world.obstacles)  # only the boards


def test_thesis_a_drives_past_board_c_and_thesis_b_turns_once_in_place():
    a = load_scenario("thesis-a")
    run = a.run(seed=0)
    c_end = a.world.obstacle("C").rectangle.corners[:, 0].max()
    assert run.truth.x[-1] > c_end
    assert a.world.floor.contains(np.column_stack([run.truth.x, run.truth.y])).all()
    b = load_scenario("thesis-b")
    ideal = b.params.updated({"robot": {"model": "ideal"}})
    run = b.run(seed=0, params=ideal)
    turn = np.unwrap(run.truth.theta)[-1] - run.truth.theta[0]
    assert turn == pytest.approx(2 * np.pi, rel=0.05)  # one turn, less the wheels' slip and noise
    assert np.hypot(run.truth.x, run.truth.y).max() < 0.02  # about its own origin
    # The realistic robot's effective track is 5-10 % wider on a turn in place and it slips
    # more while turning: it falls short of the nominal turn by about that much.
    run = b.run(seed=0)
    turn = np.unwrap(run.truth.theta)[-1] - run.truth.theta[0]
    assert 0.8 * 2 * np.pi < turn < 0.97 * 2 * np.pi
    assert np.hypot(run.truth.x, run.truth.y).max() < 0.02


# --------------------------------------------------------------------- ray casting
def test_cast_inside_a_box_matches_analytic_distances():
    w = World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [2.0, 1.0]}]})
    a = np.linspace(-np.pi, np.pi, 1001)[:-1] + 1e-3
    r, seg = w.cast(np.zeros((len(a), 2)), a, 10.0)
    expected = np.minimum(1.0 / np.abs(np.cos(a)), 0.5 / np.abs(np.sin(a)))
    np.testing.assert_allclose(r, expected, rtol=0, atol=1e-12)
    assert (seg >= 0).all()


def test_cast_at_a_circle_matches_the_inscribed_polygon():
    w = World.from_dict({"obstacles": [{"shape": "circle", "center": [1.0, 2.0], "radius": 0.5, "sides": 36}]})
    a = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    r, _ = w.cast(np.tile([1.0, 2.0], (len(a), 1)), a, 5.0)
    half = np.pi / 36
    offset = np.mod(a, 2 * half) - half
    np.testing.assert_allclose(r, 0.5 * np.cos(half) / np.cos(offset), atol=1e-12)


@pytest.mark.parametrize("name", ["office", "cluttered-room", "thesis-b"])
def test_grid_caster_equals_brute_force(name):
    w = load_world(name)
    rng = np.random.default_rng(4)
    lo, hi = w.bounds[:2] - 1.0, w.bounds[2:] + 1.0
    n = 3000
    origins = rng.uniform(lo, hi, size=(n, 2))
    angles = rng.uniform(-np.pi, np.pi, n)
    angles[::7] = np.round(angles[::7] / (np.pi / 2)) * (np.pi / 2)  # some along the axes
    r, seg = w.cast(origins, angles, 12.0)
    r_ref, seg_ref = brute_force_cast(w.segments, origins, angles, 12.0)
    np.testing.assert_array_equal(seg, seg_ref)
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-12)
    # and the C++ reference agrees bit for bit
    r_cpp, seg_cpp = _core.cast_brute_force(w.segments, origins, angles, 12.0)
    np.testing.assert_array_equal(seg, seg_cpp)
    np.testing.assert_array_equal(r, r_cpp)


def test_cast_rejects_bad_input():
    w = load_world("thesis-a")
    with pytest.raises(ValueError, match="origins"):
        w.cast(np.zeros((3, 3)), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="same length"):
        w.cast(np.zeros((3, 2)), np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="angles"):
        w.cast(np.zeros((1, 2)), np.array([np.nan]), 1.0)
    with pytest.raises(ValueError, match="max_range"):
        w.cast(np.zeros((1, 2)), np.zeros(1), -1.0)
    with pytest.raises(ValueError, match="origins"):
        w.cast(np.array([[np.inf, 0.0]]), np.zeros(1), 1.0)


# ------------------------------------------------------------------- world files
def test_shipped_worlds_and_scenarios_load():
    assert {"thesis-a", "thesis-b", "office", "cluttered-room"} <= set(list_worlds())
    assert {"thesis-a", "thesis-b", "office-loop", "cluttered-room"} <= set(list_scenarios())
    office = load_world("office")
    assert tuple(office.floor.size) == (20.0, 15.0)
    for name in list_scenarios():
        sc = load_scenario(name)
        assert sc.world.floor.contains(sc.start[:2]).all()


def test_world_round_trips_through_its_dict(tmp_path):
    w = load_world("office")
    path = tmp_path / "copy.yaml"
    path.write_text(yaml.safe_dump(w.to_dict()))
    w2 = load_world(path)
    np.testing.assert_array_equal(w.segments, w2.segments)
    assert w2.landmark_names() == w.landmark_names()


def test_angle_deg_equals_angle_in_radians():
    a = World.from_dict({"obstacles": [{"shape": "rectangle", "center": [1, 1], "size": [1, 0.1], "angle_deg": 30}]})
    b = World.from_dict(
        {"obstacles": [{"shape": "rectangle", "center": [1, 1], "size": [1, 0.1], "angle": np.radians(30)}]}
    )
    np.testing.assert_allclose(a.segments, b.segments, atol=1e-15)


@pytest.mark.parametrize(
    "spec,match",
    [
        ({"shape": "triangle"}, "shape must be one of"),
        ({"shape": "rectangle", "center": [0, 0], "size": [1, -1]}, "size must be positive"),
        ({"shape": "rectangle", "center": [0], "size": [1, 1]}, "center must be a pair"),
        ({"shape": "rectangle", "center": [0, 0], "size": [1, 1], "angle": 0, "angle_deg": 0}, "not both"),
        ({"shape": "polyline", "points": [[0, 0]]}, "at least 2 points"),
        ({"shape": "polyline", "points": [[0, 0], [0, 0]]}, "zero-length"),
        ({"shape": "polyline", "points": [[0, 0, 0], [1, 1, 1]]}, "shape \\(N, 2\\)"),
        ({"shape": "circle", "center": [0, 0], "radius": 0}, "radius must be positive"),
        ({"shape": "circle", "center": [0, 0], "radius": 1, "sides": 2}, "sides must be"),
        ("just text", "must be a mapping"),
    ],
)
def test_bad_obstacles_are_refused_with_the_reason(spec, match):
    with pytest.raises(ValueError, match=match):
        World.from_dict({"obstacles": [spec]})


def test_bad_world_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown world keys"):
        World.from_dict({"obstacles": [], "walls": []})
    dup = {"obstacles": [{"name": "A", "shape": "circle", "center": [0, 0], "radius": 1}] * 2}
    with pytest.raises(ValueError, match="unique"):
        World.from_dict(dup)
    bad = tmp_path / "bad.yaml"
    bad.write_text("obstacles: [unclosed")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_world(bad)
    with pytest.raises(ValueError, match="no world named"):
        load_world("no-such-world")
    with pytest.raises(ValueError, match="no scenario named"):
        load_scenario("no-such-scenario")
    with pytest.raises(FileNotFoundError):
        load_world(tmp_path / "missing.yaml")


def test_bad_scenario_files_are_refused(tmp_path):
    base = yaml.safe_load((WORLDS_DIR.parent / "scenarios" / "thesis-a.yaml").read_text())
    cases = [
        ({"plan": {"type": "teleport"}}, "type must be"),
        ({"plan": {"type": "commands", "steps": [{"duration": 1, "command": 7}]}}, "code must be 0-4"),
        ({"plan": {"type": "commands", "steps": [{"duration": -1, "command": 0}]}}, "duration must be"),
        ({"plan": {"type": "commands", "steps": [{"duration": 1}]}}, "either a command"),
        ({"start": [0, 0]}, "start must be a pose"),
        ({"params": {"lidar": {"scan_rate": 20}}}, "6-12 Hz"),
        ({"params": {"lidar": {"colour": "red"}}}, "unknown LidarParams keys"),
        ({"params": {"radio": {}}}, "unknown keys"),
        ({"reference": {"distances": {"Z": 1.0}}}, "boards the world lacks"),
        ({"teleporter": True}, "unknown scenario keys"),
    ]
    for change, match in cases:
        path = tmp_path / "s.yaml"
        path.write_text(yaml.safe_dump({**base, **change}))
        with pytest.raises((ValueError, TypeError), match=match):
            load_scenario(path)


def test_a_scenario_file_may_name_its_world_by_relative_path(tmp_path):
    (tmp_path / "room.yaml").write_text(
        yaml.safe_dump({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [4, 4]}]})
    )
    (tmp_path / "s.yaml").write_text(
        yaml.safe_dump({"world": "room.yaml", "plan": {"type": "commands", "steps": [{"duration": 0.5, "command": 1}]}})
    )
    sc = load_scenario(tmp_path / "s.yaml")
    assert len(sc.world.segments) == 4
    run = sc.run(seed=0)
    assert len(run.lidar) == 2500
