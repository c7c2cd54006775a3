"""The parameters :func:`lidarmap.thesis.tuning.tune` searches: each a variance (or factor) of
the configuration with its unit and bounds, read and written through the configuration."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Sequence, Tuple


from ..config import MapperConfig


@dataclass(frozen=True)
class Parameter:
    """One tunable variance: its unit, default search bounds and how it reads and writes a config."""

    name: str
    unit: str
    bounds: Tuple[float, float]
    get: Callable[[MapperConfig], float] = field(repr=False)
    set: Callable[[MapperConfig, float], None] = field(repr=False)


def _diag(section: str, index: Sequence[int], fixed_r: bool = False):
    def get(c: MapperConfig) -> float:
        return float(getattr(c.ekf, section)[index[0]])

    def put(c: MapperConfig, v: float) -> None:
        values = [float(x) for x in getattr(c.ekf, section)]
        for i in index:
            values[i] = float(v)
        setattr(c.ekf, section, values)
        if fixed_r:
            c.ekf.r_from_icp = False

    return get, put


def _scalar(name: str):
    def get(c: MapperConfig) -> float:
        value = getattr(c.ekf, name)
        if value is None:
            raise ValueError(f"ekf.{name} is null in the base configuration: set it before tuning it")
        return float(value)

    def put(c: MapperConfig, v: float) -> None:
        setattr(c.ekf, name, float(v))

    return get, put


def _odometry(index: Sequence[int]):
    def get(c: MapperConfig) -> float:
        if c.ekf.odometry_noise is None:
            raise ValueError("ekf.odometry_noise is null in the base configuration: set it before tuning it")
        return float(c.ekf.odometry_noise[index[0]])

    def put(c: MapperConfig, v: float) -> None:
        values = [float(x) for x in c.ekf.odometry_noise]
        for i in index:
            values[i] = float(v)
        c.ekf.odometry_noise = values

    return get, put


PARAMETERS: Dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("q_xy", "m^2/s", (1e-9, 1e-1), *_diag("Q", (0, 1))),
        Parameter("q_x", "m^2/s", (1e-9, 1e-1), *_diag("Q", (0,))),
        Parameter("q_y", "m^2/s", (1e-9, 1e-1), *_diag("Q", (1,))),
        Parameter("q_theta", "rad^2/s", (1e-9, 1e0), *_diag("Q", (2,))),
        Parameter("r_xy", "m^2", (1e-8, 1e-1), *_diag("R", (0, 1), fixed_r=True)),
        Parameter("r_x", "m^2", (1e-8, 1e-1), *_diag("R", (0,), fixed_r=True)),
        Parameter("r_y", "m^2", (1e-8, 1e-1), *_diag("R", (1,), fixed_r=True)),
        Parameter("r_theta", "rad^2", (1e-8, 1e0), *_diag("R", (2,), fixed_r=True)),
        Parameter("gyro_variance", "rad^2", (1e-8, 1e0), *_scalar("gyro_variance")),
        Parameter("icp_covariance_scale", "1", (1e-2, 1e4), *_scalar("icp_covariance_scale")),
        Parameter("odometry_path", "m^2/m", (1e-8, 1e-1), *_odometry((0,))),
        Parameter("odometry_heading", "rad^2/m", (1e-8, 1e0), *_odometry((1,))),
        Parameter("odometry_turn", "rad^2/rad", (1e-8, 1e0), *_odometry((2,))),
    )
}

#: What :func:`tune` searches unless told otherwise (``gyro_variance`` only when the base
#: configuration has a separate gyro update; the odometry noise instead of ``q_xy`` and
#: ``q_theta`` when the base predicts the robot's encoders with ``ekf.odometry_noise``, as
#: the default preset does).
DEFAULT_PARAMETERS = ("q_xy", "q_theta", "r_xy", "r_theta", "gyro_variance")
ODOMETRY_PARAMETERS = ("odometry_path", "odometry_turn", "r_xy", "r_theta", "gyro_variance")
#: With R from the ICP covariance (``ekf.r_from_icp``) the factor on it is searched instead
#: of a fixed R, so that tuning leaves the base's choice alone.
R_FROM_ICP_PARAMETERS = ("icp_covariance_scale",)


def _check_names(names: Sequence[str]) -> List[str]:
    names = list(names)
    if not names:
        raise ValueError("parameters must name at least one of " + ", ".join(PARAMETERS))
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; known: {sorted(PARAMETERS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"parameters are listed twice: {names}")
    return names


def parameter_values(config: MapperConfig, names: Sequence[str]) -> Dict[str, float]:
    """{name: value} of the named parameters (see ``PARAMETERS``) in ``config``."""
    return {n: PARAMETERS[n].get(config) for n in _check_names(names)}


def apply_values(config: MapperConfig, values: Mapping[str, float]) -> MapperConfig:
    """A copy of ``config`` with the named parameters set (SI units, each > 0)."""
    _check_names(list(values))
    out = copy.deepcopy(config)
    for name, v in values.items():
        v = float(v)
        if not (v > 0.0) or not math.isfinite(v):
            raise ValueError(f"{name} must be a positive, finite variance ({PARAMETERS[name].unit}), got {v}")
        PARAMETERS[name].set(out, v)
    out.validate()
    return out
