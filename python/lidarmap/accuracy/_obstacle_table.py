"""The thesis's obstacle table (Tables 2-3) on our map: true and map distances in mm, the
errors and their mean (see :mod:`lidarmap.accuracy.metrics`)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np


# ------------------------------------------------------------------ obstacle table


@dataclass(frozen=True)
class ObstacleTable:
    """The thesis's Tables 2-3 on our map: rows (obstacle, true_mm, map_mm, error_mm) with
    error_mm = |map_mm - true_mm|; map_mm and error_mm are None for an obstacle not found on
    the map. ``mae_mm`` is the mean of the errors of the found ones (None if none was found)."""

    rows: list
    mae_mm: float | None
    missing: list

    def to_csv(self, path) -> None:
        """Write ``obstacle,true_mm,map_mm,error_mm`` (mm, 0.1 mm; empty fields when not found)."""
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["obstacle", "true_mm", "map_mm", "error_mm"])
            for name, true_mm, map_mm, err in self.rows:
                w.writerow(
                    [
                        name,
                        f"{true_mm:.1f}",
                        "" if map_mm is None else f"{map_mm:.1f}",
                        "" if err is None else f"{err:.1f}",
                    ]
                )

    def __str__(self) -> str:
        lines = [f"{'obstacle':<10} {'true_mm':>8} {'map_mm':>8} {'error_mm':>9}"]
        for name, true_mm, map_mm, err in self.rows:
            lines.append(
                f"{name:<10} {true_mm:8.1f} {'-' if map_mm is None else f'{map_mm:.1f}':>8} "
                f"{'-' if err is None else f'{err:.1f}':>9}"
            )
        lines.append("MAE: " + ("no obstacle found" if self.mae_mm is None else f"{self.mae_mm:.2f} mm"))
        return "\n".join(lines)


def obstacle_table(true_m: Mapping[str, float], map_m: Mapping[str, float | None]) -> ObstacleTable:
    """Compare the hand-measured distances ``true_m`` {name: m} with the distances measured on the
    map ``map_m`` {name: m, or None when the obstacle was not found}; see ObstacleTable."""
    if not true_m:
        raise ValueError("true_m must name at least one obstacle")
    unknown = sorted(set(map_m) - set(true_m))
    if unknown:
        raise ValueError(f"map_m has obstacles that true_m does not: {unknown}")
    rows, missing, errors = [], [], []
    for name, d_true in true_m.items():
        t = _distance(d_true, f"true_m[{name!r}]")
        d_map = map_m.get(name)
        if d_map is None:
            rows.append((name, t * 1000.0, None, None))
            missing.append(name)
            continue
        m = _distance(d_map, f"map_m[{name!r}]")
        err = abs(m - t) * 1000.0
        rows.append((name, t * 1000.0, m * 1000.0, err))
        errors.append(err)
    return ObstacleTable(rows, float(np.mean(errors)) if errors else None, missing)


def _distance(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a distance in m, got {type(value).__name__}")
    v = float(value)
    if not (v >= 0.0) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite distance >= 0 m, got {value}")
    return v
