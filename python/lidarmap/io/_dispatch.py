"""``read_log``: one entry point for every log format, chosen by name or detected from content."""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ._log import LaserLog
from ._stream import ReadLimits, current_limits, read_limits
from ._text import LogFormatError, read_lines
from .breezyslam import read_breezyslam
from .carmen import read_carmen
from .x4 import read_x4

__all__ = ["FORMATS", "LogFormat", "detect_format", "read_log"]


@dataclass(frozen=True)
class LogFormat:
    """A log format: its name, what it is, the usual file names and its reader."""

    name: str
    description: str
    suffixes: tuple[str, ...]
    reader: Callable[..., LaserLog]


def _read_lidarmap(path, **options) -> LaserLog:
    # lidarmap's own logs hold time-stamped sample streams, not scans: they read into a
    # Recording (lidarmap.log.read_log), and lidarmap.pipeline.replay takes either.
    raise LogFormatError(
        path,
        None,
        "a lidarmap log holds sample streams, not scans: read it with lidarmap.io.lmlog.read_log, "
        "or map it with lidarmap.pipeline.replay / `lidarmap replay`",
    )


FORMATS: dict[str, LogFormat] = {
    "carmen": LogFormat(
        "carmen",
        "CARMEN log: FLASER / ROBOTLASER1 scans and ODOM odometry (Freiburg, Radish)",
        (".clf", ".log"),
        read_carmen,
    ),
    "breezyslam": LogFormat(
        "breezyslam", "BreezySLAM/CoreSLAM .dat: URG-04LX scans (mm) with wheel ticks", (".dat",), read_breezyslam
    ),
    "x4": LogFormat("x4", "YDLIDAR X4 dataset: comma-separated pose change and 360-degree ranges", (".dat",), read_x4),
    "lidarmap": LogFormat(
        "lidarmap",
        "lidarmap's own log (lidarmap.log): sample streams, read by lidarmap.log",
        (".lmlog", ".lmlog.gz"),
        _read_lidarmap,
    ),
}

_CARMEN_MESSAGE = re.compile(r"^[A-Z][A-Z0-9_]*$")


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _sniff(path) -> str | None:
    """lidarmap's own log by its magic, else the format of the first line that is neither
    blank nor a comment, or None."""
    from .lmlog import is_lmlog

    if os.path.isfile(path) and is_lmlog(path):  # missing files, FIFOs, folders: read_lines says what
        return "lidarmap"
    for _, text in read_lines(path):
        line = text.strip()
        if not line or line.startswith("#"):
            continue
        toks = line.split()
        if _CARMEN_MESSAGE.match(toks[0]):
            return "carmen"
        if "," in line:
            return "x4"
        if len(toks) > 24 and toks[0].isdigit() and all(_is_number(t) for t in toks):
            return "breezyslam"
        return None
    return None


def detect_format(path) -> str:
    """The name (a key of FORMATS) of the format of a log file, found from its content.

    Raises LogFormatError when the file is empty or matches no format.
    """
    name = _sniff(path)
    if name is None:
        raise LogFormatError(
            path,
            None,
            "could not detect the log format (empty, or none of "
            f"{', '.join(FORMATS)}); name the format "
            "(--format on the command line, format= in Python)",
        )
    return name


def read_log(path, format: str | None = None, *, limits: ReadLimits | None = None, **options) -> LaserLog:
    """Read any supported log into a LaserLog (m, rad, s).

    Parameters
    ----------
    path : the log file, gzip-compressed or not.
    format : a key of ``lidarmap.io.FORMATS`` ("carmen", "breezyslam", "x4", "lidarmap"), or
        None to detect it from the file's content (CARMEN message lines, comma-separated
        X4 lines, whitespace-separated integer BreezySLAM lines).
    limits : reading limits (:class:`~lidarmap.io.ReadLimits`) for this file; default: the
        limits in force (:func:`~lidarmap.io.read_limits`).
    options : passed to the format's reader (e.g. ``beam_angles="spread"`` for CARMEN).
    """
    if limits is not None:
        with read_limits(**dataclasses.asdict(current_limits(limits))):
            return read_log(path, format, **options)
    path = Path(os.fspath(path))
    if format is None:
        format = detect_format(path)
    if format not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)} or None, got {format!r}")
    return FORMATS[format].reader(path, **options)
