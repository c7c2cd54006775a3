"""lidarmap: map a static environment from a low-cost 2D LiDAR robot.

Units are SI everywhere: metres, radians, seconds. Poses are (x, y, theta).
"""
from __future__ import annotations

from .se2 import (
    compose,
    inverse,
    matrix_to_pose,
    polar_to_cartesian,
    pose_to_matrix,
    transform_points,
    wrap_angle,
)
from .icp import IcpMatcher, IcpResult, icp
from .ekf import EKF, EkfParams
from .grid import OccupancyGrid

__version__ = "0.1.0"

__all__ = [
    "EKF",
    "EkfParams",
    "IcpMatcher",
    "IcpResult",
    "OccupancyGrid",
    "compose",
    "icp",
    "inverse",
    "matrix_to_pose",
    "polar_to_cartesian",
    "pose_to_matrix",
    "transform_points",
    "wrap_angle",
]
