"""The tuning runs (recordings with ground truth) and one evaluation of a configuration on them:
the ATE, the filter's consistency (NEES, NIS) and the objective the search minimises."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..config import MapperConfig
from ..accuracy.metrics import ate, lookup_poses, trajectory_ate
from ..mapping.mapper import Mapper
from ..io.recording import Recording
from ..core.se2 import wrap_angle

from ._tuning_parameters import parameter_values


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
