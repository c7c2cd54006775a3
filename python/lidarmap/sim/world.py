"""Worlds: the obstacles the virtual LiDAR sees, as line segments in metres.

A world is read from a YAML file (those shipped are in ``lidarmap/sim/worlds/``)::

    name: thesis-a
    description: free text
    floor:                         # optional: the drivable surface (a table top, a floor).
      center: [0.6, 0.0]           # Not an obstacle: it lies below the scan plane.
      size: [2.0, 0.92]            # m
    obstacles:
      - {name: A, shape: rectangle, center: [0.23, 0.31], size: [0.47, 0.02], angle: 0.0}
      - {shape: polyline, points: [[0, 0], [20, 0], [20, 15]], closed: false}
      - {shape: circle, center: [3.0, 2.0], radius: 0.15, sides: 16}

Shapes (all lengths in m, angles in rad; ``angle_deg`` may be given instead of ``angle``):

- ``rectangle``: ``center`` [x, y], ``size`` [length, width], ``angle`` of the length
  axis from the world's x axis (default 0). Its four sides are four segments.
- ``polyline``: ``points`` [[x, y], ...] (at least 2), ``closed`` (default false): one
  segment between consecutive points (and from the last back to the first if closed).
- ``circle``: ``center``, ``radius``, ``sides`` (default 24): a regular polygon
  inscribed in the circle.

``name`` is optional; named rectangles are the world's landmarks (the thesis's boards):
:meth:`World.landmark_midpoints` gives the midpoint of the long face nearest a point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import yaml

from .. import _core
from ..core._validate import as_points, as_vector, positive

__all__ = ["Obstacle", "Rectangle", "World", "list_worlds", "load_world"]

WORLDS_DIR = Path(__file__).with_name("worlds")


def _pair(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be a pair of finite numbers [x, y] in m, got {value!r}")
    return arr


def _angle(spec: Mapping[str, Any], where: str) -> float:
    if "angle" in spec and "angle_deg" in spec:
        raise ValueError(f"{where}: give either angle (rad) or angle_deg, not both")
    if "angle_deg" in spec:
        return float(np.radians(float(spec["angle_deg"])))
    a = float(spec.get("angle", 0.0))
    if not np.isfinite(a):
        raise ValueError(f"{where}: angle must be finite, got {a}")
    return a


@dataclass(frozen=True)
class Rectangle:
    """A rectangle: ``center`` (m), ``size`` = (length, width) (m) with the length along
    ``angle`` (rad from the world's x axis)."""

    center: np.ndarray
    size: np.ndarray
    angle: float = 0.0

    @property
    def axes(self) -> Tuple[np.ndarray, np.ndarray]:
        """Unit vectors along the length and along the width."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        return np.array([c, s]), np.array([-s, c])

    @property
    def corners(self) -> np.ndarray:
        """(4, 2) corners, counter-clockwise."""
        u, w = self.axes
        hl, hw = 0.5 * self.size
        return np.array([self.center + sx * hl * u + sy * hw * w for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])

    def long_face_midpoints(self) -> np.ndarray:
        """(2, 2) midpoints of the two sides that run along the length."""
        _, w = self.axes
        hw = 0.5 * self.size[1]
        return np.array([self.center - hw * w, self.center + hw * w])

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Which of the (N, 2) points lie inside or on the rectangle."""
        d = np.atleast_2d(points) - self.center
        u, w = self.axes
        return (np.abs(d @ u) <= 0.5 * self.size[0] + tol) & (np.abs(d @ w) <= 0.5 * self.size[1] + tol)

    def to_dict(self) -> Dict[str, Any]:
        return {"center": self.center.tolist(), "size": self.size.tolist(), "angle": float(self.angle)}


def _rectangle(spec: Mapping[str, Any], where: str) -> Rectangle:
    size = _pair(spec.get("size"), f"{where}: size")
    if (size <= 0).any():
        raise ValueError(f"{where}: size must be positive, got {size.tolist()}")
    return Rectangle(_pair(spec.get("center"), f"{where}: center"), size, _angle(spec, where))


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: its name (or None), shape, the spec it was built from and its segments
    ((k, 4): x0, y0, x1, y1 in m)."""

    name: Optional[str]
    shape: str
    spec: Dict[str, Any]
    segments: np.ndarray = field(repr=False)
    rectangle: Optional[Rectangle] = None

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], where: str = "obstacle") -> "Obstacle":
        if not isinstance(spec, Mapping):
            raise ValueError(f"{where} must be a mapping with a 'shape', got {spec!r}")
        shape = spec.get("shape")
        name = spec.get("name")
        if name is not None:
            name = str(name)
            where = f"{where} {name!r}"
        known = {"rectangle", "polyline", "circle"}
        if shape not in known:
            raise ValueError(f"{where}: shape must be one of {sorted(known)}, got {shape!r}")
        rect = None
        if shape == "rectangle":
            rect = _rectangle(spec, where)
            pts, closed = rect.corners, True
        elif shape == "polyline":
            raw = spec.get("points")
            try:
                pts = as_points(raw, f"{where}: points")
            except (TypeError, ValueError) as exc:
                raise ValueError(str(exc)) from None
            if len(pts) < 2:
                raise ValueError(f"{where}: a polyline needs at least 2 points, got {len(pts)}")
            closed = bool(spec.get("closed", False))
        else:
            center = _pair(spec.get("center"), f"{where}: center")
            radius = positive(spec.get("radius"), f"{where}: radius", "m")
            sides = spec.get("sides", 24)
            if isinstance(sides, bool) or not isinstance(sides, int) or sides < 3:
                raise ValueError(f"{where}: sides must be a whole number >= 3, got {sides!r}")
            a = 2.0 * np.pi * np.arange(sides) / sides
            pts, closed = center + radius * np.column_stack([np.cos(a), np.sin(a)]), True
        ends = np.roll(pts, -1, axis=0) if closed else pts[1:]
        segs = np.column_stack([pts[: len(ends)], ends])
        if (np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) == 0).any():
            raise ValueError(f"{where}: two consecutive points are equal (a zero-length side)")
        return cls(name, str(shape), dict(spec), np.ascontiguousarray(segs), rect)


class World:
    """A set of obstacles (line segments, m) and, optionally, the floor they stand on.

    Parameters
    ----------
    obstacles : the obstacles.
    floor : the drivable surface (e.g. the thesis's table top), or None. It is not an
        obstacle (it lies below the LiDAR's scan plane); it is used for checks and plots.
    name, description : free text.
    """

    def __init__(
        self, obstacles: Sequence[Obstacle], floor: Optional[Rectangle] = None, *, name: str = "", description: str = ""
    ):
        self.name = name
        self.description = description
        self.obstacles: Tuple[Obstacle, ...] = tuple(obstacles)
        self.floor = floor
        names = [o.name for o in self.obstacles if o.name is not None]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"world {name!r}: obstacle names must be unique, repeated: {sorted(dup)}")
        segs = [o.segments for o in self.obstacles]
        self.segments = np.ascontiguousarray(np.concatenate(segs) if segs else np.empty((0, 4)))
        #: For each segment, the index of the obstacle it belongs to.
        self.segment_owner = (
            np.concatenate([np.full(len(o.segments), i, dtype=np.intp) for i, o in enumerate(self.obstacles)])
            if segs
            else np.empty(0, dtype=np.intp)
        )
        self._caster = _core.RayCaster(self.segments, 0.0)

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "world") -> "World":
        """Build a world from the mapping a world YAML file holds (see the module docstring)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: a world must be a mapping, got {type(data).__name__}")
        unknown = set(data) - {"name", "description", "floor", "obstacles"}
        if unknown:
            raise ValueError(f"{source}: unknown world keys {sorted(unknown)}")
        obstacles = data.get("obstacles") or []
        if not isinstance(obstacles, list):
            raise ValueError(f"{source}: obstacles must be a list")
        floor = _rectangle(data["floor"], f"{source}: floor") if data.get("floor") is not None else None
        return cls(
            [Obstacle.from_spec(o, f"{source}: obstacle {i}") for i, o in enumerate(obstacles)],
            floor,
            name=str(data.get("name", "")),
            description=str(data.get("description", "")),
        )

    def to_dict(self) -> Dict[str, Any]:
        """The mapping :meth:`from_dict` reads back (JSON- and YAML-compatible)."""
        out: Dict[str, Any] = {"name": self.name, "description": self.description}
        if self.floor is not None:
            out["floor"] = self.floor.to_dict()
        out["obstacles"] = [_plain(o.spec) for o in self.obstacles]
        return out

    # -- queries -----------------------------------------------------------------------
    def cast(self, origins, angles, max_range: float) -> Tuple[np.ndarray, np.ndarray]:
        """Cast one ray per row of ``origins`` ((N, 2), m) at ``angles`` ((N,), rad, world frame).

        Returns (ranges, segment): the distance to the first obstacle hit (m, +inf when none
        within ``max_range``) and the index of the segment hit (-1 when none).
        """
        o = as_points(origins, "origins")
        a = as_vector(angles, "angles", finite=True)
        if a.shape[0] != o.shape[0]:
            raise ValueError(f"origins and angles must have the same length, got {o.shape[0]} and {a.shape[0]}")
        if not (max_range >= 0):
            raise ValueError(f"max_range must be >= 0 (m), got {max_range}")
        ranges, index = self._caster.cast(o, a, float(max_range))
        return ranges, index

    def obstacle(self, name: str) -> Obstacle:
        """The obstacle called ``name`` (KeyError listing the names otherwise)."""
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(f"world {self.name!r} has no obstacle {name!r}; named: {self.landmark_names()}")

    def landmark_names(self) -> List[str]:
        """Names of the named rectangles (the boards), in file order."""
        return [o.name for o in self.obstacles if o.name is not None and o.rectangle is not None]

    def landmark_midpoints(self, point) -> Dict[str, np.ndarray]:
        """For each named rectangle, the midpoint of its long face nearest ``point`` (m): the
        point a tape measure from ``point`` to the middle of a board ends on."""
        p = _pair(point, "point")
        out = {}
        for o in self.obstacles:
            if o.name is None or o.rectangle is None:
                continue
            mids = o.rectangle.long_face_midpoints()
            out[o.name] = mids[int(np.argmin(np.hypot(*(mids - p).T)))]
        return out

    def distance_to_obstacles(self, points) -> np.ndarray:
        """Distance (m) from each of the (N, 2) points to the nearest segment (inf for an empty world)."""
        pts = as_points(points, "points")
        if len(self.segments) == 0:
            return np.full(len(pts), np.inf)
        a, b = self.segments[:, :2], self.segments[:, 2:]
        e = b - a
        best = np.full(len(pts), np.inf)
        for i in range(0, len(pts), 4096):  # bounded memory: 4096 points x all segments at a time
            d = pts[i : i + 4096, None, :] - a[None]
            s = np.clip((d * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
            best[i : i + 4096] = np.hypot(*(d - s[..., None] * e).transpose(2, 0, 1)).min(axis=1)
        return best

    @property
    def bounds(self) -> np.ndarray:
        """(xmin, ymin, xmax, ymax) of the obstacles and the floor, m."""
        pts = [self.segments[:, :2], self.segments[:, 2:]]
        if self.floor is not None:
            pts.append(self.floor.corners)
        allp = np.concatenate(pts)
        return np.concatenate([allp.min(axis=0), allp.max(axis=0)])

    def __repr__(self) -> str:
        return f"World({self.name!r}, {len(self.obstacles)} obstacles, {len(self.segments)} segments)"


def _plain(value: Any) -> Any:
    """YAML-loaded values as plain JSON types."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_yaml(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc


def list_worlds() -> List[str]:
    """Names of the worlds shipped with lidarmap."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def load_world(name_or_path: Union[str, Path]) -> World:
    """Load a shipped world by name (see :func:`list_worlds`) or a world YAML file by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = WORLDS_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ValueError(f"no world named {name_or_path!r}; shipped worlds: {list_worlds()}")
    return World.from_dict(_read_yaml(path), source=str(path))
