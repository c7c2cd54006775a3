"""A stationary revolution of the virtual robot, inserted into the core occupancy grid,
puts occupied cells where the world has its boards (thesis scenario A, Fig. 21)."""

from __future__ import annotations

import numpy as np
import pytest

from lidarmap import OccupancyGrid
from lidarmap.sim import load_scenario

S, C = 4.0, 0.04  # grid side and cell (m), the thesis's 100 x 100 map (eq. 31/32)


def cell_centres(shape):
    """(rows, cols, 2) centres of the cells: row i from y, column j from x (eq. 32)."""
    i, j = np.indices(shape)
    return np.stack([-S / 2 + (j + 0.5) * C, -S / 2 + (i + 0.5) * C], axis=-1)


@pytest.mark.parametrize("name", ["thesis-a", "thesis-b"])
def test_stationary_revolution_marks_the_boards(name):
    sc = load_scenario(name)
    run = sc.run(seed=0)
    rev = run.lidar.between(0.0, 1.0 / sc.params.lidar.scan_rate)  # one revolution, robot at rest
    assert len(rev) == 625
    ok = rev.range > 0
    points = np.column_stack([rev.range[ok] * np.cos(rev.angle[ok]), rev.range[ok] * np.sin(rev.angle[ok])])

    grid = OccupancyGrid(size=S, resolution=C)
    grid.insert(sc.start, points)  # the sensor sits on the robot's origin (mount 0)
    P = np.asarray(grid.probability())
    assert P.shape == (100, 100)

    centres = cell_centres(P.shape)
    occupied = P > 0.5
    d = sc.world.distance_to_obstacles(centres[occupied])
    # Every occupied cell lies on a board: within half a cell diagonal plus 3 sigma of range noise.
    assert d.max() < C * np.sqrt(2) / 2 + 3 * sc.params.lidar.sigma_near
    # Every board has occupied cells along its visible face, and the cell of the midpoint
    # the thesis measured to (or a neighbour) is one of them.
    for board, mid in sc.world.landmark_midpoints(sc.sensor_start).items():
        rect = sc.world.obstacle(board).rectangle
        near = np.hypot(*(centres[occupied] - rect.center).T) < 0.5 * rect.size[0] + 0.1
        assert near.sum() >= 3, board
        i, j = int(np.floor((mid[1] + S / 2) / C)), int(np.floor((mid[0] + S / 2) / C))
        assert occupied[i - 1 : i + 2, j - 1 : j + 2].any(), board
    # The space between the sensor and each board was seen free.
    for mid in sc.world.landmark_midpoints(sc.sensor_start).values():
        half = 0.5 * mid
        i, j = int(np.floor((half[1] + S / 2) / C)), int(np.floor((half[0] + S / 2) / C))
        assert P[i, j] < 0.5
    # Beyond the table there is nothing: cells 1.2 m or more from the sensor stay unknown.
    far = np.hypot(*(centres - sc.sensor_start).transpose(2, 0, 1)) > 1.2
    assert np.all(P[far] == 0.5)


@pytest.mark.parametrize("name", ["thesis-a", "thesis-b"])
def test_a_growable_tiled_grid_maps_the_revolution_as_the_fixed_one(name):
    sc = load_scenario(name)
    run = sc.run(seed=1)
    rev = run.lidar.between(0.0, 1.0 / sc.params.lidar.scan_rate)
    fixed = OccupancyGrid(size=S, resolution=C)
    tiled = OccupancyGrid(size=S, resolution=C, growable=True)
    fixed.insert_ranges(sc.start, rev.range, rev.angle, 1.2)  # no-return beams clear 1.2 m
    tiled.insert_ranges(sc.start, rev.range, rev.angle, 1.2)
    assert tiled.shape == fixed.shape == (100, 100)  # every beam stays inside the 4 m square
    np.testing.assert_array_equal(tiled.log_odds, fixed.log_odds)
    assert 0 < tiled.tile_count <= 4 and tiled.memory_bytes < 4 * (tiled.TILE_BYTES + 256) + 4096
