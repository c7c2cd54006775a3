"""Trajectory and map evaluation: TUM files, ATE, RPE, Kümmerle relation error, obstacle table.

A trajectory is an (N, 4) float64 array of rows [t s, x m, y m, theta rad] (robot poses in
the plane). TUM files (``timestamp x y z qx qy qz qw``, read by evo) hold the same with
z = 0 and the yaw as a quaternion about z.

* ATE (absolute trajectory error): the translation error of each associated pose,
  optionally after the rigid SE(2) alignment that minimises it (Umeyama 1991 / Horn 1987,
  no scale), summarised as RMSE, mean, median, std and max in m.
* RPE (relative pose error): for pose pairs (i, j) a fixed number of frames or metres
  apart, E = inv(inv(ref_i) ref_j) (inv(est_i) est_j); translation |E_xy| in m, rotation
  |E_theta| in deg.
* Relation error (Kümmerle et al. 2009, "On measuring the accuracy of SLAM algorithms",
  Autonomous Robots 27:397-407, eq. 2 and its tables): for each ground-truth relation
  delta*_ij (pose at t_j in the frame at t_i), delta_ij = inv(x_i) x_j of our trajectory and
  the error e = delta*_ij^-1 delta_ij; the translation error is |e_xy| (m), the rotation error
  |wrap(e_theta)| (deg), reported as mean +- standard deviation of these absolute errors,
  as the published tables do.
* The obstacle table of the thesis (Tables 2-3): true and map distances in mm, the absolute
  error and its mean (MAE).

Poses are looked up by timestamp: the nearest pose within ``max_dt`` seconds, or with
``interpolate=True`` a linear interpolation (heading along the shorter arc) between the two
poses around the time, both within ``max_dt`` of it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ._obstacle_table import ObstacleTable, obstacle_table
from ._pose_error import AteResult, RpeResult, align_se2, ate, rpe
from ._pose_error import trajectory_ate as trajectory_ate
from ._relations import RelationResult, read_relations, relation_error
from ._trajectories import ErrorStats, as_trajectory, associate, lookup_poses, read_tum, transform_trajectory, write_tum

# Trajectories and their association (_trajectories), ATE and RPE (_pose_error), the
# relation error (_relations) and the obstacle table (_obstacle_table) are separate
# concerns; this module gathers their public names and makes the one call the CLI uses.

__all__ = [
    "AteResult",
    "ErrorStats",
    "ObstacleTable",
    "RelationResult",
    "RpeResult",
    "align_se2",
    "as_trajectory",
    "associate",
    "ate",
    "evaluate",
    "lookup_poses",
    "obstacle_table",
    "read_relations",
    "read_tum",
    "relation_error",
    "rpe",
    "transform_trajectory",
    "write_tum",
]

# ------------------------------------------------------------------ one call for the CLI

MIN_PAIRED = 0.9
"""``evaluate`` refuses when fewer than this fraction of the poses or relations pair."""


def evaluate(
    trajectory_path,
    *,
    relations=None,
    groundtruth=None,
    max_dt: float | None = None,
    align: bool = True,
    rpe_delta: float = 1,
    rpe_unit: str = "frames",
    all_pairs: bool = False,
) -> dict:
    """Evaluate a TUM trajectory file; returns plain numbers (m, deg) for printing or JSON.

    Parameters
    ----------
    trajectory_path : a TUM file (``lidarmap replay`` writes ``trajectory_corrected.tum``).
    relations : a Kümmerle ``.relations`` file -> ``result["relations"]`` (relation_error).
    groundtruth : a TUM file (``.tum`` / ``.txt``) or any log that lidarmap.io reads with
        reference poses (e.g. the Intel / ACES corrected logs) -> ``result["ate"]`` and
        ``result["rpe"]``, with evo's conventions (:mod:`lidarmap.accuracy.evo_compat`):
        the numbers ``evo_ape tum GT TRAJ [--align]`` and ``evo_rpe tum GT TRAJ --delta D
        --delta_unit f|m [--all_pairs]`` print, each named in its ``definition``.
    max_dt : association tolerance, s (default 0.001 for relations; evo's --t_max_diff
        0.01 for ATE / RPE).
    align : SE(3) Umeyama alignment (evo's ``--align``) before the ATE.
    rpe_delta, rpe_unit, all_pairs : RPE pair spacing, in "frames" ("f") or "m", and
        evo's ``--all_pairs``.
    """
    traj = read_tum(trajectory_path)
    result: dict = {"trajectory": str(trajectory_path), "poses": int(traj.shape[0])}
    if relations is not None:
        r = relation_error(traj, relations, max_dt=0.001 if max_dt is None else max_dt)
        if r.matched < MIN_PAIRED * r.total:
            raise ValueError(
                f"only {r.matched} of {r.total} relations of {relations} pair with poses of "
                f"{trajectory_path} (needed {MIN_PAIRED:.0%}): are they stamped on the same clock?"
            )
        result["relations"] = {"file": str(relations), **r.summary()}
    if groundtruth is not None:
        result.update(
            _evo_metrics(
                traj,
                _reference_trajectory(groundtruth),
                str(groundtruth),
                trajectory_path,
                0.01 if max_dt is None else max_dt,
                align,
                rpe_delta,
                rpe_unit,
                all_pairs,
            )
        )
    return result


def _evo_metrics(traj, ref, gt_name, traj_name, max_diff, align, delta, unit, all_pairs) -> dict:
    from .evo_compat import evo_ape, evo_rpe, stats_dict

    units = {"frames": "f", "f": "f", "m": "m"}
    if unit not in units:
        raise ValueError(f"rpe_unit must be 'frames' ('f') or 'm', got {unit!r}")
    a = evo_ape(traj, ref, align=align, max_diff=max_diff)
    needed = MIN_PAIRED * min(len(traj), len(ref))
    if a.matched < needed:
        raise ValueError(
            f"only {a.matched} poses of {traj_name} pair with {gt_name} within {max_diff} s "
            f"(needed {math.ceil(needed)}): is it the right reference, on the same clock?"
        )
    T = a.alignment
    p = evo_rpe(traj, ref, delta=delta, unit=units[unit], all_pairs=all_pairs, max_diff=max_diff)
    return {
        "ate": {
            "file": gt_name,
            "definition": a.definition,
            "aligned": bool(align),
            "alignment": [float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])],
            "turned_over": bool(T[2, 2] < 0.0),
            "matched": a.matched,
            "poses": int(traj.shape[0]),
            **stats_dict(a.stats, "m"),
        },
        "rpe": {
            "definition": p.definition,
            "delta": float(delta),
            "unit": "frames" if units[unit] == "f" else "m",
            "all_pairs": bool(all_pairs),
            "pairs": p.pairs,
            **stats_dict(p.translation, "m", "translation_"),
            **stats_dict(p.rotation, "deg", "rotation_"),
        },
    }


def _reference_trajectory(groundtruth) -> np.ndarray:
    path = Path(os.fspath(groundtruth))
    if path.suffix.lower() in (".tum", ".txt"):
        return read_tum(path)
    from ..io import read_log

    return read_log(path).reference_trajectory()
