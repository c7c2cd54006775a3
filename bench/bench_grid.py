"""Occupancy-grid update: lidarmap against the thesis's pure-Python loop, same scans, same run.

The baseline is the thesis's map update (Algorithm 1: the PyPI bresenham package and a Python
loop over rays and cells, tests/thesis_grid.py). Scans: about 600 points over 360 degrees,
ranges up to 1 m with 10 mm noise, several scans at each of a few poses in a 4 m grid, at
40 mm and 10 mm cells. Prints the median milliseconds per scan, the ratio, and whether the two
maps are identical cell for cell.

Run: python bench/bench_grid.py [--repeats N]
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from thesis_grid import thesis_insert  # noqa: E402

import lidarmap  # noqa: E402

SIZE = 4.0
POSES = [(0.0, 0.0, 0.0), (0.3, -0.2, 0.6), (-0.4, 0.35, 2.2)]
SCANS_PER_POSE = 4
BEAMS = 600


def make_scans(rng: np.random.Generator) -> list[tuple[tuple[float, float, float], np.ndarray]]:
    """(pose, points in the sensor frame) pairs: a wavy room of 0.7-1.0 m range around each pose."""
    out = []
    for pose in POSES:
        for k in range(SCANS_PER_POSE):
            phi = np.linspace(-math.pi, math.pi, BEAMS, endpoint=False) + rng.uniform(0, 2 * math.pi / BEAMS)
            r = 0.85 + 0.13 * np.sin(3 * phi + k) + rng.normal(0.0, 0.01, BEAMS)
            r = np.minimum(r, 1.0)
            out.append((pose, np.column_stack([r * np.cos(phi), r * np.sin(phi)])))
    return out


def time_lidarmap(scans, resolution: float, repeats: int) -> tuple[float, np.ndarray]:
    times = []
    for _ in range(repeats):
        grid = lidarmap.OccupancyGrid(SIZE, resolution)
        for pose, pts in scans:
            t0 = time.perf_counter()
            grid.insert(pose, pts)
            times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, grid.log_odds.copy()


def time_thesis(scans, resolution: float) -> tuple[float, np.ndarray]:
    n = round(SIZE / resolution)
    grid = np.zeros((n, n))
    times = []
    for pose, pts in scans:
        t0 = time.perf_counter()
        thesis_insert(grid, SIZE, resolution, pose, pts)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, grid


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="runs over the scans for lidarmap (default 20)")
    args = ap.parse_args()
    scans = make_scans(np.random.default_rng(2025))
    n_points = statistics.mean(len(p) for _, p in scans)
    print(f"Grid update, {len(scans)} scans of {n_points:.0f} points (360 deg, <= 1 m, 10 mm noise) "
          f"at {len(POSES)} poses, {SIZE:g} m grid; median ms per scan\n")
    print("| cell | thesis Python loop (ms) | lidarmap (ms) | speed-up | identical cells |")
    print("| --- | --- | --- | --- | --- |")
    ok = True
    for resolution in (0.04, 0.01):
        t_py, ref = time_thesis(scans, resolution)
        t_lm, got = time_lidarmap(scans, resolution, args.repeats)
        same = bool(np.array_equal(got, ref))
        ok &= same
        print(f"| {resolution * 1000:.0f} mm | {t_py:.2f} | {t_lm:.4f} | {t_py / t_lm:.0f}x | "
              f"{'yes' if same else 'NO'} ({got.size} cells) |")
    if not ok:
        print("\nThe maps differ: the benchmark is void.")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
