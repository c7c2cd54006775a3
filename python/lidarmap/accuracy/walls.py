"""How solid the walls of a map are: the fraction of the true wall cells the map marks occupied,
and of the free cells it marks occupied by mistake.

Ground truth comes from the world's geometry (:class:`lidarmap.sim.World`) and what the
robot could see: from every true pose given, rays are cast in the world every
``beam_step`` rad out to ``max_range``. The cell where a ray meets a wall (the point just
in front of the surface, on the robot's side) is a *visible wall cell*; the cells whose
centre a ray crosses before it meets anything are *visible free cells*, less those within
``margin`` cells of a wall cell (the blur of the range noise, 2 cm, is a cell at 20 mm).
A map cell is occupied as in ``map.pgm`` (probability above the map_server threshold
0.65) and a wall cell counts as found when an occupied cell lies within ``tolerance``
cells of it (Chebyshev distance; 0: the cell itself).

>>> from lidarmap.sim import World
>>> from lidarmap import OccupancyGrid
>>> import numpy as np
>>> world = World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [2.0, 2.0]}]})
>>> grid = OccupancyGrid(3.0, 0.02)
>>> a = np.linspace(-np.pi, np.pi, 2000, endpoint=False)
>>> r, _ = world.cast(np.zeros((a.size, 2)), a, 10.0)
>>> for _ in range(3):
...     grid.insert((0.0, 0.0, 0.0), np.column_stack([r * np.cos(a), r * np.sin(a)]))
>>> q = wall_quality(grid, world, [(0.0, 0.0, 0.0)], max_range=10.0)
>>> q.wall_fraction > 0.99, q.free_false_positive_fraction < 0.01
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..core.grid import OCCUPIED_THRESH

__all__ = ["WallQuality", "wall_quality"]


@dataclass(frozen=True)
class WallQuality:
    """The measures of :func:`wall_quality`.

    wall_cells, walls_found : visible wall cells, and those with an occupied cell within
        the tolerance; free_cells, free_occupied : visible free cells, and those occupied.
    """

    wall_cells: int
    walls_found: int
    free_cells: int
    free_occupied: int

    @property
    def wall_fraction(self) -> float:
        """Fraction of the visible wall cells found occupied (1 is best)."""
        return self.walls_found / self.wall_cells if self.wall_cells else float("nan")

    @property
    def free_false_positive_fraction(self) -> float:
        """Fraction of the visible free cells marked occupied (0 is best)."""
        return self.free_occupied / self.free_cells if self.free_cells else float("nan")


def _cells(grid, xy: np.ndarray) -> np.ndarray:
    """(N, 2) (row, col) of points (m) in the grid, -1 rows for points outside."""
    res = grid.resolution
    x0, y0 = grid.origin
    ij = np.floor(np.column_stack([(xy[:, 1] - y0) / res, (xy[:, 0] - x0) / res])).astype(np.int64)
    rows, cols = grid.shape
    outside = (ij[:, 0] < 0) | (ij[:, 0] >= rows) | (ij[:, 1] < 0) | (ij[:, 1] >= cols)
    ij[outside] = -1
    return ij


def _dilate(mask: np.ndarray, k: int) -> np.ndarray:
    out = mask.copy()
    for di in range(-k, k + 1):
        for dj in range(-k, k + 1):
            if di or dj:
                out |= np.roll(np.roll(mask, di, axis=0), dj, axis=1)
    return out


def wall_quality(
    grid, world, poses: Sequence, *, max_range: float, beam_step: float = 0.005, tolerance: int = 1, margin: int = 2
) -> WallQuality:
    """Visible wall and free cells of ``world`` seen from the sensor ``poses`` ((N, 3) x m,
    y m, theta rad; e.g. the true sensor pose of every revolution) out to ``max_range`` (m),
    scored on ``grid`` (see the module docstring). Rays every ``beam_step`` rad."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    res = grid.resolution
    occupied = grid.probability() > OCCUPIED_THRESH
    wall = np.zeros(occupied.shape, dtype=bool)
    free = np.zeros(occupied.shape, dtype=bool)
    angles = np.arange(-np.pi, np.pi, beam_step)
    steps = np.arange(0.5 * res, max_range, 0.5 * res)
    for x, y, _ in poses:
        r, seg = world.cast(np.tile([x, y], (angles.size, 1)), angles, max_range)
        c, s = np.cos(angles), np.sin(angles)
        hit = seg >= 0
        near = np.where(hit, r - 1e-6, max_range)
        ij = _cells(grid, np.column_stack([x + near[hit] * c[hit], y + near[hit] * s[hit]]))
        ij = ij[ij[:, 0] >= 0]
        wall[ij[:, 0], ij[:, 1]] = True
        along = steps[None, :] < (near[:, None] - res)  # centres crossed before the hit
        k, m = np.nonzero(along)
        ij = _cells(grid, np.column_stack([x + steps[m] * c[k], y + steps[m] * s[k]]))
        ij = ij[ij[:, 0] >= 0]
        free[ij[:, 0], ij[:, 1]] = True
    free &= ~_dilate(wall, margin)
    found = wall & (_dilate(occupied, tolerance) if tolerance > 0 else occupied)
    return WallQuality(int(wall.sum()), int(found.sum()), int(free.sum()), int((free & occupied).sum()))
