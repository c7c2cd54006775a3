"""Obstacle distances measured on a map, as the thesis measured them (Tables 2-3)."""
from __future__ import annotations

from typing import Dict, Mapping, Optional

import numpy as np

__all__ = ["map_obstacle_distances"]


def map_obstacle_distances(grid, sensor_position, midpoints: Mapping[str, np.ndarray], window: float = 0.15,
                           threshold: float = 0.5) -> Dict[str, Optional[float]]:
    """Distance (m) from ``sensor_position`` (x, y) to each obstacle as the map shows it.

    For each obstacle, the occupied cells (probability > ``threshold``) within ``window`` m
    of its true facing-face midpoint are taken as the obstacle -- the window only says which
    cells belong to which obstacle, as a person pointing at it on the map would -- and the
    distance is to the centroid (cell centres) of its ridge: the cells whose log-odds reach
    half the window's highest. The face collects the most hits; cells that range noise marks
    behind it fewer, and would bias a plain centroid away from the sensor. None when no
    occupied cell is there.
    """
    p = np.asarray(sensor_position, dtype=float)[:2]
    prob = grid.probability()
    lo = grid.log_odds
    ii, jj = np.nonzero(prob > threshold)
    if len(ii) == 0:
        return {name: None for name in midpoints}
    xmin, _, ymin, _ = grid.extent
    c = grid.resolution
    centres = np.stack([xmin + (jj + 0.5) * c, ymin + (ii + 0.5) * c], axis=1)
    out: Dict[str, Optional[float]] = {}
    for name, mid in midpoints.items():
        near = np.hypot(*(centres - np.asarray(mid, dtype=float)).T) <= window
        if not near.any():
            out[name] = None
            continue
        w = lo[ii[near], jj[near]]
        ridge = w >= 0.5 * w.max()
        out[name] = float(np.hypot(*(centres[near][ridge].mean(axis=0) - p)))
    return out
