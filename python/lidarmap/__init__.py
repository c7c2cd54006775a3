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
from .recording import Recording
from .log import LogWriter, read_log, write_log
from . import sim

__version__ = "0.1.0"

__all__ = [
    "EKF",
    "EkfParams",
    "IcpMatcher",
    "IcpResult",
    "LogWriter",
    "Recording",
    "compose",
    "icp",
    "inverse",
    "matrix_to_pose",
    "polar_to_cartesian",
    "pose_to_matrix",
    "read_log",
    "sim",
    "transform_points",
    "wrap_angle",
    "write_log",
]
