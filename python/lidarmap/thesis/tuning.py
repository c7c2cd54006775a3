"""Automatic tuning of the EKF's noise (Q and R) on runs with ground truth.

The thesis tuned Q and R by hand and found that the tuning decides the map (docs/theory.md
section 4). :func:`tune` searches them instead: it runs the :class:`~lidarmap.Mapper` on
recordings whose true trajectory is known (the virtual robot's ``truth`` stream) and
minimises the ATE (RMSE of the SE(2)-aligned corrected positions, m), optionally times a
consistency factor that pulls the filter's NEES and NIS towards their degrees of freedom.

The search is over the base-10 logarithms of the chosen variances, within bounds, with
SciPy's bounded Nelder-Mead started from the base configuration; its time is bounded by a
budget in seconds and a maximum number of mapper runs, and the best configuration seen is
returned whenever the search stops.

Parameters (``PARAMETERS``; SI units)

============================  =====================================================
``q_xy``, ``q_theta``          process noise per second of motion, ``ekf.Q`` (m^2/s, rad^2/s);
                               ``q_xy`` sets the x and y entries together
``q_x``, ``q_y``               the x or y entry alone
``r_xy``, ``r_theta``          fixed pose-observation noise, ``ekf.R`` (m^2, rad^2); tuning
                               either turns ``ekf.r_from_icp`` off
``r_x``, ``r_y``               the x or y entry alone
``gyro_variance``              the gyro heading observation (rad^2)
``icp_covariance_scale``       factor on the ICP covariance when R comes from ICP
``odometry_path``,             the wheel-odometry noise ``ekf.odometry_noise`` (m^2 per m,
``odometry_heading``,          rad^2 per m, rad^2 per rad): what the robot's own encoders
``odometry_turn``              predict with instead of ``Q dt`` when it is set
============================  =====================================================

Example
-------
>>> from lidarmap.tuning import runs_from_scenario, tune
>>> runs = runs_from_scenario("thesis-a", seeds=[1])
>>> result = tune(runs, budget=20, max_evals=40, progress=False)
>>> result.best.ate <= result.start.ate
True
>>> result.config.to_yaml("tuned.yaml")   # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ..config import MapperConfig
from ..accuracy.metrics import ate, lookup_poses, trajectory_ate
from ..mapping.mapper import Mapper
from ..io.recording import Recording
from ..core.se2 import wrap_angle
from .evaluator import Evaluator

__all__ = [
    "DEFAULT_PARAMETERS",
    "Evaluation",
    "PARAMETERS",
    "Parameter",
    "TuningResult",
    "TuningRun",
    "apply_values",
    "ate_against_truth",
    "consistency",
    "evaluate_config",
    "nees",
    "parameter_values",
    "run_mapper",
    "runs_from_log",
    "runs_from_scenario",
    "split_run",
    "tune",
]


# ------------------------------------------------------------------ the parameters


@dataclass(frozen=True)
class Parameter:
    """One tunable variance: its unit, default search bounds and how it reads and writes a config."""

    name: str
    unit: str
    bounds: Tuple[float, float]
    get: Callable[[MapperConfig], float] = field(repr=False)
    set: Callable[[MapperConfig, float], None] = field(repr=False)


def _diag(section: str, index: Sequence[int], fixed_r: bool = False):
    def get(c: MapperConfig) -> float:
        return float(getattr(c.ekf, section)[index[0]])

    def put(c: MapperConfig, v: float) -> None:
        values = [float(x) for x in getattr(c.ekf, section)]
        for i in index:
            values[i] = float(v)
        setattr(c.ekf, section, values)
        if fixed_r:
            c.ekf.r_from_icp = False

    return get, put


def _scalar(name: str):
    def get(c: MapperConfig) -> float:
        value = getattr(c.ekf, name)
        if value is None:
            raise ValueError(f"ekf.{name} is null in the base configuration: set it before tuning it")
        return float(value)

    def put(c: MapperConfig, v: float) -> None:
        setattr(c.ekf, name, float(v))

    return get, put


def _odometry(index: Sequence[int]):
    def get(c: MapperConfig) -> float:
        if c.ekf.odometry_noise is None:
            raise ValueError("ekf.odometry_noise is null in the base configuration: set it before tuning it")
        return float(c.ekf.odometry_noise[index[0]])

    def put(c: MapperConfig, v: float) -> None:
        values = [float(x) for x in c.ekf.odometry_noise]
        for i in index:
            values[i] = float(v)
        c.ekf.odometry_noise = values

    return get, put


PARAMETERS: Dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("q_xy", "m^2/s", (1e-9, 1e-1), *_diag("Q", (0, 1))),
        Parameter("q_x", "m^2/s", (1e-9, 1e-1), *_diag("Q", (0,))),
        Parameter("q_y", "m^2/s", (1e-9, 1e-1), *_diag("Q", (1,))),
        Parameter("q_theta", "rad^2/s", (1e-9, 1e0), *_diag("Q", (2,))),
        Parameter("r_xy", "m^2", (1e-8, 1e-1), *_diag("R", (0, 1), fixed_r=True)),
        Parameter("r_x", "m^2", (1e-8, 1e-1), *_diag("R", (0,), fixed_r=True)),
        Parameter("r_y", "m^2", (1e-8, 1e-1), *_diag("R", (1,), fixed_r=True)),
        Parameter("r_theta", "rad^2", (1e-8, 1e0), *_diag("R", (2,), fixed_r=True)),
        Parameter("gyro_variance", "rad^2", (1e-8, 1e0), *_scalar("gyro_variance")),
        Parameter("icp_covariance_scale", "1", (1e-2, 1e4), *_scalar("icp_covariance_scale")),
        Parameter("odometry_path", "m^2/m", (1e-8, 1e-1), *_odometry((0,))),
        Parameter("odometry_heading", "rad^2/m", (1e-8, 1e0), *_odometry((1,))),
        Parameter("odometry_turn", "rad^2/rad", (1e-8, 1e0), *_odometry((2,))),
    )
}

#: What :func:`tune` searches unless told otherwise (``gyro_variance`` only when the base
#: configuration has a separate gyro update; the odometry noise instead of ``q_xy`` and
#: ``q_theta`` when the base predicts the robot's encoders with ``ekf.odometry_noise``, as
#: the default preset does).
DEFAULT_PARAMETERS = ("q_xy", "q_theta", "r_xy", "r_theta", "gyro_variance")
ODOMETRY_PARAMETERS = ("odometry_path", "odometry_turn", "r_xy", "r_theta", "gyro_variance")
#: With R from the ICP covariance (``ekf.r_from_icp``) the factor on it is searched instead
#: of a fixed R, so that tuning leaves the base's choice alone.
R_FROM_ICP_PARAMETERS = ("icp_covariance_scale",)


def _check_names(names: Sequence[str]) -> List[str]:
    names = list(names)
    if not names:
        raise ValueError("parameters must name at least one of " + ", ".join(PARAMETERS))
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; known: {sorted(PARAMETERS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"parameters are listed twice: {names}")
    return names


def parameter_values(config: MapperConfig, names: Sequence[str]) -> Dict[str, float]:
    """{name: value} of the named parameters (see ``PARAMETERS``) in ``config``."""
    return {n: PARAMETERS[n].get(config) for n in _check_names(names)}


def apply_values(config: MapperConfig, values: Mapping[str, float]) -> MapperConfig:
    """A copy of ``config`` with the named parameters set (SI units, each > 0)."""
    _check_names(list(values))
    out = copy.deepcopy(config)
    for name, v in values.items():
        v = float(v)
        if not (v > 0.0) or not math.isfinite(v):
            raise ValueError(f"{name} must be a positive, finite variance ({PARAMETERS[name].unit}), got {v}")
        PARAMETERS[name].set(out, v)
    out.validate()
    return out


# ------------------------------------------------------------------ runs with ground truth


@dataclass
class TuningRun:
    """A recording with its true trajectory: ``groundtruth`` (N, 4) [t s, x m, y m, theta rad]
    and the mapper's ``start`` pose (the true pose at the first time)."""

    recording: Recording
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.recording, Recording):
            raise TypeError(f"recording must be a lidarmap.Recording, got {type(self.recording).__name__}")
        if len(self.recording.truth) < 2:
            raise ValueError(f"{self.name or 'recording'}: needs a ground-truth ('truth') stream of at least 2 poses")
        if len(self.recording.lidar) == 0:
            raise ValueError(f"{self.name or 'recording'}: has no LiDAR samples")
        self.groundtruth = self.recording.truth.trajectory
        self.start = self.groundtruth[0, 1:4].copy()


def split_run(run: TuningRun, length: float) -> List[TuningRun]:
    """Cut a run into consecutive windows of ``length`` s (the last one at least half as
    long), each a run of its own that starts from the true pose at its first time.

    The gyro yaw of each window is re-based to 0 at its start (the mapper takes the gyro's
    yaw as the turn since its start), and the command in force at a window's start is
    repeated there (commands drive the prediction when there are no encoders)."""
    d = _duration(length)
    rec = run.recording
    t_first, t_last = float(rec.truth.t[0]), float(rec.truth.t[-1])
    starts = list(np.arange(t_first, t_last, d))
    if len(starts) > 1 and t_last - starts[-1] < 0.5 * d:
        starts.pop()
    out = []
    for k, t0 in enumerate(starts):
        t1 = t_last + 1.0 if k == len(starts) - 1 else t0 + d
        out.append(TuningRun(_window(rec, float(t0), float(t1)), f"{run.name} [{t0:g}, {min(t1, t_last):g}) s"))
    return out


def _window(rec: Recording, t0: float, t1: float) -> Recording:
    from ..io.recording import Commands, GyroReadings

    w = rec.between(t0, t1)
    g = rec.gyro
    if len(w.gyro):
        before = g.yaw[g.t < t0]
        yaw0 = float(before[-1]) if before.size else 0.0
        w.gyro = GyroReadings(t=w.gyro.t, rate=w.gyro.rate, yaw=np.mod(w.gyro.yaw - yaw0, 2.0 * np.pi))
    c = rec.commands
    earlier = np.nonzero(c.t < t0)[0]
    if earlier.size and (len(w.commands) == 0 or w.commands.t[0] > t0):
        i = int(earlier[-1])
        first = Commands(t=[t0], code=c.code[i : i + 1], v=c.v[i : i + 1], omega=c.omega[i : i + 1])
        w.commands = Commands.concatenate([first, w.commands])
    return w


def _duration(value: Optional[float]) -> Optional[float]:
    if value is None:
        return None
    d = float(value)
    if not (d > 0.0) or not math.isfinite(d):
        raise ValueError(f"duration must be a positive number of seconds, got {value}")
    return d


def _cut(rec: Recording, duration: Optional[float]) -> Recording:
    d = _duration(duration)
    if d is None:
        return rec
    t0 = float(rec.truth.t[0]) if len(rec.truth) else 0.0
    return rec.between(t0, t0 + d)


def runs_from_scenario(name: str, seeds: Sequence[int] = (0,), duration: Optional[float] = None) -> List[TuningRun]:
    """Simulate a scenario (a shipped name or a YAML path) once per seed; ``duration``: keep
    only the first that many seconds of each run."""
    from ..sim import load_scenario

    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds must list at least one seed")
    sc = load_scenario(name)
    return [TuningRun(_cut(sc.run(seed=int(s)), duration), f"{sc.name} seed {int(s)}") for s in seeds]


def runs_from_log(path: Union[str, Path], duration: Optional[float] = None) -> List[TuningRun]:
    """A lidarmap log with a ground-truth stream (e.g. written from the virtual robot)."""
    from ..io.lmlog import read_log

    return [TuningRun(_cut(read_log(path), duration), Path(path).name)]


# ------------------------------------------------------------------ one evaluation


def run_mapper(config: MapperConfig, run: TuningRun) -> Mapper:
    """Map a whole run with ``config`` from its true start pose."""
    m = Mapper(config, start=run.start)
    m.feed(run.recording)
    m.finish()
    return m


def ate_against_truth(trajectory, groundtruth, *, align: bool = True) -> float:
    """ATE RMSE (m) of a trajectory (N, 4) against a densely sampled ground truth (M, 4): the
    truth is interpolated at every pose's time (poses it does not cover within 0.05 s are
    left out); with ``align`` after the best SE(2) alignment. NaN with fewer than 2 poses."""
    traj = np.asarray(trajectory, dtype=np.float64).reshape(-1, 4)
    if len(traj) < 2:
        return float("nan")
    if align:
        try:
            return trajectory_ate(traj, groundtruth).translation.rmse
        except ValueError:
            return float("nan")
    truth, ok = lookup_poses(groundtruth, traj[:, 0], max_dt=0.05, interpolate=True)
    if ok.sum() < 2:
        return float("nan")
    ref = np.column_stack([traj[ok, 0], truth[ok]])
    return ate(traj[ok], ref, align=False, max_dt=0.0).translation.rmse


def nees(mapper: Mapper, groundtruth) -> np.ndarray:
    """NEES of the corrected poses against the truth, (K, 2) rows [t s, NEES]:
    e^T P^-1 e with e = x_true - x_est (heading wrapped), P the filter's covariance.
    Poses whose time the truth does not cover (within 0.05 s) are left out."""
    est, P = mapper.corrected, mapper.covariances
    if len(est) == 0:
        return np.zeros((0, 2))
    truth, ok = lookup_poses(groundtruth, est[:, 0], max_dt=0.05, interpolate=True)
    e = truth[ok] - est[ok, 1:4]
    e[:, 2] = wrap_angle(e[:, 2])
    val = np.einsum("ki,ki->k", e, np.linalg.solve(P[ok], e[:, :, None])[:, :, 0])
    return np.column_stack([est[ok, 0], val])


def consistency(mapper: Mapper, groundtruth) -> Tuple[float, float]:
    """(NEES ratio, NIS ratio): mean NEES / 3 and sum of NIS / sum of their degrees of
    freedom; both are 1 for a consistent filter (NaN when there is nothing to average)."""
    ne = nees(mapper, groundtruth)
    ni = mapper.nis
    r_nees = float(ne[:, 1].mean() / 3.0) if len(ne) else float("nan")
    r_nis = float(ni[:, 1].sum() / ni[:, 2].sum()) if len(ni) else float("nan")
    return r_nees, r_nis


@dataclass
class Evaluation:
    """The result of mapping every run with one configuration.

    ``ate`` : mean over the runs of the ATE RMSE of the corrected trajectory, m
    (:func:`ate_against_truth`; inf when a run gives no trajectory).
    ``ates`` : per run, m. ``nees_ratio``, ``nis_ratio`` : means over runs (1 = consistent).
    ``objective`` : what the search minimises. ``values`` : the parameters, SI.
    ``seconds`` : wall time of the mapper runs. ``config`` : the configuration evaluated.
    """

    values: Dict[str, float]
    ate: float
    ates: List[float]
    nees_ratio: float
    nis_ratio: float
    objective: float
    seconds: float
    config: MapperConfig = field(repr=False)


def _objective(ate_m: float, nees_ratio: float, nis_ratio: float, weight: float) -> float:
    """ATE x (1 + w (ln(NEES/3)^2 + ln(NIS/dof)^2)): w = 0 is the ATE alone."""
    if weight == 0.0:
        return ate_m
    term = sum(math.log(r) ** 2 for r in (nees_ratio, nis_ratio) if r > 0 and math.isfinite(r))
    return ate_m * (1.0 + weight * term)


def evaluate_config(
    config: MapperConfig, runs: Sequence[TuningRun], *, consistency_weight: float = 0.0, names: Sequence[str] = ()
) -> Evaluation:
    """Map every run with ``config``; the ATE (SE(2)-aligned, m), consistency and objective."""
    from .evaluator import score_run

    runs = _check_runs(runs)
    return evaluation_of(config, [score_run(config, run) for run in runs], consistency_weight, names)


def evaluation_of(
    config: MapperConfig,
    scores: Sequence[Tuple[float, float, float, float]],
    consistency_weight: float,
    names: Sequence[str],
) -> Evaluation:
    """The :class:`Evaluation` of ``config`` from each run's (ATE m, NEES ratio, NIS ratio,
    seconds) (:func:`lidarmap.thesis.evaluator.score_run`)."""
    ates = [float(s[0]) for s in scores]
    mean_ate = float(np.mean(ates))
    if not math.isfinite(mean_ate):  # NaN: a run without a trajectory
        mean_ate = float("inf")
    cn, ci = _nanmean([s[1] for s in scores]), _nanmean([s[2] for s in scores])
    return Evaluation(
        parameter_values(config, names) if names else {},
        mean_ate,
        ates,
        cn,
        ci,
        _objective(mean_ate, cn, ci, consistency_weight),
        float(sum(s[3] for s in scores)),
        config,
    )


def _nanmean(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _check_runs(runs) -> List[TuningRun]:
    runs = [runs] if isinstance(runs, TuningRun) else list(runs)
    if not runs:
        raise ValueError("runs must hold at least one TuningRun")
    for r in runs:
        if not isinstance(r, TuningRun):
            raise TypeError(f"runs must be TuningRun objects (see runs_from_scenario), got {type(r).__name__}")
    return runs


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
    p.add_argument(
        "--preset", default="default", choices=["default", "thesis"], help="base preset (default: %(default)s)"
    )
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
