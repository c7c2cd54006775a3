"""``lidarmap tune``: the command's arguments and its handler."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import List


from ..config import PRESETS, MapperConfig

from ._tuning_evaluation import runs_from_log, runs_from_scenario
from ._tuning_parameters import ODOMETRY_PARAMETERS, PARAMETERS
from ._tuning_search import tune


# ------------------------------------------------------------------ the command line


def _seed_list(text: str) -> List[int]:
    """argparse type of ``--seeds``: comma-separated whole numbers >= 0."""
    parts = [s.strip() for s in str(text).split(",") if s.strip()]
    if not parts or not all(s.isdigit() for s in parts):
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers >= 0 such as 0,1,2, got {text!r}")
    return [int(s) for s in parts]


def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (v > 0.0) or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def _evals(text: str) -> int:
    if not text.strip().isdigit() or int(text) < 2:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 2, got {text!r}")
    return int(text)


def add_tune_command(subparsers) -> None:
    """Register ``lidarmap tune LOG --out config.yaml`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "tune",
        help="search the EKF's Q and R that minimise the ATE on a run with ground truth",
        description="Search the EKF's Q and R (log-space Nelder-Mead, bounded time) that minimise the ATE "
        "of the corrected trajectory on a run with ground truth, and write the configuration.",
    )
    p.add_argument(
        "log",
        metavar="LOG",
        help="a lidarmap log with a ground-truth stream, or a scenario name "
        "(thesis-a, thesis-b, office-loop, cluttered-room)",
    )
    p.add_argument("--out", required=True, help="where to write the tuned configuration (YAML)")
    p.add_argument("--preset", default="default", choices=PRESETS, help="base preset (default: %(default)s)")
    p.add_argument("--config", help="base configuration YAML (instead of --preset)")
    p.add_argument(
        "--seeds", type=_seed_list, default=[0], help="scenario seeds to tune on, comma-separated (default: 0)"
    )
    p.add_argument("--duration", type=_positive_seconds, help="use only the first DURATION s of each run")
    p.add_argument(
        "--params",
        help=f"comma-separated parameters of {', '.join(PARAMETERS)} (default: "
        f"{','.join(ODOMETRY_PARAMETERS)} with R from ICP: see lidarmap.thesis.tuning.tune)",
    )
    p.add_argument(
        "--budget",
        type=_positive_seconds,
        default=120.0,
        help="time limit of the whole command, s, simulating the runs included (default: %(default)s)",
    )
    p.add_argument("--max-evals", type=_evals, default=100, help="most evaluations, >= 2 (default: %(default)s)")
    p.add_argument(
        "--consistency",
        type=float,
        default=0.0,
        help="weight of the NEES/NIS consistency factor (default: %(default)s: ATE alone)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="processes mapping the runs (default: every core); the result is the same for any number",
    )
    p.set_defaults(func=tune_command)


def tune_command(args) -> int:
    """Handler of ``lidarmap tune``; returns the exit status."""
    t0 = time.perf_counter()
    base = MapperConfig.from_yaml(args.config) if args.config else MapperConfig.preset(args.preset)
    if Path(args.log).is_file():
        runs = runs_from_log(args.log, args.duration)
    else:
        runs = runs_from_scenario(args.log, args.seeds, args.duration)
    params = [s.strip() for s in args.params.split(",")] if args.params else None
    left = args.budget - (time.perf_counter() - t0)  # the budget covers preparing the runs too
    result = tune(
        runs,
        base,
        parameters=params,
        budget=max(left, 1e-3),
        max_evals=args.max_evals,
        consistency_weight=args.consistency,
        progress=not args.no_progress,
        jobs=args.jobs,
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    result.config.to_yaml(out)
    print(result.summary())
    print(f"wrote {out}")
    return 0
