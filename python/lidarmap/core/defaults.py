"""The numbers that several layers share, each written once (SI units; docs/theory.md).

``THESIS_EKF``
    The thesis's filter as published (docs/theory.md, EKF values), mm converted to m:
    P0 = diag(0.01 mm^2, 0.01 mm^2, 0.01 rad^2), Q = diag(1 mm^2, 1 mm^2, 0.001 rad^2) per
    second of motion (the thesis stepped its filter once a second), R = diag(400 mm^2,
    400 mm^2, 0.001 rad^2). Its scenario B uses these; ``THESIS_Q_BALANCED`` is scenario A's
    Q, the position process noise raised to the observation's.
``DEFAULT_EKF``
    The filter of lidarmap's default preset, and of :class:`lidarmap.EKF` when no
    covariance is given.
``DEFAULT_ODOMETRY_NOISE``
    The default preset's wheel-odometry noise (``EkfConfig.odometry_noise``), variance rates
    that follow from the virtual robot's error model (docs/odometry_errors.md): 4e-4 m^2 per
    m along the path (2 cm after 1 m: wheel radii within +-0.5 % and a few % slip), 5e-3
    rad^2 per m of heading (0.07 rad after 1 m: wheels differing by 1 % on a 135 mm track)
    and 0.035 rad^2 per rad turned (0.47 rad, 7.5 %, after a turn in place: the effective
    track's 5-10 %).
``THESIS_GRID`` / ``DEFAULT_GRID``
    The occupancy grid of the thesis (a 4 m square of 40 mm cells, p_occ / p_free =
    0.6 / 0.4, fixed size, Algorithm 1's ray model) and of the default preset (20 mm cells,
    0.7 / 0.45, growable, Algorithm 1's ray model: the obstacle band and hits winning are
    settings, off by default, see GridConfig).

Each is a mapping of diagonals (tuples), so that no caller can change it in place.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = [
    "DEFAULT_EKF",
    "DEFAULT_GRID",
    "DEFAULT_ODOMETRY_NOISE",
    "MM2",
    "THESIS_EKF",
    "THESIS_GRID",
    "THESIS_Q_BALANCED",
]

MM2 = 1e-6  #: m^2 per mm^2

THESIS_EKF = MappingProxyType(
    {
        "P0": (0.01 * MM2, 0.01 * MM2, 0.01),
        "Q": (1.0 * MM2, 1.0 * MM2, 0.001),
        "R": (400.0 * MM2, 400.0 * MM2, 0.001),
    }
)
THESIS_Q_BALANCED = (400.0 * MM2, 400.0 * MM2, 0.001)

DEFAULT_EKF = MappingProxyType(
    {
        "P0": (1e-6, 1e-6, 1e-6),
        "Q": (2.5e-3, 2.5e-3, 2e-3),
        "R": (1e-4, 1e-4, 1e-4),
    }
)

DEFAULT_ODOMETRY_NOISE = (4e-4, 5e-3, 0.035)

THESIS_GRID = MappingProxyType(
    {
        "size": 4.0,
        "resolution": 0.04,
        "p_occ": 0.6,
        "p_free": 0.4,
        "clamp": 10.0,
        "growable": False,
        "max_size": None,
        "band": 0.0,
        "band_per_m": 0.0,
        "hits_win": False,
    }
)
DEFAULT_GRID = MappingProxyType(
    {
        "size": 4.0,
        "resolution": 0.02,
        "p_occ": 0.7,
        "p_free": 0.45,
        "clamp": 10.0,
        "growable": True,
        "max_size": None,
        # Algorithm 1's ray model: a band moves the boards' faces by its cells (BANDED_GRID).
        "band": 0.0,
        "band_per_m": 0.0,
        "hits_win": False,
    }
)

#: The banded ray model, a setting of the grid (off in both presets): the obstacle band
#: alpha(z) = band + band_per_m * z is two cells (the sensor's cell and the hit's: where a ray
#: starts and ends is known to a cell each) plus one standard deviation of the X4's range
#: noise beyond 1 m (3.5 % of the range), and hits win within a scan.
BANDED_GRID = MappingProxyType({"band": 0.04, "band_per_m": 0.035, "hits_win": True})
