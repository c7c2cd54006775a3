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

# The parameters, the runs and their evaluation (the objective), the search and the command
# are separate concerns, each in its own module; this one documents tuning and gathers the
# public names.
from ._tuning_cli import add_tune_command as add_tune_command
from ._tuning_cli import tune_command as tune_command
from ._tuning_evaluation import (
    Evaluation,
    TuningRun,
    ate_against_truth,
    consistency,
    evaluate_config,
    nees,
    run_mapper,
    runs_from_log,
    runs_from_scenario,
    split_run,
)
from ._tuning_evaluation import evaluation_of as evaluation_of
from ._tuning_parameters import DEFAULT_PARAMETERS, PARAMETERS, Parameter, apply_values, parameter_values
from ._tuning_parameters import ODOMETRY_PARAMETERS as ODOMETRY_PARAMETERS
from ._tuning_parameters import R_FROM_ICP_PARAMETERS as R_FROM_ICP_PARAMETERS
from ._tuning_search import TuningResult, tune
from ._tuning_search import config_changes as config_changes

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
