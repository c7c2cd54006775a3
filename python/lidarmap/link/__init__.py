"""The live robot link: the TCP client, the virtual robot's server, teleoperation and the X4
on a serial port (``firmware/PROTOCOL.md``).

>>> from lidarmap.link import RobotLink, SimRobotServer
>>> from lidarmap.sim import load_scenario
>>> with SimRobotServer(load_scenario("thesis-a").simulator(seed=0)) as server, \\
...         RobotLink("127.0.0.1", server.port) as link:
...     link.command(1)
...     chunk = link.poll(0.5)       # a lidarmap.Recording
"""

from __future__ import annotations

from .client import LinkClosed, RobotLink, parse_address
from .server import SimRobotServer
from .text import TextLineParser, bearing_to_x4, x4_to_bearing

__all__ = [
    "LinkClosed",
    "RobotLink",
    "SimRobotServer",
    "TextLineParser",
    "bearing_to_x4",
    "parse_address",
    "x4_to_bearing",
]
