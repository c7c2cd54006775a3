"""lidarmap's exceptions: one family, each also the builtin it refines.

Every error lidarmap raises on purpose for bad input is a :class:`lidarmap.Error`, so one
``except lidarmap.Error`` catches them all, and each subclass also derives from the builtin
that matches the mistake, so that existing ``except ValueError`` (or ``TypeError``,
``OSError``) code keeps working::

    Error
    +-- LogFormatError(Error, ValueError)     a log or trajectory file breaks its format
    |   +-- LogLimitError                     ... or exceeds a reading limit (see lidarmap.io.ReadLimits)
    +-- ConfigError(Error, ValueError)        a configuration value (the message names its key path)
    +-- ArgumentError(Error, ValueError)      a function argument out of range or of the wrong form
    +-- ArgumentTypeError(Error, TypeError)   a function argument of the wrong type
    +-- IntegerError(ArgumentError, ArgumentTypeError)
    |                                         2.5 or True where a whole number is required
    +-- NumericalError(Error, ValueError)     inputs whose result would not be finite
    +-- MapFileError(Error, ValueError)       a map (YAML + image) that cannot be loaded
    +-- LinkError(Error, OSError)             the robot link (serial port, protocol)
        +-- RobotUnreachable(LinkError, ConnectionError)
        |                                     cannot connect, or the robot has gone
        +-- RobotBusy(LinkError, ConnectionError)
                                              another client holds the robot

The command line prints any of them as one line ``lidarmap CMD: error: ...`` and exits 2.
"""

from __future__ import annotations

from typing import Optional

__all__ = [
    "ArgumentError",
    "ArgumentTypeError",
    "ConfigError",
    "Error",
    "IntegerError",
    "LinkError",
    "LogFormatError",
    "LogLimitError",
    "MapFileError",
    "NumericalError",
    "MissingExtraError",
    "RobotBusy",
    "RobotUnreachable",
]


class Error(Exception):
    """The base of every exception lidarmap raises for bad input or a bad file."""


class LogFormatError(Error, ValueError):
    """A log or trajectory file that does not follow its format.

    ``LogFormatError(path, line, message)`` reads ``path:line: message`` (text logs, line
    1-based) or ``path: message`` when ``line`` is None (a whole-file problem, or a binary
    log whose message gives the byte offset). ``LogFormatError(message)`` keeps a message
    as it is. The attributes ``path``, ``line`` and ``message`` keep the parts.
    """

    def __init__(self, path, line: Optional[int] = None, message: Optional[str] = None):
        if message is None and line is None:  # LogFormatError("whole message")
            self.path, self.line, self.message = None, None, str(path)
            super().__init__(self.message)
            return
        if message is None:
            message = ""
        self.path = str(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # picklable (multiprocessing) with the three-argument form
        if self.path is None:
            return (type(self), (self.message,))
        return (type(self), (self.path, self.line, self.message))


class LogLimitError(LogFormatError):
    """A log exceeds a reading limit (line length, chunk size, decompressed size): a
    damaged or hostile file, or a genuine one larger than the limit, which can be raised
    (:class:`lidarmap.io.ReadLimits`, ``--max-log-bytes`` and friends on the command line)."""


class ConfigError(Error, ValueError):
    """A configuration value of the wrong type or out of range; the message names its key
    path (e.g. ``icp.recover``) and, for a file, the file."""


class ArgumentError(Error, ValueError):
    """A function argument out of range or of the wrong shape; the message names it."""


class ArgumentTypeError(Error, TypeError):
    """A function argument of the wrong type; the message names it."""


class IntegerError(ArgumentError, ArgumentTypeError):
    """A number that is not a whole one (2.5, or a bool) where a count or an index is
    required: the wrong type and the wrong value at once, so it is both a ValueError and
    a TypeError and either habit catches it."""


class NumericalError(Error, ValueError):
    """Inputs whose result would not be finite (an overflowing speed, time step or covariance)."""


class MapFileError(Error, ValueError):
    """A saved map (ROS map_server YAML and its image) that cannot be read."""


class LinkError(Error, OSError):
    """A failure of the robot link: the serial port, the frame protocol, a device that
    does not answer."""


class MissingExtraError(Error, ImportError):
    """An optional feature whose package is not installed; the message says which extra to
    install (e.g. ``pip install 'lidarmap[ros]'`` for ROS bags)."""


class RobotUnreachable(LinkError, ConnectionError):
    """The robot cannot be reached: the connection is refused or times out, or the robot
    went away and did not come back in time."""


class RobotBusy(LinkError, ConnectionError):
    """The robot serves another client: it refused this one (the message says who holds it),
    or accepted the connection and sent nothing."""
