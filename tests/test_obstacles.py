"""Board distances measured on the map: synthetic grids with known occupied cells."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap import OccupancyGrid
from lidarmap.obstacles import map_obstacle_distances, occupied_centroid


def grid_with(cells, size=4.0, res=0.04, value=5.0):
    """A grid whose listed (row, col) cells are occupied (log-odds ``value``)."""
    g = OccupancyGrid(size, res)
    lo = g.log_odds
    for i, j in cells:
        lo[i, j] = value
    return g


def centre(g, i, j):
    x0, y0 = g.origin
    return np.array([x0 + (j + 0.5) * g.resolution, y0 + (i + 0.5) * g.resolution])


def test_centroid_of_the_cells_inside_the_window_only():
    # A row of occupied cells (a board) plus a stray cell far away and one just outside the window.
    board = [(57, j) for j in range(52, 60)]  # y centre 0.30 m, x 0.10 .. 0.38 m
    g = grid_with(board + [(10, 10), (57, 62)])
    mid = centre(g, 57, 55) + [0.02, 0.0]  # between cells 55 and 56
    got = occupied_centroid(g, mid, window=0.15)
    inside = [c for c in board + [(57, 62)] if np.hypot(*(centre(g, *c) - mid)) <= 0.15]
    expected = np.mean([centre(g, *c) for c in inside], axis=0)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert (57, 62) not in inside  # 0.26 m away: not the board's
    d = map_obstacle_distances(g, (0.0, 0.0), {"A": mid}, window=0.15)
    assert d["A"] == pytest.approx(math.hypot(*expected), abs=1e-12)


def test_distance_is_from_the_sensor_position_and_follows_the_map_not_the_hint():
    g = grid_with([(60, 50), (60, 51)])  # centres (0.02, 0.42) and (0.06, 0.42)
    sensor = (0.04, -0.10)
    # The hint is off by 8 cm: the distance is still the map's, 0.52 m.
    d = map_obstacle_distances(g, sensor, {"B": (0.12, 0.40)}, window=0.15)
    assert d["B"] == pytest.approx(0.52, abs=1e-12)


def test_no_occupied_cell_or_window_off_the_grid_gives_none():
    g = grid_with([(57, 55)])
    d = map_obstacle_distances(g, (0.0, 0.0), {"near": centre(g, 57, 55), "empty": (-1.0, -1.0), "off": (9.0, 9.0)})
    assert d["near"] is not None and d["empty"] is None and d["off"] is None


def test_threshold_free_and_unknown_cells_do_not_count():
    g = grid_with([(57, 55)], value=0.1)  # p = 0.525: occupied at 0.5, not at 0.6
    lo = g.log_odds
    lo[57, 56] = -3.0  # free
    mid = centre(g, 57, 55)
    assert map_obstacle_distances(g, (0.0, 0.0), {"A": mid})["A"] == pytest.approx(math.hypot(*mid))
    assert map_obstacle_distances(g, (0.0, 0.0), {"A": mid}, threshold=0.6)["A"] is None


def test_a_board_inserted_by_ray_casting_is_measured_within_half_a_cell():
    """Hits along a board's face at y = 0.30 m (a cell centre) and x in [0.0, 0.47] m."""
    g = OccupancyGrid(4.0, 0.04)
    face = np.column_stack([np.linspace(0.0, 0.47, 80), np.full(80, 0.30)])
    for _ in range(3):
        g.insert((0.0, 0.0, 0.0), face)
    mid = np.array([0.235, 0.30])
    d = map_obstacle_distances(g, (0.0, 0.0), {"A": mid})["A"]
    assert abs(d - math.hypot(*mid)) <= 0.02


@pytest.mark.parametrize("kwargs, err", [
    (dict(window=0.0), ValueError), (dict(window=-1.0), ValueError), (dict(window=float("nan")), ValueError),
    (dict(window="big"), TypeError), (dict(threshold=1.0), ValueError),
])
def test_bad_options(kwargs, err):
    g = grid_with([(57, 55)])
    with pytest.raises(err, match="window|threshold"):
        map_obstacle_distances(g, (0.0, 0.0), {"A": (0.2, 0.3)}, **kwargs)


def test_bad_points_and_midpoints():
    g = grid_with([(57, 55)])
    with pytest.raises(ValueError, match="sensor_position"):
        map_obstacle_distances(g, (0.0, 0.0, 0.0), {"A": (0.2, 0.3)})
    with pytest.raises(ValueError, match="sensor_position"):
        map_obstacle_distances(g, (float("nan"), 0.0), {"A": (0.2, 0.3)})
    with pytest.raises(ValueError, match=r"midpoints\['A'\]"):
        map_obstacle_distances(g, (0.0, 0.0), {"A": (0.2,)})
    with pytest.raises(TypeError, match="midpoints"):
        map_obstacle_distances(g, (0.0, 0.0), [(0.2, 0.3)])
