"""Readers of recorded laser logs into one in-memory structure, SI units throughout.

>>> from lidarmap.io import read_log
>>> log = read_log("mit-csail.clf.gz")          # format detected from the content
>>> len(log), log.ranges[0].size                # 1988 scans of 361 beams
>>> for scan in log:                            # scan.time s, scan.ranges m, scan.angles rad
...     pts = scan.points(max_range=30.0)       # (K, 2) returns in the sensor frame, m

Formats (``FORMATS``): CARMEN ``.clf``/``.log`` (read_carmen), BreezySLAM ``.dat``
(read_breezyslam), the YDLIDAR X4 dataset (read_x4), and a reserved place for lidarmap's
own log. No-return beams are stored as range 0.0 (``NO_RETURN``) by every reader.

Files are streamed within reading limits (``ReadLimits``: line length, lidarmap chunk size,
total decompressed size); ``with read_limits(max_total_bytes=...):`` raises them for a
genuine larger file. Only regular files are read (a directory or FIFO raises OSError).
"""

from __future__ import annotations

from ._dispatch import FORMATS, LogFormat, detect_format, read_log
from ._log import NO_RETURN, LaserLog, LaserScan, SensorInfo
from ._stream import ReadLimits, read_limits
from ._text import LogFormatError
from ..errors import LogLimitError
from .breezyslam import read_breezyslam, wheel_odometry
from .carmen import flaser_angles, read_carmen
from .x4 import read_x4

__all__ = [
    "FORMATS",
    "NO_RETURN",
    "LaserLog",
    "LaserScan",
    "LogFormat",
    "LogFormatError",
    "LogLimitError",
    "ReadLimits",
    "SensorInfo",
    "detect_format",
    "flaser_angles",
    "read_breezyslam",
    "read_carmen",
    "read_limits",
    "read_log",
    "read_x4",
    "wheel_odometry",
]
