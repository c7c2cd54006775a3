"""How much faster than real time the virtual robot runs, and what the C++ ray caster buys.

    python bench/bench_sim.py [--repeat N]

For each shipped scenario: simulated time / wall time of a whole run (the real-time factor;
the requirement is at least 100x for the thesis scenarios and 20x for the office), best of
N runs. Then the ray caster on the office world: the uniform grid in C++ against the
brute-force C++ caster and a brute-force NumPy caster, same rays, measured in this run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lidarmap import _core
from lidarmap.sim import load_scenario, load_world

REQUIRED = {"thesis-a": 100.0, "thesis-b": 100.0, "office-loop": 20.0, "cluttered-room": 20.0}


def best_of(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def numpy_cast(segments: np.ndarray, origins: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
    """Every ray against every segment, vectorised in blocks of rays."""
    out = np.empty(len(angles))
    a, e = segments[None, :, :2], (segments[:, 2:] - segments[:, :2])[None]
    for i in range(0, len(angles), 2000):
        d = np.column_stack([np.cos(angles[i : i + 2000]), np.sin(angles[i : i + 2000])])[:, None, :]
        w = a - origins[i : i + 2000, None, :]
        den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
            s = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
        ok = (den != 0) & (s >= -1e-12) & (s <= 1 + 1e-12) & (t >= 0) & (t <= max_range)
        out[i : i + 2000] = np.where(ok, t, np.inf).min(axis=1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per scenario (best is reported)")
    args = ap.parse_args()

    print("virtual robot, whole scenario runs (best of %d)" % args.repeat)
    print(f"{'scenario':16s} {'simulated s':>11s} {'wall s':>8s} {'x real time':>11s} {'required':>9s}")
    for name, required in REQUIRED.items():
        sc = load_scenario(name)
        duration = sc.run(seed=0).duration
        wall = best_of(lambda: sc.run(seed=0), args.repeat)
        ratio = duration / wall
        verdict = "ok" if ratio >= required else "TOO SLOW"
        print(f"{name:16s} {duration:11.2f} {wall:8.3f} {ratio:11.0f} {required:8.0f}x {verdict}")

    world = load_world("office")
    rng = np.random.default_rng(0)
    n = 100_000
    origins = rng.uniform([1.0, 1.0], [19.0, 14.0], size=(n, 2))
    angles = rng.uniform(-np.pi, np.pi, n)
    caster = _core.RayCaster(world.segments, 0.0)
    grid = best_of(lambda: caster.cast(origins, angles, 10.0), args.repeat)
    brute = best_of(lambda: _core.cast_brute_force(world.segments, origins, angles, 10.0), args.repeat)
    numpy_time = best_of(lambda: numpy_cast(world.segments, origins, angles, 10.0), 1)
    r_grid, _ = caster.cast(origins, angles, 10.0)
    assert np.array_equal(r_grid, numpy_cast(world.segments, origins, angles, 10.0)), "casters disagree"
    print(
        f"\nray casting, office world ({len(world.segments)} segments, grid {caster.shape[0]}x{caster.shape[1]}"
        f" cells of {caster.cell_size:.2f} m), {n} rays"
    )
    print(f"  C++ uniform grid    {grid * 1e3:8.1f} ms  {n / grid / 1e6:6.2f} M rays/s")
    print(
        f"  C++ brute force     {brute * 1e3:8.1f} ms  {n / brute / 1e6:6.2f} M rays/s   grid is {brute / grid:5.1f}x faster"
    )
    print(
        f"  NumPy brute force   {numpy_time * 1e3:8.1f} ms  {n / numpy_time / 1e6:6.2f} M rays/s   grid is "
        f"{numpy_time / grid:5.1f}x faster"
    )


if __name__ == "__main__":
    main()
