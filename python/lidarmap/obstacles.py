"""Distances to obstacles measured on the map (the thesis's Tables 2-3).

The thesis measured, on the occupancy grid, the distance from the sensor to the middle of
each styrofoam board and compared it with the distance measured by hand (SPEC.md
section 4). :func:`map_obstacle_distances` does that measurement on a
:class:`~lidarmap.OccupancyGrid`: the board is located on the map as the centroid of the
occupied cells near it, and its distance is taken from there to the sensor.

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
import numbers
from typing import Dict, Mapping, Optional

import numpy as np

from ._validate import as_vector

__all__ = ["map_obstacle_distances", "occupied_centroid"]


def _point(value, name: str) -> np.ndarray:
    p = as_vector(value, name, finite=True)
    if p.shape != (2,):
        raise ValueError(f"{name} must be a point (x m, y m), got {p.shape[0]} value(s)")
    return p


def occupied_centroid(grid, centre, window: float = 0.15, threshold: float = 0.5) -> Optional[np.ndarray]:
    """Centroid (x m, y m) of the centres of the cells with occupancy probability above
    ``threshold`` whose centre lies within ``window`` m of ``centre`` (x m, y m); None when
    there is no such cell."""
    c = _point(centre, "centre")
    w = _window(window)
    if not (0.0 <= float(threshold) < 1.0):
        raise ValueError(f"threshold must be a probability in [0, 1), got {threshold}")
    res = grid.resolution
    x0, y0 = grid.origin
    rows, cols = grid.shape
    # Only the block of cells that can be within the window is read.
    j0 = max(int(math.floor((c[0] - w - x0) / res)), 0)
    j1 = min(int(math.floor((c[0] + w - x0) / res)) + 1, cols)
    i0 = max(int(math.floor((c[1] - w - y0) / res)), 0)
    i1 = min(int(math.floor((c[1] + w - y0) / res)) + 1, rows)
    if j0 >= j1 or i0 >= i1:
        return None
    p = grid.probability()[i0:i1, j0:j1]
    ii, jj = np.nonzero(p > threshold)
    xs = x0 + (jj + j0 + 0.5) * res  # cell centres (eq. 32 inverted)
    ys = y0 + (ii + i0 + 0.5) * res
    near = np.hypot(xs - c[0], ys - c[1]) <= w
    if not near.any():
        return None
    return np.array([xs[near].mean(), ys[near].mean()])


def map_obstacle_distances(grid, sensor_position, midpoints: Mapping[str, object], window: float = 0.15,
                           threshold: float = 0.5) -> Dict[str, Optional[float]]:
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
    {name: distance in m from ``sensor_position`` to the centroid of the obstacle's occupied
    cells, or None when no occupied cell lies within the window}.
    """
    s = _point(sensor_position, "sensor_position")
    if not isinstance(midpoints, Mapping):
        raise TypeError(f"midpoints must be a mapping {{name: (x, y)}}, got {type(midpoints).__name__}")
    out: Dict[str, Optional[float]] = {}
    for name, mid in midpoints.items():
        centroid = occupied_centroid(grid, _point(mid, f"midpoints[{name!r}]"), window, threshold)
        out[str(name)] = None if centroid is None else float(np.hypot(*(centroid - s)))
    return out


def _window(value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"window must be a radius in m, got {type(value).__name__}")
    w = float(value)
    if not (w > 0.0) or not math.isfinite(w):
        raise ValueError(f"window must be a positive, finite radius (m), got {value}")
    return w
