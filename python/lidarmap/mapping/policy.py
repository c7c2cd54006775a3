"""The filter policy: what an alignment and the gyro do to the EKF.

- The observation noise R of an ICP pose: its covariance times ``icp_covariance_scale``,
  floored at ``r_floor`` (``r_from_icp``), or the configured fixed R (the thesis).
- The update: the ICP pose as a full-pose observation (eqs. 23-26, 30), with its heading
  replaced by the gyro's (``heading_from="gyro"``, the thesis) or followed by a separate gyro
  heading update (``"icp+gyro"``); the published program's observation bug on request.
- A relocalisation instead of an update when a start other than the prediction won and the
  scan fits the map far outside the gate around the prediction: the prediction was wrong
  (an odometry jump), and a Kalman update would average the two.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from ..config import MapperConfig
from ..core.ekf import EKF
from ..core.icp import IcpResult
from ..core.se2 import _between, _pose_of
from ._rows import Rows

__all__ = ["FilterPolicy"]


#: 99.9 % quantile of the chi-square distribution with 3 degrees of freedom.
CHI2_3DOF_999 = 16.27


class FilterPolicy:
    """Apply observations to ``ekf`` by the rules of ``config`` (see the module docstring).

    ``heading_at(t)`` gives the gyro's heading (rad, map frame) at time t, or None.
    Every update's NIS is recorded in :attr:`nis` as (t s, NIS, dof).
    """

    def __init__(self, config: MapperConfig, ekf: EKF, heading_at: Callable[[float], Optional[float]]):
        self.config = config
        self.ekf = ekf
        self.heading_at = heading_at
        self.nis = Rows(3)  # (t s, NIS, dof) per update
        self.gyro_updates = 0
        self.gated = 0  # recovered alignments left out by the gate of :meth:`apply`

    def observation_noise(self, r: IcpResult) -> np.ndarray:
        """R (m^2, rad^2) of an ICP pose."""
        e = self.config.ekf
        if not e.r_from_icp:
            return np.diag(e.R)
        return e.icp_covariance_scale * 0.5 * (r.covariance + r.covariance.T) + np.diag(e.r_floor)

    def apply(self, r: IcpResult, t: float, *, recovered: bool = False, gate: bool = False) -> bool:
        """Correct the filter with the trusted alignment ``r`` at time t; True when it
        restarted the filter from the alignment instead (a relocalisation).

        With ``gate`` (the prediction's covariance comes from a motion model, and the robot
        is not lost), a recovered alignment is an observation like any other: fused by the
        update when it is plausible under P + R (squared Mahalanobis distance within the
        99.9 % chi-square bound of 3 dof, 16.27), left out otherwise. Where the geometry
        leaves a direction weakly constrained another start slides along it, and the ICP
        covariance understates by how much."""
        z, R = _pose_of(r.matrix), self.observation_noise(r)
        if recovered:
            d = _between(self.ekf.x, z)
            i = self.config.icp
            if gate:
                e = z - self.ekf.x
                e[2] = math.remainder(e[2], 2.0 * math.pi)
                if float(e @ np.linalg.solve(self.ekf.P + R, e)) > CHI2_3DOF_999:
                    self.gated += 1
                    return False
            elif math.hypot(d[0], d[1]) > i.max_distance or abs(d[2]) > i.recover_step:
                self.ekf.reset(z, R)
                return True
        self.update(z, R, t)
        return False

    def update(self, z: np.ndarray, R: np.ndarray, t: float) -> None:
        """The pose update (and the gyro's) with observation z (x m, y m, theta rad)."""
        e = self.config.ekf
        heading = self.heading_at(t)
        if e.observation_bug:
            # The published program read the position from rotation entries of the 4x4
            # matrix, always 0 for planar motion: z = [0, 0, theta] (docs/theory.md).
            z = np.array([0.0, 0.0, z[2] if heading is None else heading])
        elif e.heading_from == "gyro" and heading is not None:
            z = np.array([z[0], z[1], heading])
        # z and R are float64 arrays made here (R symmetric with a positive floor): the
        # filter's unchecked update; the core still refuses an R it cannot invert.
        self.nis.append(
            (t, self.ekf._update_pose(np.asarray(z, dtype=np.float64), np.asarray(R, dtype=np.float64)), 3.0)
        )
        if e.gyro_variance is not None and e.heading_from == "icp+gyro" and heading is not None:
            self.nis.append((t, self.ekf.update_heading(heading, e.gyro_variance), 1.0))
            self.gyro_updates += 1
