"""The relation error of Kümmerle et al. 2009 on ground-truth relation files (see
:mod:`lidarmap.accuracy.metrics`)."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

import numpy as np

from ..io._text import LogFormatError
from ..core._poses import between
from ._trajectories import _lines_of_eight, lookup_poses


# ------------------------------------------------------------------ Kümmerle relations


def read_relations(path) -> np.ndarray:
    """Read a ``.relations`` file (``t1 t2 x y z roll pitch yaw`` per line: the pose of the
    robot at t2 in its frame at t1, m and rad) into (R, 5) [t1 s, t2 s, x m, y m, yaw rad].

    z, roll and pitch must be zero (planar relations); anything else raises LogFormatError
    with the line number, as do lines without 8 numbers.
    """
    rows = []
    needs = "a relation needs 8 values (timestamp1 timestamp2 x y z roll pitch yaw)"
    for lineno, values in _lines_of_eight(path, needs, "relation"):
        t1, t2, x, y, z, roll, pitch, yaw = values
        if z != 0.0 or roll != 0.0 or pitch != 0.0:
            raise LogFormatError(path, lineno, "not a planar relation (z, roll or pitch is not zero)")
        rows.append((t1, t2, x, y, yaw))
    if not rows:
        raise LogFormatError(path, None, "no relations: empty file")
    return np.array(rows)


@dataclass(frozen=True)
class RelationResult:
    """Relation error (Kümmerle et al. 2009): ``matched`` of ``total`` relations had both poses;
    mean and standard deviation of the absolute translation error (m) and rotation error (deg)
    over them; per-relation errors and the mask of the matched relations."""

    matched: int
    total: int
    translation_mean_m: float
    translation_std_m: float
    rotation_mean_deg: float
    rotation_std_deg: float
    translation_errors_m: np.ndarray = field(repr=False)
    rotation_errors_deg: np.ndarray = field(repr=False)
    matched_mask: np.ndarray = field(repr=False)

    def summary(self) -> dict:
        """The figures as plain numbers (m and deg), for printing or JSON."""
        d = asdict(self)
        for k in ("translation_errors_m", "rotation_errors_deg", "matched_mask"):
            d.pop(k)
        return d

    def __str__(self) -> str:
        return (
            f"relations matched {self.matched}/{self.total}: translation {self.translation_mean_m:.4f} "
            f"+- {self.translation_std_m:.4f} m, rotation {self.rotation_mean_deg:.3f} "
            f"+- {self.rotation_std_deg:.3f} deg"
        )


def relation_error(trajectory, relations, *, max_dt: float = 0.001, interpolate: bool = False) -> RelationResult:
    """Relation error of a trajectory (N, 4) against relations ((R, 5) from read_relations, or
    a path to a ``.relations`` file).

    Each relation is used when the trajectory has a pose at both of its timestamps: the
    nearest pose within ``max_dt`` s (default 1 ms: the Freiburg relations are stamped with
    the laser messages' ipc_timestamp to 10 us, so a trajectory with one pose per scan
    matches them exactly), or with ``interpolate=True`` an interpolation between poses within
    ``max_dt`` s. The others are not matched and are left out of the statistics.
    """
    rel = (
        read_relations(relations)
        if isinstance(relations, (str, os.PathLike))
        else np.asarray(relations, dtype=np.float64)
    )
    if rel.ndim != 2 or rel.shape[1] != 5:
        raise ValueError(f"relations must have shape (R, 5) [t1, t2, x, y, yaw], got {rel.shape}")
    p1, ok1 = lookup_poses(trajectory, rel[:, 0], max_dt=max_dt, interpolate=interpolate)
    p2, ok2 = lookup_poses(trajectory, rel[:, 1], max_dt=max_dt, interpolate=interpolate)
    ok = ok1 & ok2
    err = between(rel[ok, 2:5], between(p1[ok], p2[ok]))  # delta*^-1 delta
    trans = np.hypot(err[:, 0], err[:, 1])
    rot = np.degrees(np.abs(err[:, 2]))
    nan = float("nan")
    return RelationResult(
        matched=int(ok.sum()),
        total=int(rel.shape[0]),
        translation_mean_m=float(trans.mean()) if trans.size else nan,
        translation_std_m=float(trans.std()) if trans.size else nan,
        rotation_mean_deg=float(rot.mean()) if rot.size else nan,
        rotation_std_deg=float(rot.std()) if rot.size else nan,
        translation_errors_m=trans,
        rotation_errors_deg=rot,
        matched_mask=ok,
    )
