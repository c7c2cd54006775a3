"""Online calibration of the wheel odometry's systematic error from the scan matching.

Cheap robots' odometry errs systematically: wheels of slightly different radii turn a
straight drive into a curve (a heading drift per metre), an effective track that differs
from the drawing scales every turn, worn or soft tyres scale the distance. Such errors are
not noise: a filter that treats them as noise lets a part of them into the corrected
trajectory wherever the scan matching is weak, a little on every such scan, and they add up
(the Intel log's odometry turns about 5 degrees per metre driven straight).

:class:`OdometryCalibration` estimates three parameters of the increment from one scan to
the next, as the calibration of Roy and Thrun (1999) and Censi et al. (2013) does from the
scan matcher's increments, but online:

- ``rotation_scale`` (1 + c): the true turn is (1 + c) times the odometry's;
- ``drift`` (b, rad per m): plus b times the distance driven;
- ``distance_scale`` (1 + e): the true distance is (1 + e) times the odometry's.

Each segment of the track between two trusted alignments, with only trusted alignments
between them, at least :data:`SEGMENT` (1 m or 0.5 rad) long, gives an observation: the
increment the scan matcher measured over it against the one the odometry reported. Over a
segment of several scans the systematic error adds up while the random error of a step does
not. A Kalman filter over the three
parameters, with a prior of zero error and a slow random walk per metre driven (so that a
change of floor or load is followed), weighs each by the alignment's and the filter's
covariance and by the odometry's random error per step, itself measured as the running mean
of the squared innovations (covariance matching, Mehra 1972): odometry that errs a lot at
random teaches the calibration slowly, a consistent error quickly. Observations beyond the 99.9 % bound :data:`GATE` are left out (a
slip, a bump, an alignment gone wrong). :meth:`correct` applies the estimate to the next
odometry increments; the mapper's "predicted" trajectory stays the raw dead reckoning.

Which parameters are estimated is a choice (``estimate``); the mapper estimates the drift
alone. A 2D scan measures a heading change wherever it sees a straight wall, so the drift is
observable nearly everywhere; the distance is not, along a corridor or across a hall, and the
turn scale is confounded with any latency between the odometry and the scans (the MIT CSAIL
log's odometry lags its scans by about one scan: a turn scale learnt from it came out 5-8 %,
where the loop-closed trajectory says 3.6 %, and made the corrected trajectory worse). For
the turn scale, segments start and end only at scans where the robot was not turning
(:data:`STEADY_TURN`).
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from ..core.se2 import _between, _compose

__all__ = ["OdometryCalibration", "GATE", "PARAMETERS", "SEGMENT"]

#: The parameters the calibration can estimate, in the order of its state (c, b, e).
PARAMETERS = ("turn_scale", "drift", "distance_scale")

#: The least (distance m, turn rad) of a segment that is observed.
SEGMENT = (1.0, 0.5)
#: A segment ends only at a scan whose step turned less than this (rad): a latency between the
#: odometry and the scans then costs little at either end (in a turn it would shorten or
#: lengthen the turn the odometry reports, and a segment cut short mid-turn would teach a
#: turn scale that is not there).
STEADY_TURN = 0.02

#: Observations whose squared whitened innovation (2 dof) exceeds this, the chi-square
#: distribution's 99.9 % quantile, are left out.
GATE = 13.82
# Prior standard deviations of (c, b rad/m, e): errors of up to about 10 % in the turn and
# the distance and 0.1 rad/m of drift are plausible on a cheap robot.
_PRIOR_SIGMA = (0.1, 0.1, 0.1)
# Random walk of (c, b, e) per metre driven (standard deviations per sqrt(m)): the estimate
# follows a change over the last 50-100 m driven, and averages the noise over as many.
_WALK_SIGMA = (3e-4, 3e-4, 3e-4)
# The odometry's random error per segment (rad, m) before any is measured, and its floor.
_NOISE_START = (math.radians(2.0), 0.02)
_NOISE_FLOOR = (math.radians(0.1), 0.002)
# Weight of each new squared innovation in the running estimate of the random error.
_NOISE_WEIGHT = 0.05


class OdometryCalibration:
    """The odometry's systematic error, estimated online (see the module docstring)."""

    def __init__(self, estimate: Tuple[str, ...] = ("drift",)):
        unknown = set(estimate) - set(PARAMETERS)
        if unknown:
            raise ValueError(f"estimate must name some of {PARAMETERS}, got {sorted(unknown)}")
        self.estimate = tuple(estimate)
        on = np.array([name in self.estimate for name in PARAMETERS], dtype=np.float64)
        self.p = np.zeros(3)  # (c, b, e)
        self.P = np.diag(np.square(_PRIOR_SIGMA) * on)
        self._walk = np.square(_WALK_SIGMA) * on
        # Turn scales are learnt from segments that start and end while not turning.
        self.steady_ends = "turn_scale" in self.estimate
        self.noise = np.square(_NOISE_START)  # the odometry's random error per step (rad^2, m^2)
        self.updates = 0
        self.gated = 0
        self._anchor = None  # (pose, P) of the segment's start, or None
        self._odometry = np.zeros(3)  # raw odometry since the anchor, in its frame
        self._path = np.zeros(2)  # (signed distance m, turn rad) driven since the anchor
        self._step_turn = 0.0  # turn since the last scan (rad)

    def add_odometry(self, delta) -> None:
        """A raw odometry increment (dx m, dy m, dtheta rad, robot frame) into the segment."""
        self._step_turn += float(delta[2])
        if self._anchor is not None:
            self._odometry = _compose(self._odometry, delta)
            self._path += (float(delta[0]), float(delta[2]))

    def end_scan(self, z, R, pose, P) -> None:
        """After a scan: ``z`` the pose (x m, y m, theta rad, map frame) of its trusted
        alignment from the prediction, with covariance ``R``, or None (no alignment, an
        untrusted one, or one from another start: the segment is broken); ``pose`` and ``P``
        the filter's state after the scan. Observes the segment when it is long enough and
        starts the next one here."""
        steady, self._step_turn = abs(self._step_turn) < STEADY_TURN, 0.0
        if z is None:
            self._anchor = None
            return
        long_enough = abs(self._path[0]) >= SEGMENT[0] or abs(self._path[1]) >= SEGMENT[1]
        if self._anchor is not None and long_enough and (steady or not self.steady_ends):
            a_pose, a_P = self._anchor
            m = _between(a_pose, z)
            # The distance's variance: the mean of the two positions' variances per axis.
            var = (float(0.5 * np.trace(R[:2, :2] + a_P[:2, :2])), float(R[2, 2] + a_P[2, 2]))
            chord = math.copysign(math.hypot(self._odometry[0], self._odometry[1]), self._path[0])
            measured = math.copysign(math.hypot(m[0], m[1]), m[0] if abs(m[0]) > 1e-9 else self._path[0])
            self.observe((chord, float(self._path[1])), (measured, float(m[2])), var, path=float(self._path[0]))
            self._anchor = None
        if self._anchor is None and (steady or not self.steady_ends):
            self._anchor = (np.array(pose, dtype=np.float64), np.array(P, dtype=np.float64))
            self._odometry = np.zeros(3)
            self._path = np.zeros(2)

    @property
    def rotation_scale(self) -> float:
        """1 + c: the true turn per odometry turn."""
        return 1.0 + float(self.p[0])

    @property
    def drift(self) -> float:
        """b: heading drift, rad per m driven."""
        return float(self.p[1])

    @property
    def distance_scale(self) -> float:
        """1 + e: the true distance per odometry distance."""
        return 1.0 + float(self.p[2])

    def correct(self, distance: float, turn: float) -> Tuple[float, float]:
        """The calibrated (distance m, turn rad) of an odometry increment (forward distance,
        signed, and turn). Rates (m/s, rad/s) are corrected the same way."""
        c, b, e = self.p
        return (1.0 + e) * distance, (1.0 + c) * turn + b * distance

    def observe(
        self,
        odometry: Tuple[float, float],
        measured: Tuple[float, float],
        variance: Tuple[float, float],
        path: Optional[float] = None,
    ) -> bool:
        """One observation: the raw odometry's (distance m, signed: negative backwards; turn
        rad) over a segment, the scan matcher's over the same segment, and the latter's
        variances (m^2, rad^2); ``path`` the signed distance driven along the segment (m;
        default: the odometry's distance), which the drift multiplies. Returns whether it
        was used."""
        d, th = float(odometry[0]), float(odometry[1])
        md, mth = float(measured[0]), float(measured[1])
        s = d if path is None else float(path)
        if not all(math.isfinite(v) for v in (d, th, md, mth, s, *variance)):
            return False
        # Random walk with the distance driven.
        self.P = self.P + np.diag(self._walk) * abs(s)
        H = np.array([[th, s, 0.0], [0.0, 0.0, d]])
        y = np.array([math.remainder(mth - th, 2.0 * math.pi), md - d]) - H @ self.p
        R = np.diag([variance[1], variance[0]]) + np.diag(self.noise)
        S = H @ self.P @ H.T + R
        outlier = float(y @ np.linalg.solve(S, y)) > GATE
        # The random error is measured too: the running mean of the squared innovations
        # beyond what the alignments' variances explain, each clipped at the gate so that an
        # outlier counts as a large error but not as an arbitrary one.
        excess = np.minimum(y**2, GATE * np.diag(S)) - np.array([variance[1], variance[0]])
        floor = np.square(_NOISE_FLOOR)
        self.noise = np.maximum((1.0 - _NOISE_WEIGHT) * self.noise + _NOISE_WEIGHT * excess, floor)
        if outlier:
            self.gated += 1
            return False
        K = np.linalg.solve(S, H @ self.P).T
        self.p = self.p + K @ y
        IKH = np.eye(3) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self.P = 0.5 * (self.P + self.P.T)
        self.updates += 1
        return True

    def state(self) -> dict:
        """The estimate as plain numbers (for a saved session); :meth:`restore` takes it back."""
        return {
            "estimate": list(self.estimate),
            "p": self.p.tolist(),
            "P": self.P.tolist(),
            "noise": self.noise.tolist(),
            "updates": self.updates,
            "gated": self.gated,
        }

    def restore(self, state: dict) -> None:
        """Continue from :meth:`state`'s numbers (the segment in progress starts anew)."""
        p, P, noise = (np.asarray(state[k], dtype=np.float64) for k in ("p", "P", "noise"))
        if (
            p.shape != (3,)
            or P.shape != (3, 3)
            or noise.shape != (2,)
            or not (np.isfinite(p).all() and np.isfinite(P).all() and np.isfinite(noise).all())
        ):
            raise ValueError("calibration state must hold p (3,), P (3, 3) and noise (2,), all finite")
        self.p, self.P, self.noise = p, P, noise
        self.updates, self.gated = int(state.get("updates", 0)), int(state.get("gated", 0))

    def summary(self) -> str:
        """One line: the estimated parameters, their standard deviations and how many
        segments taught them."""
        sd = np.sqrt(np.diag(self.P))
        parts = {
            "turn_scale": f"turns x{self.rotation_scale:.3f} (+-{sd[0]:.3f})",
            "drift": f"drift {self.drift:+.4f} rad/m (+-{sd[1]:.4f})",
            "distance_scale": f"distances x{self.distance_scale:.3f} (+-{sd[2]:.3f})",
        }
        told = ", ".join(parts[name] for name in PARAMETERS if name in self.estimate)
        return f"{told}; {self.updates} segments, {self.gated} left out"

    def __repr__(self) -> str:
        return (
            f"OdometryCalibration(rotation_scale={self.rotation_scale:.4f}, drift={self.drift:.4f} rad/m, "
            f"distance_scale={self.distance_scale:.4f}, updates={self.updates})"
        )
