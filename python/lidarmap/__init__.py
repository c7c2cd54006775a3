"""lidarmap: map a static environment from a low-cost 2D LiDAR robot.

Units are SI everywhere: metres, radians, seconds. Poses are (x, y, theta).

The package by layer: ``core`` (typed wrappers of the C++ core), ``mapping``, ``io``,
``link`` (the robot link), ``sim`` (the virtual robot), ``accuracy`` and ``thesis``.
The modules' earlier flat names (``lidarmap.protocol``, ``lidarmap.evaluation``, ...)
keep importing: they are aliases of the moved modules (``_MOVED``).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys

from .errors import (
    ArgumentError,
    ArgumentTypeError,
    ConfigError,
    Error,
    IntegerError,
    LinkError,
    LogFormatError,
    LogLimitError,
    MapFileError,
    NumericalError,
    RobotBusy,
    RobotUnreachable,
)
from .core.se2 import (
    compose,
    inverse,
    matrix_to_pose,
    polar_to_cartesian,
    pose_to_matrix,
    transform_points,
    voxel_downsample,
    wrap_angle,
)
from .core.icp import IcpMatcher, IcpResult, icp
from .core.ekf import EKF, EkfParams
from .core.grid import OccupancyGrid
from .core.posegraph import PoseGraph, PoseGraphResult
from .config import MapperConfig

from ._version import __version__ as __version__  # written once, in _version.py

# Earlier flat module names -> the modules' places now. ``import lidarmap.protocol`` gives
# the very module object ``lidarmap.link.wire`` (see _MovedModuleFinder).
_MOVED = {
    "se2": "core.se2",
    "icp": "core.icp",
    "ekf": "core.ekf",
    "grid": "core.grid",
    "posegraph": "core.posegraph",
    "_validate": "core._validate",
    "_poses": "core._poses",
    "mapper": "mapping.mapper",
    "loops": "mapping.loops",
    "odometry": "mapping.odometry",
    "pipeline": "mapping.pipeline",
    "log": "io.lmlog",
    "recording": "io.recording",
    "protocol": "link.wire",
    "x4": "link.x4",
    "evaluation": "accuracy.metrics",
    "obstacles": "accuracy.obstacles",
    "figures": "thesis.figures",
    "tuning": "thesis.tuning",
    "synthetic": "sim.synthetic",
    "correlative": "core.correlative",
}

# Public names whose modules are imported on first use, so that ``import lidarmap`` stays
# light (the mapper, logs and the robot link pull in io/, sim/ and link/).
_LAZY_NAMES = {
    "Mapper": "mapping.mapper",
    "Recording": "io.recording",
    "LogWriter": "io.lmlog",
    "read_log": "io.lmlog",
    "write_log": "io.lmlog",
    "X4Decoder": "link.x4",
    "X4Packet": "link.x4",
    "CommandGuard": "link.wire",
    "FrameDecoder": "link.wire",
}

# Subpackages imported on first use.
_LAZY_SUBMODULES = ("accuracy", "core", "io", "link", "mapping", "sim", "thesis")


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolve ``lidarmap.<old name>`` to the module it became, lazily and as the same object.

    The spec it returns is the alias's; loading imports the real module, hands that very
    object to the import system (which files it under the old name too) and gives it back
    its own ``__spec__``. ``python -m lidarmap.<old name>`` runs the real module as
    ``__main__`` (``get_code``).
    """

    def __init__(self, moved):
        self.moved = {f"{__name__}.{old}": f"{__name__}.{new}" for old, new in moved.items()}

    def find_spec(self, fullname, path=None, target=None):
        new = self.moved.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, origin=new)

    def create_module(self, spec):
        module = importlib.import_module(self.moved[spec.name])
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module):
        alias_spec = module.__spec__
        if alias_spec.loader is self:  # the import system set the alias's spec: restore the module's own
            module.__spec__ = alias_spec.loader_state

    def get_code(self, fullname):
        new = self.moved[fullname]
        source = f"import runpy\nrunpy.run_module({new!r}, run_name='__main__', alter_sys=True)\n"
        return compile(source, f"<{fullname}, now {new}>", "exec")


if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedModuleFinder(_MOVED))
# Aliases of modules already imported above are filed now, so that ``import lidarmap.icp``
# leaves the function ``lidarmap.icp`` in place, as before.
for _old, _new in _MOVED.items():
    if f"{__name__}.{_new}" in sys.modules:
        sys.modules.setdefault(f"{__name__}.{_old}", sys.modules[f"{__name__}.{_new}"])
del _old, _new


def __getattr__(name: str):
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(f".{_LAZY_NAMES[name]}", __name__), name)
    if name in _MOVED or name in _LAZY_SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY_NAMES) | set(_MOVED) | set(_LAZY_SUBMODULES))


__all__ = [
    "ArgumentError",
    "ArgumentTypeError",
    "CommandGuard",
    "ConfigError",
    "Error",
    "IntegerError",
    "LinkError",
    "RobotBusy",
    "RobotUnreachable",
    "LogFormatError",
    "LogLimitError",
    "MapFileError",
    "NumericalError",
    "EKF",
    "EkfParams",
    "FrameDecoder",
    "IcpMatcher",
    "IcpResult",
    "OccupancyGrid",
    "LogWriter",
    "Mapper",
    "MapperConfig",
    "PoseGraph",
    "PoseGraphResult",
    "Recording",
    "compose",
    "evaluation",
    "figures",
    "icp",
    "inverse",
    "io",
    "link",
    "loops",
    "matrix_to_pose",
    "obstacles",
    "polar_to_cartesian",
    "pose_to_matrix",
    "read_log",
    "sim",
    "transform_points",
    "tuning",
    "voxel_downsample",
    "wrap_angle",
    "write_log",
    "X4Decoder",
    "X4Packet",
    "protocol",
    "x4",
]
