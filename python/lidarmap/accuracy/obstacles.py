"""Distances to obstacles measured on the map (the thesis's Tables 2-3).

The thesis measured, on the occupancy grid, the distance from the sensor to the middle of
each styrofoam board and compared it with the distance measured by hand (docs/theory.md
section 4). :func:`map_obstacle_distances` does that measurement on a
:class:`~lidarmap.OccupancyGrid`: the board's face is located on the map as the near edge,
seen from the sensor, of the occupied cells near it (:func:`face_cells`), and its distance
is taken from the middle of that edge to the sensor.

Why the near edge: a ray stops at the face, so the cells behind a face are never crossed
by a ray and every reading that the range noise carries past the face leaves a cell there
occupied for good, while the cells in front are also crossed by the rays that reach
further and stay free unless hit more often than crossed. The occupied band of a thin
board therefore grows behind its face with the number of readings (2-3 cells of 20 mm
behind a board at 0.4 m after a few seconds), and the centroid of the band lies behind the
face by about half its depth; its near edge does not move.

A grid with an obstacle band (``OccupancyGrid(band=, band_per_m=)``, a setting, off in both presets)
marks the cells within half the band before each hit occupied as well: its near edge lies that
many cells in front of the face, and the distance is taken that much further (the band's
cells at the measured distance, along the ray to the face).

The true geometry only tells *which* cells belong to which board -- as a person pointing at
a board on the screen would -- it never enters the distance itself: a map drawn in the
wrong place gives the wrong distance.

>>> import numpy as np
>>> from lidarmap import OccupancyGrid
>>> grid = OccupancyGrid(4.0, 0.04)
>>> grid.insert((0.0, 0.0, 0.0), [[0.30, y] for y in np.linspace(-0.2, 0.2, 41)])
>>> round(map_obstacle_distances(grid, (0.0, 0.0), {"A": (0.30, 0.0)})["A"], 3)
0.3
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Optional

import numpy as np

from ..core._validate import as_vector, positive

__all__ = ["face_cells", "map_obstacle_distances"]


def _point(value, name: str) -> np.ndarray:
    p = as_vector(value, name, finite=True)
    if p.shape != (2,):
        raise ValueError(f"{name} must be a point (x m, y m), got {p.shape[0]} value(s)")
    return p


def _occupied_cells(grid, c: np.ndarray, w: float, threshold: float) -> np.ndarray:
    """(N, 2) centres (m) of the cells with probability above ``threshold`` whose centre
    lies within ``w`` m of ``c``."""
    res = grid.resolution
    x0, y0 = grid.origin
    rows, cols = grid.shape
    # Only the block of cells that can be within the window is read.
    j0 = max(int(math.floor((c[0] - w - x0) / res)), 0)
    j1 = min(int(math.floor((c[0] + w - x0) / res)) + 1, cols)
    i0 = max(int(math.floor((c[1] - w - y0) / res)), 0)
    i1 = min(int(math.floor((c[1] + w - y0) / res)) + 1, rows)
    if j0 >= j1 or i0 >= i1:
        return np.empty((0, 2))
    p = grid.probability()[i0:i1, j0:j1]
    ii, jj = np.nonzero(p > threshold)
    xy = np.column_stack([x0 + (jj + j0 + 0.5) * res, y0 + (ii + i0 + 0.5) * res])  # cell centres (eq. 32 inverted)
    return xy[np.hypot(xy[:, 0] - c[0], xy[:, 1] - c[1]) <= w]


def face_cells(grid, centre, sensor_position, window: float = 0.15, threshold: float = 0.5) -> Optional[np.ndarray]:
    """The cells of a board's face seen from ``sensor_position``: the near edge of the
    occupied region around ``centre``.

    The occupied cells (probability above ``threshold``) whose centre lies within ``window``
    m of ``centre`` (x m, y m) are the board's. Its long axis is their principal axis and
    its normal the perpendicular pointing to the sensor side; the cells are cut into
    columns one cell wide across the axis, and each column's face cell is its occupied
    cell nearest the sensor side.

    Returns the (M, 2) centres (x m, y m) of the face cells, one per column, or None when no
    occupied cell lies within the window.
    """
    c = _point(centre, "centre")
    s = _point(sensor_position, "sensor_position")
    w = positive(window, "window", "m")
    if not (0.0 <= float(threshold) < 1.0):
        raise ValueError(f"threshold must be a probability in [0, 1), got {threshold}")
    cells = _occupied_cells(grid, c, w, float(threshold))
    if len(cells) == 0:
        return None
    mean = cells.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov((cells - mean).T) if len(cells) > 1 else np.eye(2))
    normal, axis = vectors[:, 0], vectors[:, 1]  # eigenvalues ascending: the axis has the larger spread
    if normal @ (s - mean) < 0:
        normal = -normal
    along, across = (cells - mean) @ axis, (cells - mean) @ normal
    column = np.round((along - along.min()) / grid.resolution).astype(np.int64)
    order = np.lexsort((-across, column))  # by column, the sensor side first
    first = np.ones(len(order), dtype=bool)
    first[1:] = column[order][1:] != column[order][:-1]
    return cells[order[first]]


def map_obstacle_distances(
    grid, sensor_position, midpoints: Mapping[str, object], window: float = 0.15, threshold: float = 0.5
) -> Dict[str, Optional[float]]:
    """Each obstacle's distance from the sensor, measured on the map.

    Parameters
    ----------
    grid : a :class:`~lidarmap.OccupancyGrid` in the world frame.
    sensor_position : (x m, y m) of the sensor the distances are taken from (the thesis: the
        LiDAR at the start, before the robot moved).
    midpoints : {name: (x m, y m)}, where each obstacle is expected: the midpoint of the board's
        face towards the sensor (e.g. ``scenario.world.landmark_midpoints(scenario.sensor_start)``).
        It only picks the cells that belong to the obstacle.
    window : radius (m) around the expected midpoint within which occupied cells are taken as
        the obstacle's; keep it below half the spacing of neighbouring obstacles.
    threshold : a cell is occupied when its probability exceeds this (0.5: seen more often as
        a hit than as free).

    Returns
    -------
    {name: distance in m from ``sensor_position`` to the mean of the obstacle's face cells
    (:func:`face_cells`), or None when no occupied cell lies within the window}.
    """
    s = _point(sensor_position, "sensor_position")
    if not isinstance(midpoints, Mapping):
        raise TypeError(f"midpoints must be a mapping {{name: (x, y)}}, got {type(midpoints).__name__}")
    out: Dict[str, Optional[float]] = {}
    for name, mid in midpoints.items():
        face = face_cells(grid, _point(mid, f"midpoints[{name!r}]"), s, window, threshold)
        if face is None:
            out[str(name)] = None
            continue
        v = face.mean(axis=0) - s
        d = float(np.hypot(*v))
        out[str(name)] = d + _band_depth(grid, v, d + _band_depth(grid, v, d))
    return out


def _band_depth(grid, v: np.ndarray, z: float) -> float:
    """How far (m) the grid's obstacle band reaches before a hit at range ``z`` m in direction
    ``v``: its whole cells along the ray, as the grid counts them (0 without a band)."""
    alpha = getattr(grid, "band", 0.0) + getattr(grid, "band_per_m", 0.0) * z
    major = float(max(abs(v[0]), abs(v[1])))
    if not (alpha > 0.0) or major == 0.0:
        return 0.0
    step = grid.resolution * float(np.hypot(*v)) / major  # one Bresenham step along the ray
    return math.floor(0.5 * alpha / step + 1e-9) * step
