"""Occupancy-grid update: lidarmap against the thesis's pure-Python loop, same scans, same run.

The baseline is the thesis's map update (Algorithm 1: the PyPI bresenham package and a Python
loop over rays and cells, tests/thesis_grid.py). Scans: about 600 points over 360 degrees,
ranges up to 1 m with 10 mm noise, several scans at each of a few poses in a 4 m grid, at
40 mm and 10 mm cells. Prints the median milliseconds per scan, the ratio, and whether the two
maps are identical cell for cell.

Then the grid's insert against the plain C++ loop (the textbook integer Bresenham walk over a
dense buffer, bounds checked per cell: lidarmap._core.insert_plain), on the same scans in the
same run: the insert timed with its Python call, the plain loop inside C++; the ratio per
scan, and whether both give the same cells. Also the banded ray model (obstacle band and hits
winning within a scan, ``lidarmap.core.defaults.BANDED_GRID``) against the same plain loop.

Then the growable grid: the same scans into a growable grid (which must give the same cells as
the fixed one), and a walk of scans with 6 m range every 0.5 m along a 60 m path at 20 mm
cells, the grid growing as it goes (median ms per scan, whole walk in s, the grid's memory).

With --campus CELL (m): a simulated 200 m x 200 m campus (4 x 4 buildings of 30 m, streets of
10-20 m, a fence) driven along every street, 720 beams of up to 10 m every 0.5 m, inserted with
no-return beams clearing free space; prints the grid's box, tiles and memory.

Run: python bench/bench_grid.py [--repeats N] [--campus CELL]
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
from lidarmap.core.defaults import BANDED_GRID  # noqa: E402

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


def time_growable(scans, resolution: float, repeats: int) -> tuple[float, np.ndarray]:
    times = []
    for _ in range(repeats):
        grid = lidarmap.OccupancyGrid(SIZE, resolution, growable=True)
        for pose, pts in scans:
            t0 = time.perf_counter()
            grid.insert(pose, pts)
            times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, np.asarray(grid.log_odds).copy()


def time_against_plain(scans, resolution: float, size: float, repeats: int, **model) -> tuple[float, float, bool]:
    """Seconds per pass over ``scans`` (the fastest of ``repeats``, passes interleaved): the grid's
    insert called from Python (with the ray ``model``'s options: band, band_per_m, hits_win),
    and the plain C++ loop timed in C++; and whether the two buffers hold the same values."""
    from lidarmap import _core

    poses = np.array([p for p, _ in scans], dtype=np.float64)
    pts = [np.ascontiguousarray(q, dtype=np.float64) for _, q in scans]
    l_occ, l_free = math.log(0.6 / 0.4), math.log(0.4 / 0.6)
    ours, plain = [], []
    for _ in range(repeats):
        grid = lidarmap.OccupancyGrid(size, resolution, **model)
        t0 = time.perf_counter()
        for pose, q in zip(poses, pts):
            grid.insert(pose, q)
        ours.append(time.perf_counter() - t0)
        buf = np.zeros(grid.shape)
        plain.append(
            _core.insert_plain(buf, grid.origin[0], grid.origin[1], resolution, poses, pts, l_occ, l_free, 10.0)
        )
    return min(ours), min(plain), bool(np.array_equal(buf, grid.log_odds))


def long_scans(rng: np.random.Generator, n: int = 40, beams: int = 361) -> list:
    """``n`` scans of ``beams`` rays over 180 degrees reaching 2-8 m, at poses within 2 m of
    the centre of a 20 m grid: the 361-beam logs' shape."""
    out = []
    for k in range(n):
        phi = np.linspace(-math.pi / 2, math.pi / 2, beams)
        r = 2.0 + 6.0 * rng.random() * (1.0 + np.sin(4 * phi + k)) / 2.0 + rng.normal(0.0, 0.01, beams)
        pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        out.append((pose, np.column_stack([r * np.cos(phi), r * np.sin(phi)])))
    return out


def plain_table(scans, repeats: int) -> bool:
    print("\nThe insert (Python call included) against the plain C++ Bresenham loop, same rays; ms per scan\n")
    print("| scans | cell | ray model | plain C++ loop (ms) | lidarmap insert (ms) | ratio | identical cells |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    ok = True
    long = long_scans(np.random.default_rng(3))
    cases = [
        ("room, 600 beams <= 1 m", scans, SIZE, 0.04),
        ("room, 600 beams <= 1 m", scans, SIZE, 0.01),
        ("361 beams, 2-8 m", long, 20.0, 0.05),
    ]
    # The banded ray model (obstacle band, hits win) on the same rays: more work than
    # Algorithm 1 (two passes), so its cells differ from the plain loop's by design.
    band = dict(BANDED_GRID)
    for model, rows in (("Algorithm 1", cases), ("band, hits win", [cases[1], (*cases[2][:3], 0.02)])):
        for name, sc, size, res in rows:
            ours, plain, same = time_against_plain(sc, res, size, repeats, **({} if model == "Algorithm 1" else band))
            if model == "Algorithm 1":
                ok &= same
            n = len(sc)
            print(
                f"| {name} | {res * 1000:.0f} mm | {model} | {plain / n * 1e3:.4f} | {ours / n * 1e3:.4f} | "
                f"{ours / plain:.2f}x | {('yes' if same else 'NO') if model == 'Algorithm 1' else '(differ by design)'} |"
            )
    return ok


def walk_scans(rng: np.random.Generator, length: float = 60.0, step: float = 0.5, reach: float = 6.0):
    """Scans every ``step`` m along an L-shaped path of ``length`` m: a wavy room of up to
    ``reach`` m around each pose, 600 beams."""
    out = []
    for k in range(int(length / step)):
        s = k * step
        x, y = (s, 0.0) if s < length / 2 else (length / 2, s - length / 2)
        phi = np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
        r = reach * (0.8 + 0.15 * np.sin(5 * phi + k)) + rng.normal(0.0, 0.01, BEAMS)
        out.append(((x, y, 0.1 * k), np.column_stack([r * np.cos(phi), r * np.sin(phi)])))
    return out


def time_walk(scans, resolution: float, repeats: int, **model) -> tuple[float, float, str]:
    per_scan, totals = [], []
    for _ in range(repeats):
        grid = lidarmap.OccupancyGrid(SIZE, resolution, growable=True, **model)
        t_all = time.perf_counter()
        for pose, pts in scans:
            t0 = time.perf_counter()
            grid.insert(pose, pts)
            per_scan.append(time.perf_counter() - t0)
        totals.append(time.perf_counter() - t_all)
    mem = getattr(grid, "memory_bytes", None)
    mem = mem if mem is not None else np.asarray(grid.log_odds).nbytes
    return statistics.median(per_scan) * 1e3, statistics.median(totals), f"{mem / 2**20:.1f} MiB"


def campus_world(size: float = 200.0) -> np.ndarray:
    """Segments (N, 4) m: a fence round [0, size]^2 and 4 x 4 square buildings of 30 m."""

    def square(x0, y0, x1, y1):
        return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]

    segs = square(0.0, 0.0, size, size)
    for bx in range(4):
        for by in range(4):
            segs += square(10.0 + 50 * bx, 10.0 + 50 * by, 40.0 + 50 * bx, 40.0 + 50 * by)
    return np.ascontiguousarray(segs, dtype=np.float64)


def campus_path(step: float = 0.5) -> np.ndarray:
    """(N, 3) poses along every street: the five east-west streets in a serpentine, then the
    three inner north-south ones."""
    streets = (5.0, 50.0, 100.0, 150.0, 195.0)
    legs = []
    for k, y in enumerate(streets):
        xs = (5.0, 195.0) if k % 2 == 0 else (195.0, 5.0)
        legs.append(((xs[0], y), (xs[1], y)))
    for x in streets[1:-1]:
        legs.append(((x, 5.0), (x, 195.0)))
    poses = []
    for (x0, y0), (x1, y1) in legs:
        n = int(math.hypot(x1 - x0, y1 - y0) / step)
        th = math.atan2(y1 - y0, x1 - x0)
        for t in np.linspace(0.0, 1.0, n, endpoint=False):
            poses.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0), th))
    return np.array(poses)


def campus(resolution: float) -> None:
    from lidarmap import _core

    caster = _core.RayCaster(campus_world(), 0.0)
    poses = campus_path()
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    max_range = 10.0
    grid = lidarmap.OccupancyGrid(4.0, resolution, growable=True, max_size=1000.0, center=(5.0, 5.0))
    t_all = time.perf_counter()
    for x, y, th in poses:
        origins = np.tile([x, y], (len(angles), 1))
        r, _ = caster.cast(origins, np.ascontiguousarray(angles + th), max_range)
        r = np.where(np.isfinite(r), r, 0.0)  # no return within range, as the X4 reports it
        grid.insert_ranges((x, y, th), r, angles, max_range)
    t = time.perf_counter() - t_all
    rows, cols = grid.shape
    mem = getattr(grid, "memory_bytes", None)
    mem = mem if mem is not None else np.asarray(grid.log_odds).nbytes
    tiles = getattr(grid, "tile_count", None)
    dense = rows * cols * 8
    print(
        f"Campus 200 m x 200 m, {len(poses)} scans of {len(angles)} beams (<= {max_range:g} m) along "
        f"{0.5 * len(poses):.0f} m of streets, {resolution * 1000:g} mm cells: {t:.1f} s "
        f"({t / len(poses) * 1e3:.2f} ms per scan)"
    )
    print(
        f"  box {rows} x {cols} cells ({cols * resolution:.1f} m x {rows * resolution:.1f} m; dense {dense / 2**20:.0f} MiB), "
        f"{'' if tiles is None else f'{tiles} tiles, '}grid memory {mem / 2**20:.1f} MiB"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="runs over the scans for lidarmap (default 20)")
    ap.add_argument(
        "--campus", type=float, default=None, metavar="CELL", help="only the simulated 200 m campus at CELL m cells"
    )
    args = ap.parse_args()
    if args.campus is not None:
        campus(args.campus)
        return 0
    scans = make_scans(np.random.default_rng(2025))
    n_points = statistics.mean(len(p) for _, p in scans)
    print(
        f"Grid update, {len(scans)} scans of {n_points:.0f} points (360 deg, <= 1 m, 10 mm noise) "
        f"at {len(POSES)} poses, {SIZE:g} m grid; median ms per scan\n"
    )
    print("| cell | thesis Python loop (ms) | lidarmap (ms) | speed-up | identical cells |")
    print("| --- | --- | --- | --- | --- |")
    ok = True
    for resolution in (0.04, 0.01):
        t_py, ref = time_thesis(scans, resolution)
        t_lm, got = time_lidarmap(scans, resolution, args.repeats)
        same = bool(np.array_equal(got, ref))
        ok &= same
        print(
            f"| {resolution * 1000:.0f} mm | {t_py:.2f} | {t_lm:.4f} | {t_py / t_lm:.0f}x | "
            f"{'yes' if same else 'NO'} ({got.size} cells) |"
        )

    ok &= plain_table(scans, args.repeats)

    print("\nGrowable grid (4 m to start), the same scans; median ms per scan\n")
    print("| cell | fixed grid (ms) | growable grid (ms) | identical to the fixed grid |")
    print("| --- | --- | --- | --- |")
    for resolution in (0.04, 0.01):
        t_fixed, ref = time_lidarmap(scans, resolution, args.repeats)
        t_grow, got = time_growable(scans, resolution, args.repeats)
        same = got.shape == ref.shape and bool(np.array_equal(got, ref))
        ok &= same
        print(f"| {resolution * 1000:.0f} mm | {t_fixed:.4f} | {t_grow:.4f} | {'yes' if same else 'NO'} |")
    walk = walk_scans(np.random.default_rng(7))
    t_scan, t_total, mem = time_walk(walk, 0.02, max(1, args.repeats // 5))
    print(
        f"\nGrowable walk: {len(walk)} scans of {BEAMS} beams (<= 6.9 m) along a 60 m L-shaped path, 20 mm cells: "
        f"median {t_scan:.3f} ms per scan, {t_total:.2f} s for the walk, grid memory {mem}"
    )
    band = dict(BANDED_GRID)
    t_scan, t_total, mem = time_walk(walk, 0.02, max(1, args.repeats // 5), **band)
    print(
        f"  with the banded ray model (band, hits win): median {t_scan:.3f} ms per scan, "
        f"{t_total:.2f} s for the walk, grid memory {mem}"
    )
    if not ok:
        print("\nThe maps differ: the benchmark is void.")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
