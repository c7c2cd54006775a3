"""Evaluations of mapper configurations for :func:`lidarmap.tuning.tune`, serially or on
every core.

An evaluation maps every tuning run with one configuration (:func:`~lidarmap.tuning.evaluate_config`).
With ``jobs`` > 1 an :class:`Evaluator` keeps a process pool whose workers each hold the runs
(sent once, when the pool starts); a configuration's runs are mapped in parallel, and so are
the configurations of a batch (:meth:`Evaluator.many`: the search's first simplex). The
mapper is deterministic, so a worker computes exactly what the parent would: the search
takes the same steps and returns the same result for any number of jobs.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from typing import List, Optional, Sequence, Tuple

__all__ = ["Evaluator", "default_jobs"]

_RUNS: list = []  # a worker's tuning runs (set by _start)


def default_jobs() -> int:
    """The processes ``jobs=None`` means: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _start(runs) -> None:
    global _RUNS
    _RUNS = list(runs)


def score_run(config, run) -> Tuple[float, float, float, float]:
    """(ATE m, NEES ratio, NIS ratio, seconds) of one run mapped with ``config``."""
    from .tuning import ate_against_truth, consistency, run_mapper

    t0 = time.perf_counter()
    m = run_mapper(config, run)
    cn, ci = consistency(m, run.groundtruth)
    return ate_against_truth(m.corrected, run.groundtruth), cn, ci, time.perf_counter() - t0


def _score_in_worker(config, index: int):
    return score_run(config, _RUNS[index])


class Evaluator:
    """Maps configurations on ``runs`` and makes :class:`~lidarmap.tuning.Evaluation` objects
    (objective with ``consistency_weight``; ``values`` of the parameters ``names``).

    ``jobs`` : processes (None: every core, :func:`default_jobs`); 1 maps in this process.
    A pool is started only when there is more than one job. Use as a context manager, or
    call :meth:`close`.
    """

    def __init__(
        self, runs: Sequence, *, jobs: Optional[int] = 1, consistency_weight: float = 0.0, names: Sequence[str] = ()
    ):
        n = default_jobs() if jobs is None else jobs
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"jobs must be a whole number >= 1 or None (every core), got {jobs!r}")
        self.runs, self.weight, self.names = list(runs), float(consistency_weight), list(names)
        self.jobs = int(n)
        self._pool = (
            ProcessPoolExecutor(self.jobs, initializer=_start, initargs=(self.runs,)) if self.jobs > 1 else None
        )

    def __enter__(self) -> "Evaluator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the pool (evaluations in progress finish first)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def one(self, config):
        """The :class:`~lidarmap.tuning.Evaluation` of one configuration."""
        return self.many([config])[0]

    def many(self, configs: Sequence) -> List:
        """The evaluations of ``configs``, in order; all their runs at once on the pool."""
        if self._pool is None:
            return [self._evaluation(c, [score_run(c, r) for r in self.runs]) for c in configs]
        futures = [[self._pool.submit(_score_in_worker, c, k) for k in range(len(self.runs))] for c in configs]
        return [self._evaluation(c, [f.result() for f in fs]) for c, fs in zip(configs, futures)]

    def _evaluation(self, config, scores):
        from .tuning import evaluation_of

        return evaluation_of(config, scores, self.weight, self.names)
