"""Extended Kalman Filter over the planar pose (thesis 3.2.2 and 5.3, Algorithm 2).

State ``x = [x, y, theta]`` (m, m, rad; theta kept in (-pi, pi]); control ``u = [v, omega]``
(m/s, rad/s) through the discrete unicycle of eq. 6, Jacobian F of eq. 29.1.

``Q`` is the process-noise covariance *per second of motion*: ``P' = F P F^T + Q dt``.
With ``dt = 1 s`` that is exactly the thesis's per-step Q; at other input rates the
uncertainty grows at the same pace. Updates use the Joseph form and a linear solve;
angle innovations are wrapped, so a gyro yaw in [0, 2 pi) is handled correctly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import ArgumentError
from ._validate import as_covariance, as_pose, as_vector, real
from .defaults import DEFAULT_EKF, THESIS_EKF

__all__ = ["EKF", "EkfParams", "motion_model", "motion_jacobian"]


def motion_model(x, v: float, omega: float, dt: float) -> np.ndarray:
    """f(x, u, dt) of eq. 6: x + v dt cos(theta), y + v dt sin(theta), theta + omega dt."""
    return np.asarray(
        _core.unicycle_motion(as_pose(x, "x"), real(v, "v", "m/s"), real(omega, "omega", "rad/s"), real(dt, "dt", "s"))
    )


def motion_jacobian(x, v: float, omega: float, dt: float) -> np.ndarray:
    """F = df/dx of eq. 29.1: [[1, 0, -v sin(theta) dt], [0, 1, v cos(theta) dt], [0, 0, 1]]."""
    return np.asarray(
        _core.unicycle_jacobian(
            as_pose(x, "x"), real(v, "v", "m/s"), real(omega, "omega", "rad/s"), real(dt, "dt", "s")
        )
    )


@dataclass
class EkfParams:
    """Initial state and noise of the filter, SI units.

    P0 : (3,) diagonal or (3, 3): m^2, m^2, rad^2.
    Q  : process noise per second of motion: m^2/s, m^2/s, rad^2/s.
    R  : pose-observation noise: m^2, m^2, rad^2.
    """

    x0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    P0: np.ndarray = field(default_factory=lambda: np.diag(DEFAULT_EKF["P0"]))
    Q: np.ndarray = field(default_factory=lambda: np.diag(DEFAULT_EKF["Q"]))
    R: np.ndarray = field(default_factory=lambda: np.diag(DEFAULT_EKF["R"]))

    @classmethod
    def thesis(cls) -> "EkfParams":
        """The values used on the thesis's robot (docs/theory.md, :data:`THESIS_EKF`)."""
        return cls(x0=np.zeros(3), **{k: np.diag(v) for k, v in THESIS_EKF.items()})


class EKF:
    """Pose EKF. See the module docstring for the model.

    Parameters
    ----------
    x0 : initial pose (x m, y m, theta rad).
    P0, Q, R : covariances as a (3,) diagonal or a (3, 3) matrix; see :class:`EkfParams`.

    A step whose result would not be finite (a huge speed, increment, time step or
    covariance) raises :class:`lidarmap.NumericalError` and leaves the filter unchanged.
    The filter serialises its calls, so it may be shared between threads.
    """

    def __init__(self, x0=(0.0, 0.0, 0.0), P0=None, Q=None, R=None):
        d = EkfParams()
        self._f = _core.Ekf(
            as_pose(x0, "x0"),
            as_covariance(d.P0 if P0 is None else P0, "P0"),
            as_covariance(d.Q if Q is None else Q, "Q", semidefinite=True),
            as_covariance(d.R if R is None else R, "R"),
        )

    @classmethod
    def from_params(cls, params: EkfParams) -> "EKF":
        return cls(params.x0, params.P0, params.Q, params.R)

    @classmethod
    def thesis(cls) -> "EKF":
        """A filter with the thesis's values (:meth:`EkfParams.thesis`)."""
        return cls.from_params(EkfParams.thesis())

    # -- steps -------------------------------------------------------------------------
    def predict(self, v: float, omega: float, dt: float) -> None:
        """Propagate with linear speed v (m/s) and turn rate omega (rad/s) over dt s (eq. 6, 20)."""
        self._f.predict(real(v, "v", "m/s"), real(omega, "omega", "rad/s"), real(dt, "dt", "s", minimum=0.0))

    def predict_odometry(self, delta, dt: float) -> None:
        """Propagate with an odometry increment (dx m, dy m, dtheta rad) in the robot frame
        that took dt s: x' = x (+) delta, P' = F P F^T + Q dt."""
        self._f.predict_delta(as_pose(delta, "delta"), real(dt, "dt", "s", minimum=0.0))

    def update(self, z, R=None, *, H=None, angle_rows=None) -> float:
        """Correct with an observation; returns its NIS.

        With ``H=None``: a full pose z = (x m, y m, theta rad), H = I3 (eqs. 23-26, 30),
        covariance ``R`` (default: the filter's R); the theta innovation is wrapped.
        With ``H`` of shape (m, 3): a linear observation z = H x + noise of length m, R of
        shape (m, m) or its diagonal (required), rows listed in ``angle_rows`` wrapped.
        """
        if H is None:
            zz = as_pose(z, "z")
            return self._update_pose(zz, self._f.R if R is None else as_covariance(R, "R"))
        HH = np.asarray(H, dtype=np.float64)
        if HH.ndim != 2 or HH.shape[1] != 3:
            raise ArgumentError(f"H must have shape (m, 3), got {HH.shape}")
        m = HH.shape[0]
        zz = as_vector(np.atleast_1d(z), "z", finite=True)
        if zz.shape != (m,):
            raise ArgumentError(f"z must have length {m} to match H, got {zz.shape[0]}")
        if R is None:
            raise ArgumentError("R is required with a custom H")
        RR = as_covariance(R, "R", m)
        rows = [False] * m
        for i in angle_rows or ():
            if not 0 <= int(i) < m:
                raise ArgumentError(f"angle_rows entries must be in [0, {m}), got {i}")
            rows[int(i)] = True
        return float(self._f.update_linear(zz, HH, RR, rows))

    def _update_pose(self, z: np.ndarray, R: np.ndarray) -> float:
        """:meth:`update` for callers whose z (3,) and R (3, 3) are already float64 arrays
        (the mapper, once per revolution); the core still refuses a bad R."""
        return self._f.update_pose(z, R)

    def update_heading(self, theta: float, variance: float) -> float:
        """Correct with a heading (rad, any wrap, e.g. the gyro's [0, 2 pi)) of variance rad^2; returns NIS."""
        return float(self._f.update_heading(real(theta, "theta", "rad"), real(variance, "variance", "rad^2")))

    # -- state -------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """State (x m, y m, theta rad), a copy."""
        return np.array(self._f.x)

    @property
    def P(self) -> np.ndarray:
        """State covariance (3, 3), a copy."""
        return np.array(self._f.P)

    @property
    def Q(self) -> np.ndarray:
        return np.array(self._f.Q)

    @Q.setter
    def Q(self, value) -> None:
        self._f.Q = as_covariance(value, "Q", semidefinite=True)

    @property
    def R(self) -> np.ndarray:
        return np.array(self._f.R)

    @R.setter
    def R(self, value) -> None:
        self._f.R = as_covariance(value, "R")

    @property
    def nis(self) -> float:
        """Normalised innovation squared y^T S^-1 y of the last update (0 before any)."""
        return float(self._f.nis)

    @property
    def innovation(self) -> np.ndarray:
        """Innovation y of the last update."""
        return np.array(self._f.innovation)

    @property
    def innovation_covariance(self) -> np.ndarray:
        """Innovation covariance S of the last update."""
        return np.array(self._f.innovation_covariance)

    def reset(self, x, P) -> None:
        """Set the state and its covariance."""
        self._f.set_state(as_pose(x, "x"), as_covariance(P, "P"))

    def _reset(self, x: np.ndarray, P: np.ndarray) -> None:
        """:meth:`reset` for callers whose x (3,) and P (3, 3) are float64 arrays known to be
        a finite pose and a symmetric positive definite covariance (the localiser's
        prediction, once per revolution): unchecked."""
        self._f.set_state(x, P)

    def __repr__(self) -> str:
        x = self.x
        return f"EKF(x=({x[0]:.4f} m, {x[1]:.4f} m, {x[2]:.4f} rad))"
