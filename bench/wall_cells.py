"""How solid the walls of a virtual run's map are (lidarmap.accuracy.walls).

    python bench/wall_cells.py [--scenario office-loop] [--seeds 0] [--preset default] [--banded]

Simulates the scenario, maps it as ``lidarmap demo`` does (the map written to map.pgm: the
loop-closed one with the default preset) and prints, per seed, the fraction of the visible
true wall cells marked occupied (within one cell and exactly) and the fraction of visible
free cells marked occupied. ``--banded`` maps with the banded ray model
(``lidarmap.core.defaults.BANDED_GRID``) instead of the preset's.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from lidarmap.accuracy.walls import wall_quality
from lidarmap.config import MapperConfig
from lidarmap.core.defaults import BANDED_GRID
from lidarmap.mapping.pipeline import run_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="office-loop")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--banded", action="store_true", help="the banded ray model (BANDED_GRID)")
    a = ap.parse_args()
    print("| seed | wall cells | found (±1 cell) | found (exact) | free cells | free marked occupied |")
    print("| --- | --- | --- | --- | --- | --- |")
    for seed in (int(s) for s in a.seeds.split(",")):
        cfg = MapperConfig.preset(a.preset)
        if a.banded:
            cfg.grid = dataclasses.replace(cfg.grid, **BANDED_GRID)
        run = run_scenario(a.scenario, config=cfg, seed=seed)
        sc, truth = run.info["scenario"], run.groundtruth
        times = run.mapper.corrected[:, 0]
        poses = np.column_stack([np.interp(times, truth[:, 0], truth[:, k]) for k in (1, 2)] + [np.zeros(len(times))])
        rng = sc.params.lidar.range_limit or sc.params.lidar.max_range
        q1 = wall_quality(run.mapper.grid, sc.world, poses, max_range=rng, tolerance=1)
        q0 = wall_quality(run.mapper.grid, sc.world, poses, max_range=rng, tolerance=0)
        print(
            f"| {seed} | {q1.wall_cells} | {100 * q1.wall_fraction:.1f} % | {100 * q0.wall_fraction:.1f} % | "
            f"{q1.free_cells} | {100 * q1.free_false_positive_fraction:.2f} % |",
            flush=True,
        )


if __name__ == "__main__":
    main()
