"""Revolution assembly and de-skew: the LiDAR's sample stream becomes scans.

:class:`RevolutionAssembler` splits a stream of samples (any chunking, in time order) where
the bearing wraps -- either way: the X4 turns clockwise, the virtual robot's sensor by
default counter-clockwise -- and hands out every complete revolution, each sample keeping
its time. :func:`deskew` moves each point of a revolution into the sensor frame at the
revolution's end with a constant velocity (the motion during the revolution).
"""

from __future__ import annotations

import math
from typing import List, Optional

import numpy as np

from .. import _core
from ..io.recording import LidarSamples

__all__ = ["RevolutionAssembler", "deskew"]


class RevolutionAssembler:
    """Cut a sample stream into revolutions where the bearing wraps."""

    def __init__(self) -> None:
        self._pending: List[LidarSamples] = []
        self._last_angle: Optional[float] = None

    def take(self, lidar: LidarSamples) -> List[LidarSamples]:
        """The revolutions completed by this chunk of samples (the last one stays pending
        until the next revolution starts or :meth:`finish`)."""
        if len(lidar) == 0:
            return []
        angles = np.mod(lidar.angle, 2.0 * np.pi)
        starts = list(_core.revolution_starts(np.ascontiguousarray(angles), math.pi).astype(np.intp))
        if self._last_angle is not None and abs(self._last_angle - angles[0]) > math.pi:
            starts.insert(0, 0)
        self._last_angle = float(angles[-1])
        done: List[LidarSamples] = []
        prev = 0
        for s in starts:
            if s > prev:
                self._pending.append(_slice(lidar, prev, s))
            if self._pending:
                done.append(LidarSamples.concatenate(self._pending))
                self._pending = []
            prev = s
        if prev < len(lidar):
            self._pending.append(_slice(lidar, prev, len(lidar)))
        return done

    def finish(self) -> Optional[LidarSamples]:
        """The pending (last) revolution, or None."""
        if not self._pending:
            return None
        rev = LidarSamples.concatenate(self._pending)
        self._pending = []
        return rev


def deskew(pts: np.ndarray, times: np.ndarray, t_end: float, v: float, w: float) -> np.ndarray:
    """Move each point (N, 2, m) taken at ``times`` (N, s) into the sensor frame at
    ``t_end`` (s), the sensor moving at a constant speed ``v`` (m/s) and turn rate ``w``
    (rad/s) meanwhile."""
    if len(pts) == 0 or (abs(v) < 1e-9 and abs(w) < 1e-9):
        return pts
    dt = times - t_end  # <= 0: how long before the end each sample was taken
    th = w * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        sx = np.where(np.abs(w) > 1e-9, np.sin(th) / w, dt) * v
        sy = np.where(np.abs(w) > 1e-9, (1.0 - np.cos(th)) / w, 0.0) * v
    c, s = np.cos(th), np.sin(th)
    out = np.empty_like(pts)
    out[:, 0] = c * pts[:, 0] - s * pts[:, 1] + sx
    out[:, 1] = s * pts[:, 0] + c * pts[:, 1] + sy
    return out


def _slice(s: LidarSamples, a: int, b: int) -> LidarSamples:
    return LidarSamples(t=s.t[a:b], angle=s.angle[a:b], range=s.range[a:b], quality=s.quality[a:b])
