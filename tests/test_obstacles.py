"""Board distances measured on the map: synthetic grids with known occupied cells."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap import OccupancyGrid
from lidarmap.obstacles import face_cells, map_obstacle_distances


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


def test_only_the_cells_inside_the_window_count():
    # A row of occupied cells (a board) plus a stray cell far away and one just outside the window.
    board = [(57, j) for j in range(52, 60)]  # y centre 0.30 m, x 0.10 .. 0.38 m
    g = grid_with(board + [(10, 10), (57, 62)])
    mid = centre(g, 57, 55) + [0.02, 0.0]  # between cells 55 and 56
    inside = [c for c in board + [(57, 62)] if np.hypot(*(centre(g, *c) - mid)) <= 0.15]
    assert (57, 62) not in inside  # 0.26 m away: not the board's
    got = face_cells(g, mid, (0.0, 0.0), window=0.15)
    np.testing.assert_allclose(sorted(map(tuple, got)), sorted(tuple(centre(g, *c)) for c in inside), atol=1e-12)
    expected = np.mean([centre(g, *c) for c in inside], axis=0)
    d = map_obstacle_distances(g, (0.0, 0.0), {"A": mid}, window=0.15)
    assert d["A"] == pytest.approx(math.hypot(*expected), abs=1e-12)


@pytest.mark.parametrize("side", ["below", "above", "left", "right"])
def test_the_face_is_the_near_edge_of_a_thick_band_whatever_side_the_sensor_is_on(side):
    """A board three cells thick: only the row (or column) facing the sensor is its face."""
    rows = {"below": (57, 58, 59), "above": (59, 58, 57)}  # face row first
    if side in rows:
        cells = [(i, j) for i in rows[side] for j in range(50, 60)]
        sensor = {"below": (0.20, -0.30), "above": (0.20, 0.90)}[side]
        face = [(rows[side][0], j) for j in range(50, 60)]
    else:
        cols = {"left": (57, 58, 59), "right": (59, 58, 57)}[side]
        cells = [(i, j) for j in cols for i in range(50, 60)]
        sensor = {"left": (-0.50, 0.20), "right": (0.90, 0.20)}[side]
        face = [(i, cols[0]) for i in range(50, 60)]
    g = grid_with(cells)
    mid = np.mean([centre(g, *c) for c in cells], axis=0)
    got = face_cells(g, mid, sensor, window=0.3)
    np.testing.assert_allclose(sorted(map(tuple, got)), sorted(tuple(centre(g, *c)) for c in face), atol=1e-12)
    face_mid = np.mean([centre(g, *c) for c in face], axis=0)
    d = map_obstacle_distances(g, sensor, {"A": mid}, window=0.3)["A"]
    assert d == pytest.approx(math.hypot(*(face_mid - sensor)), abs=1e-12)
    # The centroid of the band lies one cell (4 cm) further: the old measurement's error.
    assert math.hypot(*(mid - sensor)) - d == pytest.approx(0.04, abs=1e-9)


def test_an_oblique_board_is_measured_on_its_face():
    """A board at 30 degrees drawn two cells thick: the face cells are its near staircase."""
    g = OccupancyGrid(4.0, 0.02)
    a = math.radians(30.0)
    axis, normal = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    face_mid = np.array([0.40, 0.10])
    sensor = face_mid - 0.5 * normal  # 0.5 m in front of the face, looking along +normal
    lo = g.log_odds
    for t in np.linspace(-0.2, 0.2, 400):
        for depth in np.linspace(0.0, 0.05, 11):  # 5 cm of occupied cells behind the face
            i, j = g.cell(*(face_mid + t * axis + depth * normal))
            lo[i, j] = 5.0
    d = map_obstacle_distances(g, sensor, {"A": face_mid})["A"]
    assert abs(d - 0.5) <= 0.5 * g.resolution * math.sqrt(2)  # within half a cell diagonal
    band = _centroid_distance(g, face_mid, sensor)
    assert band - 0.5 > 0.02  # the band's centroid is 2.5 cm deep


def _centroid_distance(g, mid, sensor, window=0.15):
    """The centroid of every occupied cell in the window (the measurement this module replaced)."""
    x0, y0 = g.origin
    ii, jj = np.nonzero(g.probability() > 0.5)
    xy = np.column_stack([x0 + (jj + 0.5) * g.resolution, y0 + (ii + 0.5) * g.resolution])
    xy = xy[np.hypot(*(xy - mid).T) <= window]
    return math.hypot(*(xy.mean(axis=0) - sensor))


def test_range_noise_does_not_push_the_face_back():
    """A sensor at the origin sees a face at y = 0.38 m through 2 cm of Gaussian range noise,
    scan after scan: the occupied band grows behind the face (no ray ever clears a cell
    there), but its near edge stays at the face."""
    rng = np.random.default_rng(7)
    g = OccupancyGrid(4.0, 0.02)
    bearings = np.radians(np.arange(50.0, 130.0, 0.576))
    true_r = 0.38 / np.sin(bearings)
    for _ in range(32):  # 4 s at 8 revolutions per second
        r = true_r + 0.02 * rng.standard_normal(bearings.size)
        g.insert((0.0, 0.0, 0.0), np.column_stack([r * np.cos(bearings), r * np.sin(bearings)]))
    mid = np.array([0.0, 0.38])
    d = map_obstacle_distances(g, (0.0, 0.0), {"B": mid})["B"]
    assert abs(d - 0.38) <= 0.5 * g.resolution
    assert _centroid_distance(g, mid, (0.0, 0.0)) - 0.38 > 0.02  # the band's centroid: 2-3 cm long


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


@pytest.mark.parametrize(
    "kwargs, err",
    [
        (dict(window=0.0), ValueError),
        (dict(window=-1.0), ValueError),
        (dict(window=float("nan")), ValueError),
        (dict(window="big"), TypeError),
        (dict(threshold=1.0), ValueError),
    ],
)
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
