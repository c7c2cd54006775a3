"""Wheel odometry of the differential-drive robot (thesis 2.2 and 2.3.3, SI units).

Encoder pulses become wheel speeds through eqs. 10-12, wheel speeds become the body's
linear and angular speed through eqs. 4-5. Every function takes scalars or NumPy arrays.
"""

from __future__ import annotations

import numpy as np

from ..core._validate import positive

__all__ = [
    "body_velocity",
    "odometry_from_ticks",
    "rpm_from_pulses",
    "wheel_angular_speed",
    "wheel_linear_speed",
    "wheel_speeds_for",
]

_TWO_PI = 2.0 * np.pi


def rpm_from_pulses(pulses, dt, slots: int):
    """Eq. 10: RPM = pulse frequency / pulses per turn x 60.

    pulses : pulses counted over ``dt`` seconds (signed: negative when the wheel turns back).
    slots : pulses per wheel turn (the LM393 disc's slots).
    """
    return np.asarray(pulses, dtype=np.float64) / np.asarray(dt, dtype=np.float64) / float(slots) * 60.0


def wheel_angular_speed(rpm):
    """Eq. 11: omega_wheel = RPM x 2 pi / 60 (rad/s)."""
    return np.asarray(rpm, dtype=np.float64) * _TWO_PI / 60.0


def wheel_linear_speed(omega_wheel, radius: float):
    """Eq. 12: v_wheel = omega_wheel x r (m/s), r the wheel radius in m."""
    return np.asarray(omega_wheel, dtype=np.float64) * float(radius)


def body_velocity(v_left, v_right, track: float):
    """Eqs. 4-5: v = (v_r + v_l) / 2 (m/s), omega = (v_r - v_l) / L (rad/s), L the track in m."""
    vl = np.asarray(v_left, dtype=np.float64)
    vr = np.asarray(v_right, dtype=np.float64)
    return 0.5 * (vr + vl), (vr - vl) / float(track)


def wheel_speeds_for(v, omega, radius: float, track: float):
    """Inverse of eqs. 4-5 and 12: wheel angular speeds (left, right) in rad/s that give a
    body speed ``v`` (m/s) and turn rate ``omega`` (rad/s)."""
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    half = 0.5 * float(track) * w
    return (v - half) / float(radius), (v + half) / float(radius)


def odometry_from_ticks(t, left, right, *, slots: int, radius: float, track: float):
    """Body speeds from cumulative encoder counts, through eqs. 10-12 and 4-5.

    Parameters
    ----------
    t : (N,) sample times, s, increasing.
    left, right : (N,) cumulative signed pulse counts of each wheel.
    slots : pulses per wheel turn; radius : wheel radius, m; track : L, m.

    Returns
    -------
    (t_mid, v, omega): (N-1,) midpoints of the intervals (s), linear speed (m/s) and turn
    rate (rad/s) over each interval.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or np.shape(left) != t.shape or np.shape(right) != t.shape:
        raise ValueError("t, left and right must be one-dimensional arrays of the same length")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("t must be strictly increasing")
    positive(radius, "radius", "m")
    positive(track, "track", "m")
    if int(slots) != slots or slots < 1:
        raise ValueError(f"slots must be a whole number >= 1, got {slots}")
    speeds = [
        wheel_linear_speed(
            wheel_angular_speed(rpm_from_pulses(np.diff(np.asarray(c, dtype=np.float64)), dt, slots)), radius
        )
        for c in (left, right)
    ]
    v, omega = body_velocity(speeds[0], speeds[1], track)
    return t[:-1] + 0.5 * dt, v, omega
