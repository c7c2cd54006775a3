"""Scenarios: a world, a start pose, sensor settings and a motion plan, in one YAML file.

Shipped scenarios are in ``lidarmap/sim/scenarios/`` (:func:`list_scenarios`)::

    name: thesis-a
    description: free text
    world: thesis-a                   # a shipped world by name, a path, or an inline mapping
    start: [0.0, 0.0, 0.0]            # robot pose in the world: x m, y m, theta rad
    params:                           # overrides of SimParams (SI units)
      lidar: {range_limit: 1.0}
    reference:                        # distances measured by hand in the thesis, m
      source: thesis Table 2
      distances: {A: 0.380, B: 0.627, C: 0.802}
    plan: {type: commands, steps: [...]}   # see lidarmap.sim.plans

Example
-------
>>> from lidarmap.sim import load_scenario
>>> sc = load_scenario("thesis-a")
>>> {k: round(v, 3) for k, v in sc.obstacle_distances().items()}
{'A': 0.38, 'B': 0.627, 'C': 0.802}
>>> run = sc.run(seed=1)                    # a Recording of NumPy arrays
>>> run.lidar.range.shape == run.lidar.t.shape
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np

from ..core._validate import as_pose
from ..io.recording import Recording
from .plans import CommandPlan, WaypointPlan, plan_from_dict
from .simulator import SimParams, Simulator
from .world import World, _read_yaml, load_world

__all__ = ["Scenario", "list_scenarios", "load_scenario"]

SCENARIOS_DIR = Path(__file__).with_name("scenarios")


@dataclass
class Scenario:
    """A world, where the robot starts, how it is configured and how it moves.

    Attributes
    ----------
    name, description : text.
    world : the :class:`~lidarmap.sim.world.World`.
    start : robot pose at t = 0 in the world (x m, y m, theta rad).
    plan : a :class:`~lidarmap.sim.plans.CommandPlan` or :class:`~lidarmap.sim.plans.WaypointPlan`.
    params : :class:`~lidarmap.sim.simulator.SimParams` with the scenario's overrides.
    reference_distances : the thesis's hand-measured sensor-to-board distances, m (may be empty).
    reference_source : where those come from.
    """

    name: str
    description: str
    world: World
    start: np.ndarray
    plan: Union[CommandPlan, WaypointPlan]
    params: SimParams = field(default_factory=SimParams)
    reference_distances: Dict[str, float] = field(default_factory=dict)
    reference_source: str = ""

    @property
    def sensor_start(self) -> np.ndarray:
        """Position (x, y) of the LiDAR at the start, m."""
        x, y, th = self.start
        mx, my, _ = self.params.lidar.mount
        return np.array([x + np.cos(th) * mx - np.sin(th) * my, y + np.sin(th) * mx + np.cos(th) * my])

    def obstacle_distances(self) -> Dict[str, float]:
        """{board name: distance (m) from the LiDAR's start position to the midpoint of the
        board's long face that faces it} -- the thesis's "distance to the midpoint of each
        obstacle", measured on the world's geometry."""
        p = self.sensor_start
        return {name: float(np.hypot(*(mid - p))) for name, mid in self.world.landmark_midpoints(p).items()}

    def simulator(self, seed: int = 0, params: Optional[SimParams] = None) -> Simulator:
        """A simulator at the scenario's start (``params``: instead of the scenario's)."""
        return Simulator(self.world, self.start, self.params if params is None else params, seed=seed)

    def meta(self) -> Dict[str, Any]:
        """Scenario metadata for a recording's ``meta`` (JSON-compatible)."""
        return {
            "scenario": self.name,
            "plan": self.plan.to_dict(),
            "reference": {"source": self.reference_source, "distances": dict(self.reference_distances)},
            "obstacle_distances": self.obstacle_distances(),
        }

    def run(self, seed: int = 0, *, params: Optional[SimParams] = None, progress: bool = False) -> Recording:
        """Simulate the whole plan; the recording's ``meta`` holds the simulator's and the scenario's metadata."""
        sim = self.simulator(seed, params)
        rec = sim.run(self.plan, progress=progress)
        rec.meta.update(self.meta())
        return rec

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], source: str = "scenario", base_dir: Optional[Path] = None
    ) -> "Scenario":
        """Build a scenario from the mapping a scenario YAML file holds; a world given as a
        relative path is looked up in ``base_dir`` (the scenario file's folder)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: a scenario must be a mapping, got {type(data).__name__}")
        known = {"name", "description", "world", "start", "params", "reference", "plan"}
        if set(data) - known:
            raise ValueError(f"{source}: unknown scenario keys {sorted(set(data) - known)}; known: {sorted(known)}")
        for key in ("world", "plan"):
            if key not in data:
                raise ValueError(f"{source}: a scenario needs a {key}")
        w = data["world"]
        if isinstance(w, Mapping):
            world = World.from_dict(w, f"{source}: world")
        elif isinstance(w, str):
            wp = Path(w)
            world = load_world(base_dir / wp if wp.suffix and not wp.is_absolute() and base_dir else w)
        else:
            raise ValueError(f"{source}: world must be a name, a path or a mapping, got {w!r}")
        try:
            start = as_pose(data.get("start", [0.0, 0.0, 0.0]), "start")
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        ref = data.get("reference") or {}
        dist = {str(k): float(v) for k, v in (ref.get("distances") or {}).items()}
        missing = set(dist) - set(world.landmark_names())
        if missing:
            raise ValueError(f"{source}: reference distances name boards the world lacks: {sorted(missing)}")
        return cls(
            name=str(data.get("name", "")),
            description=str(data.get("description", "")).strip(),
            world=world,
            start=start,
            plan=plan_from_dict(data["plan"], f"{source}: plan"),
            params=SimParams.from_dict(data.get("params"), f"{source}: params"),
            reference_distances=dist,
            reference_source=str(ref.get("source", "")),
        )


def list_scenarios() -> List[str]:
    """Names of the scenarios shipped with lidarmap."""
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.yaml"))


def load_scenario(name_or_path: Union[str, Path]) -> Scenario:
    """Load a shipped scenario by name (``thesis-a``, ``thesis-b``, ``office-loop``,
    ``cluttered-room``; see :func:`list_scenarios`) or a scenario YAML file by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIOS_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ValueError(f"no scenario named {name_or_path!r}; shipped scenarios: {list_scenarios()}")
    return Scenario.from_dict(_read_yaml(path), source=str(path), base_dir=path.parent)
