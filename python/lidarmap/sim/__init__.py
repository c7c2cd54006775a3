"""The virtual robot: the thesis's robot, sensors and test bed in simulation.

>>> from lidarmap.sim import load_scenario
>>> run = load_scenario("thesis-b").run(seed=0)
>>> sorted(run.streams())
['commands', 'encoders', 'gyro', 'lidar', 'received', 'truth']

Worlds and scenarios are YAML files (``worlds/`` and ``scenarios/`` beside this module);
:func:`load_world` and :func:`load_scenario` take a shipped name or a path.
"""

from __future__ import annotations

from .plans import CommandPlan, PlanStep, WaypointPlan
from .robot import RobotParams
from .scenario import Scenario, list_scenarios, load_scenario
from .sensors import EncoderParams, GyroParams, LidarParams, Lm393Encoders, Mpu6050Gyro, X4Lidar
from .simulator import SimParams, Simulator
from .world import Obstacle, Rectangle, World, list_worlds, load_world

__all__ = [
    "CommandPlan",
    "EncoderParams",
    "GyroParams",
    "LidarParams",
    "Lm393Encoders",
    "Mpu6050Gyro",
    "Obstacle",
    "PlanStep",
    "Rectangle",
    "RobotParams",
    "Scenario",
    "SimParams",
    "Simulator",
    "WaypointPlan",
    "World",
    "X4Lidar",
    "list_scenarios",
    "list_worlds",
    "load_scenario",
    "load_world",
]
