"""The map drawn again after loop closure from the keyframe store, against the map of every
revolution (what the mapper drew before it kept only keyframes' scans and views).

    python bench/keyframe_views.py [LOG]    (default: MIT CSAIL in $LIDARMAP_DATA)

Replays the log with the default preset, keeping every revolution's points on the side;
after loop closure inserts all of them at their loop-closed poses into a second grid, and
prints the store's size against every revolution's, and the occupied (p > 0.5 and > 0.65)
and free (p < 0.35) cells the two maps share.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from lidarmap import MapperConfig
from lidarmap.mapping import mapper as mapper_module
from lidarmap.mapping.pipeline import replay


def _cells(grid, mask) -> set:
    """Global (column, row) indices of the cells where ``mask`` (the grid's dense copy) holds."""
    ij = np.argwhere(mask)
    o, r = np.asarray(grid.origin), grid.resolution
    return set(map(tuple, np.round((ij[:, ::-1] * r + o[:2]) / r).astype(np.int64)))


def main() -> int:
    data = Path(os.environ.get("LIDARMAP_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    log = Path(sys.argv[1]) if len(sys.argv) > 1 else data / "mit-csail" / "mit-csail.clf.gz"
    revolutions = []
    process = mapper_module.Mapper._process

    def keep(self, pts, times, t):
        trusted = process(self, pts, times, t)
        revolutions.append(np.array(pts))
        return trusted

    mapper_module.Mapper._process = keep
    m = replay(log, config=MapperConfig.preset("default")).mapper
    every = sum(p.nbytes for p in revolutions)
    print(
        f"{log.name}: {len(revolutions)} revolutions, {len(m.keyframes)} keyframes ({m.keyframes.revisits} revisits "
        f"without a scan), {m.keyframes.view_count} views; "
        f"store {m.keyframes.nbytes / 1e6:.2f} MB, every revolution {every / 1e6:.2f} MB"
    )
    if m.loop_result is None or not m.loop_result.closures:
        print("no loop closures: the map was not drawn again")
        return 0
    all_revs = m._new_grid()
    for row, pts in zip(m.optimized, revolutions):
        if len(pts):
            all_revs.insert(row[1:], pts)
    a, b = m.grid.probability(), all_revs.probability()
    for name, thr in (
        ("occupied p > 0.5", lambda p: p > 0.5),
        ("occupied p > 0.65", lambda p: p > 0.65),
        ("free p < 0.35", lambda p: p < 0.35),
    ):
        new, old = _cells(m.grid, thr(a)), _cells(all_revs, thr(b))
        print(
            f"{name}: views {len(new)}, every revolution {len(old)}, in common {len(new & old)} "
            f"({100 * len(new & old) / max(1, len(old)):.1f} % of every revolution's)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
