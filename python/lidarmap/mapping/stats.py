"""What the mapper did: :class:`MapperStats`, its counts, reasons and one-line health."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Dict, List

import numpy as np

__all__ = ["MapperStats"]


@dataclass
class MapperStats:
    """Counts of what the mapper did (for reports and tests).

    revolutions : scans processed; aligned / rejected : alignments trusted / refused;
    too_few_points : scans with fewer than ``scan.min_points`` returns (not aligned);
    predictions, gyro_updates, keyframes, loop_closures : as named; recovery_attempts :
    ICP starts other than the prediction; correlative_attempts : correlative searches;
    relocalisations : filter restarts from an alignment far from the prediction;
    merged : revolutions with too few returns aligned together with a later one;
    merged_aligned : those of them whose joint alignment was trusted;
    icp_iterations : of every alignment judged; rejections : refused alignments by reason
    (:meth:`~lidarmap.mapping.matching.ScanMatcher.judge`).
    """

    revolutions: int = 0
    aligned: int = 0
    rejected: int = 0
    too_few_points: int = 0
    predictions: int = 0
    gyro_updates: int = 0
    keyframes: int = 0
    loop_closures: int = 0
    recovery_attempts: int = 0
    correlative_attempts: int = 0
    relocalisations: int = 0
    merged: int = 0
    merged_aligned: int = 0
    icp_iterations: List[int] = field(default_factory=list)
    rejections: Dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> Dict[str, float]:
        """Every count, the median of ``icp_iterations`` in its place, and the rejections
        by reason as ``rejected_<reason>``."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("icp_iterations", "rejections")}
        d["icp_iterations_median"] = float(np.median(self.icp_iterations)) if self.icp_iterations else 0.0
        d.update({f"rejected_{k.replace(' ', '_')}": v for k, v in sorted(self.rejections.items())})
        return d

    @property
    def aligned_fraction(self) -> float:
        """Scans after the first whose pose a trusted alignment corrected, alone or merged
        with the next (too few returns), as a fraction."""
        return (self.aligned + self.merged_aligned) / max(self.revolutions - 1, 1)

    def health(self) -> str:
        """One line: aligned %, why scans were refused, filter restarts, closures."""
        why = ", ".join(f"{v} {k}" for k, v in sorted(self.rejections.items(), key=lambda kv: -kv[1]))
        return (
            f"{100.0 * self.aligned_fraction:.1f} % of scans aligned; refused: {why or 'none'}; "
            f"{self.too_few_points} with too few returns ({self.merged_aligned} of them aligned with the next); "
            f"{self.relocalisations} filter restarts, "
            f"{self.correlative_attempts} correlative searches, {self.loop_closures} loop closures"
        )
