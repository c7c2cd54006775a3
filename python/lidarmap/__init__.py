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
from .x4 import X4Decoder, X4Packet
from .protocol import CommandGuard, FrameDecoder
from . import protocol, x4

__version__ = "0.1.0"

__all__ = [
    "CommandGuard",
    "EKF",
    "EkfParams",
    "FrameDecoder",
    "IcpMatcher",
    "IcpResult",
    "compose",
    "icp",
    "inverse",
    "matrix_to_pose",
    "polar_to_cartesian",
    "pose_to_matrix",
    "transform_points",
    "wrap_angle",
    "X4Decoder",
    "X4Packet",
    "protocol",
    "x4",
]
