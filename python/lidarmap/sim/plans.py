"""Motion plans: how a scenario drives the virtual robot.

A plan's ``execute(sim)`` is a generator that gives the simulator commands and advances
it, yielding each piece of the recording as it is made -- exactly what a person at the
keyboard or a live server does. Two kinds:

- :class:`CommandPlan` -- a timed list of commands, open loop (the thesis's scenarios)::

      plan:
        type: commands
        steps:
          - {duration: 2.0, command: 0}            # s; thesis command 0-4
          - {duration: 2.3, command: 1}
          - {duration: 1.0, velocity: [0.2, 0.5]}  # v m/s, omega rad/s

- :class:`WaypointPlan` -- a path the robot follows with a pure-pursuit driver that sees
  the true pose (as a person steering by sight), sending (v, omega) commands at
  ``control_rate``; for the larger worlds::

      plan:
        type: waypoints
        points: [[6.0, 3.9], [16.1, 3.9], [16.1, 11.1]]   # m, world frame
        speed: 0.35           # m/s
        lookahead: 0.5        # m
        max_turn_rate: 1.5    # rad/s
        control_rate: 10      # Hz
        laps: 1               # times round; with laps > 1 the path is closed
        hold_start: 1.0       # s standing still before and after
        hold_end: 1.0
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Dict, Iterator, Mapping, Optional, Tuple

import numpy as np

from ..core._validate import as_points
from ..io.recording import Recording
from ..core.se2 import wrap_angle
from ._params import check
from .robot import DISCRETE_COMMANDS

__all__ = ["CommandPlan", "PlanStep", "WaypointPlan", "plan_from_dict"]


@dataclass(frozen=True)
class PlanStep:
    """Hold one command for ``duration`` s: a thesis ``code`` (0-4) or, with code None, (v m/s, omega rad/s)."""

    duration: float
    code: Optional[int] = 0
    v: float = 0.0
    omega: float = 0.0

    def __post_init__(self) -> None:
        check(self, "duration", "s", low=0.0)
        if self.code is not None and (isinstance(self.code, bool) or self.code not in DISCRETE_COMMANDS):
            raise ValueError(f"PlanStep.code must be 0-4 or None for a velocity step, got {self.code!r}")
        check(self, "v", "m/s")
        check(self, "omega", "rad/s")

    def apply(self, sim) -> None:
        if self.code is None:
            sim.drive(self.v, self.omega)
        else:
            sim.command(self.code)


@dataclass(frozen=True)
class CommandPlan:
    """A timed list of commands (open loop)."""

    steps: Tuple[PlanStep, ...]

    @property
    def duration(self) -> float:
        """Total time, s."""
        return float(sum(s.duration for s in self.steps))

    def execute(self, sim) -> Iterator[Recording]:
        for step in self.steps:
            step.apply(sim)
            yield sim.advance(step.duration)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "plan") -> "CommandPlan":
        steps = data.get("steps")
        if not isinstance(steps, list) or not steps:
            raise ValueError(f"{where}: a commands plan needs a non-empty list of steps")
        out = []
        for i, s in enumerate(steps):
            w = f"{where}: step {i}"
            if not isinstance(s, Mapping) or "duration" not in s or (("command" in s) == ("velocity" in s)):
                raise ValueError(f"{w} must have a duration and either a command (0-4) or a velocity [v, omega]")
            extra = set(s) - {"duration", "command", "velocity"}
            if extra:
                raise ValueError(f"{w}: unknown keys {sorted(extra)}")
            if "command" in s:
                out.append(PlanStep(s["duration"], s["command"]))
            else:
                vel = s["velocity"]
                if not isinstance(vel, (list, tuple)) or len(vel) != 2:
                    raise ValueError(f"{w}: velocity must be [v m/s, omega rad/s], got {vel!r}")
                out.append(PlanStep(s["duration"], None, float(vel[0]), float(vel[1])))
        return cls(tuple(out))

    def to_dict(self) -> Dict[str, Any]:
        return {
            "type": "commands",
            "steps": [
                {"duration": s.duration, "command": s.code}
                if s.code is not None
                else {"duration": s.duration, "velocity": [s.v, s.omega]}
                for s in self.steps
            ],
        }


class _Path:
    """A polyline parametrised by arc length."""

    def __init__(self, points: np.ndarray):
        keep = np.concatenate([[True], np.hypot(*np.diff(points, axis=0).T) > 0])
        self.points = points[keep]
        if len(self.points) < 2:
            raise ValueError("a path needs two distinct points")
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.points, axis=0).T))])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length s (m), clamped to the ends."""
        s = min(max(s, 0.0), self.length)
        return np.array([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])])

    def project(self, p: np.ndarray, s_from: float, window: float) -> float:
        """Arc length of the path point nearest p among those within [s_from, s_from + window]."""
        last = len(self.s) - 1
        i0 = min(max(0, int(np.searchsorted(self.s, s_from, side="right")) - 1), last - 1)
        i1 = max(min(last, int(np.searchsorted(self.s, s_from + window, side="right"))), i0 + 1)
        a, b = self.points[i0:i1], self.points[i0 + 1 : i1 + 1]
        e = b - a
        u = np.clip(((p - a) * e).sum(1) / (e * e).sum(1), 0.0, 1.0)
        j = int(np.argmin(np.hypot(*(a + u[:, None] * e - p).T)))
        s = self.s[i0 + j] + u[j] * (self.s[i0 + j + 1] - self.s[i0 + j])
        return float(min(max(s, s_from), s_from + window))


@dataclass(frozen=True)
class WaypointPlan:
    """Follow a polyline through ``points`` with a pure-pursuit driver.

    Attributes
    ----------
    points : (N, 2) waypoints, m. The path runs from wherever the robot is when the plan
        starts through the points in order.
    speed : cruising speed, m/s. lookahead : pursuit distance along the path, m.
    max_turn_rate : rad/s. control_rate : commands per second, Hz.
    laps : times through the points; more than one closes the loop back to the first point.
    hold_start, hold_end : standing still before and after, s.
    goal_tolerance : the run ends within this distance of the last point, m.
    timeout : give up (with a warning) after this long, s; None = 3x the nominal time.
    """

    points: np.ndarray
    speed: float = 0.35
    lookahead: float = 0.5
    max_turn_rate: float = 1.5
    control_rate: float = 10.0
    laps: int = 1
    hold_start: float = 1.0
    hold_end: float = 1.0
    goal_tolerance: float = 0.1
    timeout: Optional[float] = None

    def __post_init__(self) -> None:
        pts = as_points(self.points, "WaypointPlan.points", allow_empty=False)
        object.__setattr__(self, "points", pts)
        for name, unit in (
            ("speed", "m/s"),
            ("lookahead", "m"),
            ("max_turn_rate", "rad/s"),
            ("control_rate", "Hz"),
            ("goal_tolerance", "m"),
        ):
            check(self, name, unit, positive=True)
        check(self, "laps", "", low=1, integer=True)
        check(self, "hold_start", "s", low=0.0)
        check(self, "hold_end", "s", low=0.0)
        if self.timeout is not None:
            check(self, "timeout", "s", positive=True)

    def path(self, start) -> _Path:
        """The path from ``start`` (x, y) through the points, ``laps`` times."""
        pts = self.points if self.laps == 1 else np.vstack([self.points] * int(self.laps) + [self.points[:1]])
        return _Path(np.vstack([np.asarray(start, dtype=np.float64)[:2], pts]))

    def duration_from(self, start) -> float:
        """Nominal time from ``start``: the path at cruising speed plus the holds, s."""
        return self.path(start).length / self.speed + self.hold_start + self.hold_end

    def control(self, path: _Path, pose: np.ndarray, s: float) -> Tuple[float, float, float]:
        """Pure pursuit: (v m/s, omega rad/s, new progress s along ``path``) for the robot at ``pose``."""
        p = pose[:2]
        s = path.project(p, s, 2.0 * self.lookahead)
        d = path.point_at(s + self.lookahead) - p
        dist = float(np.hypot(*d))
        alpha = wrap_angle(math.atan2(d[1], d[0]) - pose[2])
        if abs(alpha) > math.pi / 3:  # facing away: turn in place first
            return 0.0, math.copysign(self.max_turn_rate, alpha), s
        v = self.speed * math.cos(alpha) * min(1.0, dist / self.lookahead)
        omega = 2.0 * v * math.sin(alpha) / max(dist, 1e-9)  # v x curvature of the pursuit arc
        return v, float(np.clip(omega, -self.max_turn_rate, self.max_turn_rate)), s

    def execute(self, sim) -> Iterator[Recording]:
        dt = 1.0 / self.control_rate
        path = self.path(sim.pose)
        sim.command(0)
        yield sim.advance(self.hold_start)
        limit = self.timeout if self.timeout is not None else 3.0 * self.duration_from(sim.pose)
        t_end = sim.time + limit
        s, goal = 0.0, path.points[-1]
        while True:
            pose = sim.pose
            if s >= path.length - self.goal_tolerance and np.hypot(*(pose[:2] - goal)) <= self.goal_tolerance:
                break
            if sim.time >= t_end:
                warnings.warn(
                    f"waypoint plan timed out at t = {sim.time:.1f} s, {path.length - s:.2f} m short of the end",
                    RuntimeWarning,
                )
                break
            v, omega, s = self.control(path, pose, s)
            sim.drive(v, omega)
            yield sim.advance(dt)
        sim.command(0)
        yield sim.advance(self.hold_end)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "plan") -> "WaypointPlan":
        kw = {k: v for k, v in data.items() if k != "type"}
        known = {
            "points",
            "speed",
            "lookahead",
            "max_turn_rate",
            "control_rate",
            "laps",
            "hold_start",
            "hold_end",
            "goal_tolerance",
            "timeout",
        }
        if set(kw) - known:
            raise ValueError(f"{where}: unknown keys {sorted(set(kw) - known)}; known: {sorted(known)}")
        if "points" not in kw:
            raise ValueError(f"{where}: a waypoints plan needs points")
        return cls(**kw)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "type": "waypoints",
            "points": self.points.tolist(),
            "speed": self.speed,
            "lookahead": self.lookahead,
            "max_turn_rate": self.max_turn_rate,
            "control_rate": self.control_rate,
            "laps": self.laps,
            "hold_start": self.hold_start,
            "hold_end": self.hold_end,
            "goal_tolerance": self.goal_tolerance,
            "timeout": self.timeout,
        }


def plan_from_dict(data: Mapping[str, Any], where: str = "plan"):
    """A plan from its YAML mapping (``type: commands`` or ``type: waypoints``)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a mapping with a type, got {data!r}")
    kind = data.get("type")
    if kind == "commands":
        return CommandPlan.from_dict(data, where)
    if kind == "waypoints":
        return WaypointPlan.from_dict(data, where)
    raise ValueError(f"{where}: type must be 'commands' or 'waypoints', got {kind!r}")
