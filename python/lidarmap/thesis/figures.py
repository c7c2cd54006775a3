"""The thesis's figures and tables, reproduced on the virtual robot (docs/theory.md section 4).

``lidarmap figures --out DIR`` (or :func:`make_figures`) simulates the thesis's scenarios A
and B and writes, in the thesis's style (docs/theory.md section 3.6):

* ``fig21_scenario_a_standing_still.png``, ``fig22_scenario_a_predicted.png``,
  ``fig23_scenario_a_corrected.png`` and ``fig25..27_scenario_b_*.png``: the map seen
  standing still (the revolutions before the first motion command), the predicted
  trajectory over the map and the corrected one over the map, from the thesis's program as
  published (its gains and its observation bug);
* ``scenario_a_configurations.png``, ``scenario_b_configurations.png``: the same run mapped
  by each configuration side by side, with its ATE;
* ``table2_scenario_a.{md,csv}``, ``table3_scenario_b.{md,csv}``: the thesis's Tables 2-3
  with our map's distances and errors beside the thesis's numbers;
* ``configurations.{md,csv}``: per scenario and configuration, the gains, the ATE of the
  predicted and corrected trajectories against the ground truth and the MAE of the boards.

Configurations (``CONFIGURATIONS``):

``published``  the thesis's program (the "thesis" preset) with the scenario's gains and
               the published observation bug, z = [0, 0, theta_gyro] (docs/theory.md section 5);
``fixed``      the same with the observation corrected, z = [t_x, t_y, theta_gyro];
``default``    lidarmap's "default" preset;
``tuned``      the "default" preset with Q and R searched by :func:`lidarmap.tuning.tune` on
               other seeds of the same scenario (the figure's seed is held out).

The thesis's gains, as we read them (SI, Q per second of motion: the thesis stepped its
filter once a second). The thesis gives one set of numbers (docs/theory.md 3.3: Q = diag(1 mm^2,
1 mm^2, 0.001 rad^2), R = diag(400 mm^2, 400 mm^2, 0.001 rad^2)) and two descriptions:

* scenario B, "trusting the control displacement and the IMU heading more": the published
  numbers. The position process noise is 400 times below the ICP position's, so the
  prediction carries the position; the gyro heading has the variance of one second of
  heading process noise, so it pulls the heading about halfway each step.
* scenario A, "balanced between the observation and the control input": the same R, with
  the position process noise raised to equal it, Q = diag(400 mm^2, 400 mm^2, 0.001 rad^2),
  so that prediction and observation weigh the same in every component.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..config import MapperConfig
from ..core.defaults import THESIS_EKF, THESIS_Q_BALANCED
from ..accuracy.metrics import obstacle_table
from ..mapping.mapper import Mapper
from ..accuracy.obstacles import map_obstacle_distances
from ..io.recording import VELOCITY_COMMAND, Recording
from .drawing import plot_consistency, write_figures  # noqa: F401  (part of this module's API)
from .tables import _mm, write_tables
from .tables import table_rows as table_rows  # part of this module's API too

__all__ = [
    "CONFIGURATIONS",
    "SCENARIOS",
    "ScenarioResult",
    "configurations",
    "main",
    "make_figures",
    "plot_consistency",
    "reproduce",
    "standing_still_until",
    "thesis_gains",
]


#: The thesis's scenarios: figure numbers, table number, its Tables 2-3
#: {board: (measured by hand mm, from the map mm)} with the MAE it reported (mm), and the
#: view ((x_min, x_max), (y_min, y_max)) m of the side-by-side comparison.
SCENARIOS = {
    "thesis-a": {
        "letter": "a",
        "figures": (21, 22, 23),
        "table": 2,
        "mae_mm": 24.67,
        "rows": {"A": (380, 336), "B": (627, 614), "C": (802, 785)},
        "view": ((-1.2, 2.0), (-1.0, 1.0)),
    },
    "thesis-b": {
        "letter": "b",
        "figures": (25, 26, 27),
        "table": 3,
        "mae_mm": 16.00,
        "rows": {"A": (972, 951), "B": (380, 358), "C": (470, 457), "D": (520, 512), "E": (982, 966)},
        "view": ((-1.2, 1.2), (-1.0, 1.0)),
    },
}

#: Configuration keys and their labels, in the order they are drawn and tabled.
CONFIGURATIONS = {
    "published": "thesis program as published",
    "fixed": "thesis program, observation fixed",
    "default": "lidarmap default",
    "tuned": "lidarmap tuned",
}


def thesis_gains(scenario: str) -> Dict[str, List[float]]:
    """The thesis's Q and R for scenario "thesis-a" or "thesis-b", SI (see the module docstring):
    {"Q": [m^2/s, m^2/s, rad^2/s], "R": [m^2, m^2, rad^2]}."""
    R = list(THESIS_EKF["R"])
    if scenario == "thesis-a":  # balanced: Q = R
        return {"Q": list(THESIS_Q_BALANCED), "R": R}
    if scenario == "thesis-b":  # trusting the control displacement and the IMU heading
        return {"Q": list(THESIS_EKF["Q"]), "R": R}
    raise ValueError(f"scenario must be 'thesis-a' or 'thesis-b', got {scenario!r}")


def configurations(scenario: str, tuned: Optional[MapperConfig] = None) -> Dict[str, MapperConfig]:
    """{key: MapperConfig} of ``CONFIGURATIONS`` for a thesis scenario (``tuned`` only when given)."""
    gains = thesis_gains(scenario)
    out = {}
    for key, bug in (("published", True), ("fixed", False)):
        c = MapperConfig.preset("thesis")
        c.ekf = dataclasses.replace(c.ekf, Q=list(gains["Q"]), R=list(gains["R"]), observation_bug=bug)
        out[key] = c
    out["default"] = MapperConfig.preset("default")
    if tuned is not None:
        if not isinstance(tuned, MapperConfig):
            raise TypeError(f"tuned must be a MapperConfig, got {type(tuned).__name__}")
        out["tuned"] = tuned
    return out


def standing_still_until(recording: Recording) -> float:
    """Time (s) of the first command that moves the robot (the end of the run if none)."""
    c = recording.commands
    moving = ((c.code >= 1) & (c.code <= 4)) | ((c.code == VELOCITY_COMMAND) & ((c.v != 0) | (c.omega != 0)))
    if moving.any():
        return float(c.t[np.argmax(moving)])
    return float(recording.lidar.t[-1]) if len(recording.lidar) else 0.0


# ------------------------------------------------------------------ one scenario


@dataclass
class ScenarioResult:
    """A thesis scenario mapped by every configuration.

    ``mappers`` : {key: finished Mapper over the whole run}; ``still`` : the published
    configuration's Mapper over the revolutions before the first motion (Fig. 21/25).
    ``groundtruth`` : (N, 4) [t, x, y, theta]. ``true_m`` : {board: m} from the world's
    geometry (the thesis's hand-measured values). ``still_m`` and ``after_m`` : the
    distances measured on the maps (m or None). ``ate_m``, ``ate_predicted_m`` : ATE RMSE
    (SE(2)-aligned) of the corrected and predicted trajectories, m.
    """

    scenario: str
    seed: int
    configs: Dict[str, MapperConfig]
    mappers: Dict[str, Mapper]
    still: Mapper
    groundtruth: np.ndarray
    sensor_start: np.ndarray
    true_m: Dict[str, float]
    still_m: Dict[str, Optional[float]]
    after_m: Dict[str, Dict[str, Optional[float]]]
    ate_m: Dict[str, float]
    ate_predicted_m: Dict[str, float]
    tuned_on: List[int] = field(default_factory=list)


def reproduce(
    scenario: str,
    seed: int = 0,
    *,
    duration: Optional[float] = None,
    tuned: Optional[MapperConfig] = None,
    tune_seeds: Sequence[int] = (),
    tune_budget: float = 30.0,
    tune_evals: int = 60,
    window: float = 0.15,
    progress: bool = False,
) -> ScenarioResult:
    """Simulate a thesis scenario with ``seed`` and map it with every configuration.

    ``duration`` : keep only the first that many seconds. ``tuned`` : the tuned
    configuration to use; otherwise, when ``tune_seeds`` are given, one is searched on those
    seeds (``tune_budget`` s, ``tune_evals`` evaluations at most). ``window`` : see
    :func:`lidarmap.obstacles.map_obstacle_distances`.
    """
    from ..sim import load_scenario
    from .tuning import TuningRun, ate_against_truth, run_mapper, runs_from_scenario, tune

    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {scenario!r}")
    sc = load_scenario(scenario)
    rec = sc.run(seed=int(seed))
    if duration is not None:
        rec = rec.between(0.0, float(duration))
    tuned_on: List[int] = []
    if tuned is None and tune_seeds:
        tuned_on = [int(s) for s in tune_seeds if int(s) != int(seed)]
        runs = runs_from_scenario(scenario, tuned_on, duration)
        tuned = tune(runs, budget=tune_budget, max_evals=tune_evals, progress=progress).config
    configs = configurations(scenario, tuned)
    run = TuningRun(rec, f"{scenario} seed {int(seed)}")  # the truth as (N, 4), mapped from its first pose
    gt = run.groundtruth
    mids = sc.world.landmark_midpoints(sc.sensor_start)
    mappers = {k: run_mapper(c, run) for k, c in configs.items()}
    still = run_mapper(configs["published"], TuningRun(rec.between(0.0, standing_still_until(rec))))
    measure = lambda grid: map_obstacle_distances(grid, sc.sensor_start, mids, window=window)  # noqa: E731
    return ScenarioResult(
        scenario=scenario,
        seed=int(seed),
        configs=configs,
        mappers=mappers,
        still=still,
        groundtruth=gt,
        sensor_start=np.asarray(sc.sensor_start),
        true_m=sc.obstacle_distances(),
        still_m=measure(still.grid),
        after_m={k: measure(m.grid) for k, m in mappers.items()},
        ate_m={k: ate_against_truth(m.corrected, gt) for k, m in mappers.items()},
        ate_predicted_m={k: ate_against_truth(m.predicted, gt) for k, m in mappers.items()},
        tuned_on=tuned_on,
    )


# ------------------------------------------------------------------ figures (drawn in .drawing)


def _figure_names(scenario: str) -> Tuple[str, str, str]:
    s = SCENARIOS[scenario]
    n, letter = s["figures"], s["letter"]
    return (
        f"fig{n[0]}_scenario_{letter}_standing_still.png",
        f"fig{n[1]}_scenario_{letter}_predicted.png",
        f"fig{n[2]}_scenario_{letter}_corrected.png",
    )


# ------------------------------------------------------------------ everything at once


def make_figures(
    out_dir: Union[str, Path],
    *,
    seed: int = 0,
    duration: Optional[float] = None,
    tuned: Optional[MapperConfig] = None,
    tune: bool = True,
    tune_budget: float = 30.0,
    tune_evals: int = 60,
    dpi: int = 120,
    size=None,
    progress: bool = False,
) -> Dict[str, object]:
    """Write every figure and table to ``out_dir`` (headless); returns {"files": [paths],
    "results": [ScenarioResult A, B]}.

    ``seed`` : the simulation seed of the figures. ``duration`` : keep the first that many
    seconds of each scenario. ``tuned`` : a tuned configuration to show; otherwise, with
    ``tune``, one is searched per scenario on the three seeds after ``seed`` (``tune_budget``
    s and ``tune_evals`` evaluations at most each); ``tune=False`` leaves it out.
    ``dpi`` : of the PNG files; ``size`` : (width, height) in inches of the single figures.
    """
    seeds = [s for s in range(int(seed) + 1, int(seed) + 4)] if tune else []
    results = [
        reproduce(
            name,
            seed,
            duration=duration,
            tuned=tuned,
            tune_seeds=seeds,
            tune_budget=tune_budget,
            tune_evals=tune_evals,
            progress=progress,
        )
        for name in SCENARIOS
    ]
    files: List[Path] = []
    for r in results:
        files += write_figures(r, out_dir, dpi=dpi, size=size)
    files += write_tables(results, out_dir)
    return {"files": files, "results": results}


def figures_command(args) -> int:
    """Handler of ``lidarmap figures``; returns the exit status."""
    tuned = MapperConfig.from_yaml(args.tuned) if args.tuned else None
    res = make_figures(
        args.out,
        seed=args.seed,
        duration=args.duration,
        tuned=tuned,
        tune=not args.no_tune,
        tune_budget=args.tune_budget,
        tune_evals=args.tune_evals,
        dpi=args.dpi,
        size=args.size,
        progress=not args.no_progress,
    )
    for r in res["results"]:
        still = obstacle_table(r.true_m, r.still_m)
        print(
            f"{r.scenario}: standing-still MAE {_mm(still.mae_mm)} mm (thesis {SCENARIOS[r.scenario]['mae_mm']:.2f} mm); "
            + ", ".join(f"ATE {k} {v:.4f} m" for k, v in r.ate_m.items())
        )
    for p in res["files"]:
        print(p)
    return 0


_DESCRIPTION = (
    "Simulate the thesis's scenarios A and B and write the equivalents of Figures 21-23 and 25-27, "
    "Tables 2-3 (Markdown and CSV) and the ATE of each configuration."
)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m lidarmap.figures --out DIR [...]``: the same as ``lidarmap figures``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m lidarmap.figures", description=_DESCRIPTION)
    _figures_arguments(parser)
    args = parser.parse_args(argv)
    return args.func(args)


def _figures_arguments(p) -> None:
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="simulation seed of the figures (default: %(default)s)")
    p.add_argument("--duration", type=float, help="keep only the first DURATION s of each scenario")
    p.add_argument("--tuned", help="a tuned configuration YAML to show instead of tuning one")
    p.add_argument("--no-tune", action="store_true", help="leave the tuned configuration out")
    p.add_argument("--tune-budget", type=float, default=30.0, help="tuning time per scenario, s (default: %(default)s)")
    p.add_argument("--tune-evals", type=int, default=60, help="tuning evaluations per scenario (default: %(default)s)")
    from ..commands.options import add_image_options

    add_image_options(p)  # --size WxH of the single figures, --dpi of every PNG
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=figures_command)


if __name__ == "__main__":
    raise SystemExit(main())
