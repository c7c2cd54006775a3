"""Correlative scan matching: branch and bound against scoring every candidate, same run.

A 20 m x 20 m floor (outer walls, rooms with doorways, furniture) sampled every 2.5 cm is the
submap, its field at 5 cm cells; scans of 360 beams (ranges up to 12 m, 1 cm noise) from a
few poses are matched in two windows:
  local  +-0.5 m, +-0.35 rad around a prior 0.3 m / 0.2 rad off,
  lost   +-3 m, every heading, around a prior 2.5 m off with no heading at all.
Prints the median CPU milliseconds of the branch and bound over the repeats, the exhaustive
search's time (local: measured; lost: measured on a slice of the headings and scaled by the
number of headings, since it is linear in them, unless --full), the ratio, and whether the
scores are equal. One core, one thread.

Run: python bench/bench_correlative.py [--repeats N] [--full]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from lidarmap.correlative import CorrelativeMatcher
from lidarmap.synthetic import cast_rays

RES = 0.05
BEAMS = 360
MAX_RANGE = 12.0
POSES = [(-6.0, -5.5, 0.3), (4.5, 3.0, 2.0), (-1.0, 6.5, -1.2)]


def floor_plan() -> np.ndarray:
    """Segments (K, 4) m of a 20 m x 20 m floor."""
    s = []

    def box(x0, y0, x1, y1):
        return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]

    s += box(-10, -10, 10, 10)
    # Interior walls with doorways.
    s += [
        (-10, 0, -6, 0),
        (-4.8, 0, 1, 0),
        (2.2, 0, 10, 0),
        (0, -10, 0, -4),
        (0, -2.8, 0, 0),
        (3, 0, 3, 4),
        (3, 5.2, 3, 10),
        (-5, 4, -5, 10),
        (6, -10, 6, -6),
        (6, -4.5, 6, 0),
    ]
    # Furniture and pillars.
    s += box(-8, -8, -6.8, -7.2) + box(-3, -6, -1.5, -5.2) + box(7, 6, 9, 7) + box(-8.5, 6, -7.7, 8.5)
    s += box(1, 6, 1.4, 6.4) + box(-2, 2, -1.6, 2.4) + box(8, -3, 8.5, -2.5)
    s += [(4, -8, 5, -9), (-9, 2, -7, 3)]
    return np.array(s, float)


def sample(segs: np.ndarray, spacing: float) -> np.ndarray:
    out = []
    for x0, y0, x1, y1 in segs:
        n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing)))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        out.append(np.c_[x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
    return np.vstack(out)


def scan_of(segs, pose, rng) -> np.ndarray:
    a = 2 * math.pi * np.arange(BEAMS) / BEAMS
    r = cast_rays(segs, pose[:2], pose[2] + a)
    keep = np.isfinite(r) & (r < MAX_RANGE)
    r = r[keep] + rng.normal(0.0, 0.01, int(keep.sum()))
    return np.c_[r * np.cos(a[keep]), r * np.sin(a[keep])]


def timed(f, repeats: int) -> tuple[float, object]:
    """Median milliseconds of f() over the repeats, and its last result. CPU time of this
    process (one thread), so that other work on a shared machine does not count."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = f()
        times.append(time.process_time() - t0)
    return 1e3 * statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--full", action="store_true", help="run the lost robot's exhaustive search in full (minutes)")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    segs = floor_plan()
    pts = sample(segs, 0.025)
    build_ms, m = timed(lambda: CorrelativeMatcher(pts, resolution=RES), args.repeats)
    levels_ms = {}
    for depth in (5, 7):
        levels_ms[depth], _ = timed(lambda: CorrelativeMatcher(pts, resolution=RES)._grid.level(depth), args.repeats)
        levels_ms[depth] -= build_ms
    m._grid.level(8)
    print(
        f"submap: {len(pts)} points, {m.shape[0]} x {m.shape[1]} cells of {RES} m: field {build_ms:.1f} ms; "
        f"levels 1-5 {levels_ms[5]:.1f} ms, 1-7 {levels_ms[7]:.1f} ms (once per grid, on the first match)"
    )

    for name, offset, lw, aw in (("local", (0.3, -0.2, 0.2), 0.5, 0.35), ("lost", (2.0, -1.5, None), 3.0, math.pi)):
        for pose in POSES:
            truth = np.array(pose)
            scan = scan_of(segs, truth, rng)
            centre = truth + [offset[0], offset[1], 0.0]
            centre[2] = truth[2] + offset[2] if offset[2] is not None else 0.0
            bb_ms, bb = timed(lambda: m.match(scan, centre, lw, aw), args.repeats)
            err = np.hypot(*(bb.pose[:2] - truth[:2]))
            herr = abs(math.remainder(bb.pose[2] - truth[2], 2 * math.pi))
            if name == "local" or args.full:
                ex_ms, ex = timed(lambda: m.match(scan, centre, lw, aw, exhaustive=True), 1)
                note, equal = "", "equal" if ex.score == bb.score else f"DIFFERENT ({ex.score})"
            else:  # a slice of the headings around the best, scaled
                sl = 0.1
                ex_ms, ex = timed(
                    lambda: m.match(
                        scan, [centre[0], centre[1], bb.pose[2]], lw, sl, angular_step=bb.angular_step, exhaustive=True
                    ),
                    1,
                )
                ex_ms *= bb.headings / ex.headings
                note = f" (scaled from {ex.headings} of {bb.headings} headings)"
                equal = "equal on the slice" if ex.score == bb.score else f"slice best {ex.score:.4f}"
            print(
                f"{name:5s} {len(scan)} pts, {bb.headings} headings x {(2 * bb.linear_cells + 1) ** 2} translations, "
                f"depth {bb.depth}: B&B {bb_ms:.2f} ms ({bb.candidates} nodes), exhaustive {ex_ms:.0f} ms{note}, "
                f"ratio {ex_ms / bb_ms:.0f}x, scores {equal}; error {100 * err:.1f} cm, "
                f"{math.degrees(herr):.2f} deg, score {bb.score:.3f}"
            )


if __name__ == "__main__":
    main()
