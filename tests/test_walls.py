"""The wall-cell measure of lidarmap.accuracy.walls against maps built by hand."""

from __future__ import annotations

import numpy as np

from lidarmap import OccupancyGrid
from lidarmap.accuracy.walls import wall_quality
from lidarmap.sim import World

BOX = World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [2.0, 1.6]}]})


def scanned(shift=(0.0, 0.0), hits=3) -> OccupancyGrid:
    g = OccupancyGrid(3.0, 0.02)
    a = np.linspace(-np.pi, np.pi, 3000, endpoint=False)
    r, _ = BOX.cast(np.zeros((a.size, 2)), a, 10.0)
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)]) + shift
    for _ in range(hits):
        g.insert((0.0, 0.0, 0.0), pts)
    return g


def test_a_map_of_the_true_walls_scores_full_and_a_shifted_one_does_not():
    q = wall_quality(scanned(), BOX, [(0.0, 0.0, 0.0)], max_range=10.0)
    assert q.wall_fraction > 0.99 and q.free_false_positive_fraction < 0.001
    assert 300 < q.wall_cells < 400  # the box's perimeter, 7.2 m, in 20 mm cells
    off = wall_quality(scanned(shift=(0.1, 0.1)), BOX, [(0.0, 0.0, 0.0)], max_range=10.0)
    assert off.wall_fraction < 0.1
    assert off.free_false_positive_fraction > 0.001  # walls drawn inside the free space
