"""The search of :func:`tune`: bounded Nelder-Mead over the base-10 logarithms of the variances,
within a time budget and a number of evaluations (see :mod:`lidarmap.thesis.tuning`)."""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..config import MapperConfig
from .evaluator import Evaluator

from ._tuning_evaluation import Evaluation, TuningRun, _check_runs
from ._tuning_parameters import (
    PARAMETERS,
    DEFAULT_PARAMETERS,
    ODOMETRY_PARAMETERS,
    R_FROM_ICP_PARAMETERS,
    _check_names,
    apply_values,
    parameter_values,
)


# ------------------------------------------------------------------ the search


@dataclass
class TuningResult:
    """What :func:`tune` found.

    ``config`` : the base configuration with the best values (YAML with ``config.to_yaml``);
    the base itself if nothing beat it.
    ``best``, ``start`` : the :class:`Evaluation` of the best values and of the base
    configuration as given. ``history`` : every evaluation in order, the base's first.
    ``stopped`` : why the search ended
    ("converged", "budget" or "max_evals"). ``seconds`` : wall time.
    """

    config: MapperConfig
    best: Evaluation
    start: Evaluation
    history: List[Evaluation]
    stopped: str
    seconds: float

    def summary(self) -> str:
        """What the search did and every value the tuned configuration changes, one a line."""
        lines = [
            f"{len(self.history)} evaluations in {self.seconds:.1f} s ({self.stopped}); "
            f"ATE {self.start.ate:.4f} m -> {self.best.ate:.4f} m"
        ]
        for name, v in self.best.values.items():
            lines.append(
                f"  {name:<22} {self.start.values.get(name, float('nan')):.3g} -> {v:.3g} {PARAMETERS[name].unit}"
            )
        changes = config_changes(self.start.config, self.config)
        if changes:
            lines.append("the tuned configuration changes:")
            lines += [f"  {key}: {a} -> {b}" for key, a, b in changes]
        else:
            lines.append("the tuned configuration is the base configuration (nothing beat it)")
        return "\n".join(lines)


def config_changes(before: MapperConfig, after: MapperConfig) -> List[Tuple[str, Any, Any]]:
    """(key path, old, new) of every value that differs between two configurations."""

    def flat(d: Mapping[str, Any], prefix: str = "") -> Dict[str, Any]:
        out: Dict[str, Any] = {}
        for k, v in d.items():
            if isinstance(v, Mapping):
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    a, b = flat(before.to_dict()), flat(after.to_dict())
    return [(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


class _Stop(Exception):
    def __init__(self, why: str):
        self.why = why


def tune(
    runs: Sequence[TuningRun],
    base: Optional[MapperConfig] = None,
    *,
    parameters: Optional[Sequence[str]] = None,
    bounds: Optional[Mapping[str, Tuple[float, float]]] = None,
    budget: float = 120.0,
    max_evals: int = 100,
    consistency_weight: float = 0.0,
    progress: bool = True,
    jobs: Optional[int] = 1,
) -> TuningResult:
    """Search Q and R (and the other ``parameters``) that minimise the ATE on ``runs``.

    Parameters
    ----------
    runs : :class:`TuningRun` objects (see :func:`runs_from_scenario`, :func:`runs_from_log`).
    base : the configuration to start from and to keep everything else of (default: the
        "default" preset).
    parameters : names from ``PARAMETERS`` (default: ``DEFAULT_PARAMETERS``, or
        ``ODOMETRY_PARAMETERS`` when the base has ``ekf.odometry_noise``; ``icp_covariance_scale``
        instead of ``r_xy`` and ``r_theta`` when its R comes from ICP; without
        ``gyro_variance`` when the base has no separate gyro update).
    bounds : {name: (low, high)} in the parameter's SI unit, instead of its default bounds.
    budget : wall-time limit of the search, s: no evaluation starts that would, at the pace
        of the ones before it, end after it (the base's evaluation always runs).
    max_evals : the most evaluations (each maps every run once), the base's included.
    consistency_weight : w of the objective ATE x (1 + w (ln(NEES/3)^2 + ln(NIS/dof)^2)); 0: ATE alone.
    progress : show a tqdm progress bar with the best ATE so far.
    jobs : processes mapping the runs of an evaluation and the first simplex's vertices in
        parallel (None: every core); any number takes the same steps to the same result.
    """
    t_start = time.perf_counter()  # the budget counts from here, imports included
    from scipy.optimize import minimize
    from tqdm.auto import tqdm

    runs = _check_runs(runs)
    base = MapperConfig.preset("default") if base is None else base
    if not isinstance(base, MapperConfig):
        raise TypeError(f"base must be a MapperConfig, got {type(base).__name__}")
    if parameters is None:
        separate_gyro = base.ekf.gyro_variance is not None and base.ekf.heading_from == "icp+gyro"
        default = list(DEFAULT_PARAMETERS if base.ekf.odometry_noise is None else ODOMETRY_PARAMETERS)
        if base.ekf.r_from_icp:
            default = [p for p in default if p not in ("r_xy", "r_theta")] + list(R_FROM_ICP_PARAMETERS)
        parameters = [p for p in default if p != "gyro_variance" or separate_gyro]
    names = _check_names(parameters)
    budget = float(budget)
    if not (budget > 0.0) or not math.isfinite(budget):
        raise ValueError(f"budget must be a positive number of seconds, got {budget}")
    if isinstance(max_evals, bool) or int(max_evals) != max_evals or max_evals < 2:
        raise ValueError(f"max_evals must be a whole number >= 2, got {max_evals}")
    w = float(consistency_weight)
    if not (w >= 0.0) or not math.isfinite(w):
        raise ValueError(f"consistency_weight must be >= 0, got {consistency_weight}")
    lo, hi = _log_bounds(names, bounds or {})
    start_values = parameter_values(base, names)
    x0 = np.clip(np.log10([start_values[n] for n in names]), lo, hi)

    history: List[Evaluation] = []
    cache: Dict[tuple, float] = {}
    # The bar counts the budget's seconds, so that its ETA is the time the search may still take.
    bar = tqdm(
        total=budget,
        desc="tune",
        unit="s",
        disable=not progress,
        leave=False,
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}{postfix}]",
    )

    def tick() -> None:
        bar.n = min(time.perf_counter() - t_start, budget)
        bar.set_postfix_str(f"{len(history)} evals, best ATE {min(h.ate for h in history):.4f} m")

    evaluator = Evaluator(runs, jobs=jobs, consistency_weight=w, names=names)
    ready: Dict[tuple, Evaluation] = {}  # evaluations made ahead, in parallel, for the search to take

    def evaluate(x: np.ndarray) -> float:
        key = tuple(np.round(x, 9))
        if key in cache:
            return cache[key]
        if len(history) >= max_evals:
            raise _Stop("max_evals")
        # Start no evaluation that would not end within the budget: each takes about as
        # long as the ones before it (the same runs are mapped every time).
        if history and time.perf_counter() - t_start + _typical_seconds(history) > budget:
            raise _Stop("budget")
        ev = ready.pop(key, None) or evaluator.one(apply_values(base, _values(names, x, lo, hi)))
        history.append(ev)
        cache[key] = ev.objective
        tick()
        return ev.objective

    stopped = "converged"
    simplex = _simplex(x0, lo, hi)
    try:
        history.append(_first_evaluations(evaluator, base, simplex, names, lo, hi, int(max_evals), ready))
        tick()
        minimize(
            evaluate,
            x0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi)),
            options={"initial_simplex": simplex, "xatol": 0.02, "fatol": 1e-6, "maxfev": int(max_evals) + 10},
        )
    except _Stop as stop:
        stopped = stop.why
    finally:
        bar.close()
        evaluator.close()
    best = min(history, key=lambda h: h.objective)
    return TuningResult(copy.deepcopy(best.config), best, history[0], history, stopped, time.perf_counter() - t_start)


def _typical_seconds(history: Sequence[Evaluation]) -> float:
    """The median time of the last few evaluations, s."""
    return float(np.median([h.seconds for h in history[-5:]]))


def _values(names: Sequence[str], x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Dict[str, float]:
    """The parameters' values (SI) at the search point ``x`` (log10, clipped to the bounds)."""
    return {n: float(10.0**v) for n, v in zip(names, np.clip(x, lo, hi))}


def _first_evaluations(
    evaluator, base: MapperConfig, simplex: np.ndarray, names, lo, hi, max_evals: int, ready: Dict[tuple, Evaluation]
) -> Evaluation:
    """The base's evaluation; with a pool, the first simplex's too, all at once, put in
    ``ready`` by search point for Nelder-Mead, which asks for them one by one before its
    first step."""
    ahead = simplex[: max_evals - 1] if evaluator.jobs > 1 else simplex[:0]
    first = evaluator.many([base] + [apply_values(base, _values(names, x, lo, hi)) for x in ahead])
    ready.update((tuple(np.round(x, 9)), ev) for x, ev in zip(ahead, first[1:]))
    return first[0]


def _log_bounds(names: Sequence[str], bounds: Mapping[str, Tuple[float, float]]) -> Tuple[np.ndarray, np.ndarray]:
    unknown = set(bounds) - set(names)
    if unknown:
        raise ValueError(f"bounds name parameters that are not tuned: {sorted(unknown)}")
    lo, hi = [], []
    for n in names:
        a, b = bounds.get(n, PARAMETERS[n].bounds)
        if not (0.0 < float(a) < float(b)) or not math.isfinite(float(b)):
            raise ValueError(f"bounds[{n!r}] must be (low, high) with 0 < low < high, got ({a}, {b})")
        lo.append(math.log10(a))
        hi.append(math.log10(b))
    return np.array(lo), np.array(hi)


def _simplex(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, step: float = 1.0) -> np.ndarray:
    """x0 and one vertex a decade away along each axis (towards the wider side of the bounds)."""
    verts = [x0]
    for i in range(x0.size):
        v = x0.copy()
        v[i] = x0[i] + step if hi[i] - x0[i] >= x0[i] - lo[i] else x0[i] - step
        verts.append(np.clip(v, lo, hi))
    return np.array(verts)
