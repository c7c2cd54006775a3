"""The thesis's map update transcribed in pure Python, with the PyPI ``bresenham`` package it
used: the baseline the occupancy grid is tested and benchmarked against.

It follows the published program's loop (for each hit: cells of bresenham(sensor_cell,
hit_cell) but the last get log(0.4 / 0.6), the last log(0.6 / 0.4), each clamped to ±10 by
``max(-10, min(10, v))``) with two changes so that it computes what the thesis states:
cell indices are eq. 32 with ``math.floor`` (the program's ``int()`` truncates towards zero,
which differs only outside the grid), and cells outside the grid are skipped (the program's
NumPy indexing wrapped negative indices round to the far side of the map). The transform
uses ``math.cos``/``math.sin`` so that both sides evaluate eq. 2/3 with the same libm.
"""

from __future__ import annotations

import math

import numpy as np
from bresenham import bresenham


def log_odds(current, hit, p_occ=0.6, p_free=0.4, clamp=10.0):
    """Eq. 33 (hit) or eq. 35 (ray passes) added to one cell, clamped."""
    inc = math.log(p_occ / p_free) if hit else math.log(p_free / p_occ)
    return max(-clamp, min(clamp, current + inc))


def thesis_insert(grid: np.ndarray, size: float, cell: float, pose, points) -> None:
    """Algorithm 1 for one scan: ``points`` (N, 2) in the sensor frame, m, the sensor at
    ``pose`` (x, y, theta); ``grid`` is the n x n log-odds array of a ``size`` m square map
    of ``cell`` m cells centred on the origin, updated in place."""
    n_rows, n_cols = grid.shape
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)

    def index(v):  # eq. 32
        return math.floor((v + size / 2) / cell)

    i_sensor, j_sensor = index(y), index(x)
    for x_local, y_local in np.asarray(points, dtype=float).tolist():
        x_global = x_local * c - y_local * s + x  # eq. 2/3
        y_global = x_local * s + y_local * c + y
        i_hit, j_hit = index(y_global), index(x_global)
        line = list(bresenham(i_sensor, j_sensor, i_hit, j_hit))
        for i, j in line[:-1]:
            if 0 <= i < n_rows and 0 <= j < n_cols:
                grid[i, j] = log_odds(grid[i, j], hit=False)
        if 0 <= i_hit < n_rows and 0 <= j_hit < n_cols:
            grid[i_hit, j_hit] = log_odds(grid[i_hit, j_hit], hit=True)
