"""The mapper's configuration: a typed object with presets that loads from and saves to YAML.

One module of about 600 lines on purpose: it is one schema, a dataclass a section with every
field documented where it is declared, which the presets, YAML loading and saving walk whole.

Every value is SI (m, rad, s; covariances in m^2 and rad^2). Two presets:

``thesis``
    The thesis's program (docs/theory.md section 3): each revolution aligned point-to-point to
    the previous one from an identity start (max correspondence 40 mm, 500 iterations),
    poses accumulated as T_acc = T_acc T (eq. 28) and used as an absolute observation with
    the thesis's fixed R; the thesis's P0 and Q; the gyro heading as the third observation;
    no fitness check; no de-skew; a 4 m grid of 40 mm cells; the LiDAR limited to 1 m.
    ``ekf.observation_bug`` reproduces the published program's error of reading the
    position from rotation entries of the matrix (always 0), which pulls every correction
    towards the origin (docs/theory.md section 5).
``default``
    lidarmap's best: each revolution de-skewed with the motion during it and aligned
    point-to-line against a local map of recent keyframes, starting from the EKF's
    prediction; R from the ICP covariance; a fitness/RMSE check before the filter trusts
    it; a growable grid.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np
import yaml

from .core.defaults import DEFAULT_EKF, DEFAULT_GRID, DEFAULT_ODOMETRY_NOISE, THESIS_EKF, THESIS_GRID
from .core.icp import KERNELS as _ICP_KERNELS
from .core.icp import METHODS as _ICP_METHODS
from .core.posegraph import KERNELS as _GRAPH_KERNELS
from .errors import ConfigError

__all__ = [
    "EkfConfig",
    "GridConfig",
    "IcpConfig",
    "LoopConfig",
    "MapperConfig",
    "PRESETS",
    "RobotConfig",
    "ScanConfig",
]

PRESETS = ("default", "thesis")


@dataclass
class ScanConfig:
    """Revolutions from the sample stream.

    min_range, max_range : readings outside [min_range, max_range] m are dropped (the
        X4: 0.12-10 m; the thesis limited it to 1 m).
    deskew : move every sample into the frame of the revolution's end with the motion
        estimated during the revolution (the X4 takes 1/8 s per turn).
    min_points : revolutions with fewer valid points are not aligned.
    """

    min_range: float = 0.12
    max_range: float = 10.0
    deskew: bool = True
    min_points: int = 20


@dataclass
class IcpConfig:
    """Scan matching.

    mode : "scan_to_map" (against a local map of recent keyframes, from the EKF's
        prediction) or "scan_to_scan" (against the previous revolution from identity,
        accumulated as T_acc = T_acc T: the thesis, eq. 28).
    method, max_distance (m), max_iterations, tolerance, kernel, kernel_scale (m):
        as :func:`lidarmap.icp`.
    min_fitness, max_rmse (m) : an alignment worse than these is not given to the filter.
    max_shift (m), max_turn (rad) : nor is one (scan to map) that moved the scan farther than
        this from where the alignment started: it slid along a direction the geometry
        leaves free.
    keyframe_distance (m), keyframe_angle (rad) : a revolution becomes a keyframe of the
        local map after the robot moved this far or turned this much.
    local_map_keyframes : keyframes kept in the local map.
    local_map_min_points : while the local map holds fewer points than this (a sparse
        sensor), every trusted revolution becomes a keyframe (0: off). On the X4 logs 2000
        aligns more revolutions; on the thesis's 1 m sensor it doubles the tracking error, as
        every revolution's noise enters the map.
    voxel : the local map keeps one point per voxel of this side, m.
    recover : when the alignment from the prediction is not acceptable, or the prediction
        disagrees with the constant-velocity extrapolation of the corrected trajectory
        (odometry stalls, slips and jumps), also align from that extrapolation, and, when
        the first alignment is not acceptable, from the prediction rotated in steps of
        ``recover_step`` out to +-``recover_angle`` (rad). Another start's result replaces
        the prediction's when that is not acceptable or when it has ``recover_margin``
        more fitness; a winner far outside the gate restarts the filter from it.
    """

    mode: str = "scan_to_map"
    method: str = "point_to_line"
    max_distance: float = 0.1
    max_iterations: int = 50
    tolerance: float = 1e-6
    kernel: str = "cauchy"
    kernel_scale: float = 0.03
    min_fitness: float = 0.5
    max_rmse: float = 0.05
    max_shift: float = 0.2
    max_turn: float = 0.2
    keyframe_distance: float = 0.5
    keyframe_angle: float = 0.2
    local_map_keyframes: int = 30
    local_map_min_points: int = 0
    voxel: float = 0.04
    recover: bool = True
    recover_angle: float = 0.6
    recover_step: float = 0.1
    recover_margin: float = 0.0


@dataclass
class EkfConfig:
    """The filter (see :class:`lidarmap.EKF`). Diagonals, SI units.

    P0 : initial covariance (m^2, m^2, rad^2).
    Q : process noise per second of motion (m^2/s, m^2/s, rad^2/s).
    R : pose-observation noise (m^2, m^2, rad^2), used when ``r_from_icp`` is False.
    r_from_icp : take R from the ICP covariance times ``icp_covariance_scale``, floored
        at ``r_floor``.
    gyro_variance : variance of the gyro heading observation (rad^2); None: no gyro update.
    heading_from : "icp+gyro" (the ICP pose's heading and a separate gyro update) or
        "gyro" (the thesis: z = [t_x, t_y, theta_gyro]).
    observation_bug : reproduce the published program's z = [0, 0, theta_gyro].
    odometry_noise : the robot's own wheel odometry (encoders, or the commands in force)
        predicts with noise that grows with the motion instead of with time (Chong & Kleeman
        1997; docs/odometry_errors.md): variance along the path per metre travelled (m^2/m),
        heading variance per metre travelled (rad^2/m) and per radian turned (rad^2/rad). A
        robot standing still then gains no uncertainty. None: ``Q dt`` (the thesis). A log's
        odometry and scan-only mapping always predict with ``Q dt``.
    calibrate_odometry : estimate the odometry's systematic error (turn scale, heading drift
        per metre, distance scale) online from consecutive trusted alignments and correct
        the prediction with it (:mod:`lidarmap.mapping.calibration`); the "predicted"
        trajectory stays the raw dead reckoning.
    """

    P0: List[float] = field(default_factory=lambda: list(DEFAULT_EKF["P0"]))
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_EKF["Q"]))
    R: List[float] = field(default_factory=lambda: list(DEFAULT_EKF["R"]))
    r_from_icp: bool = True
    icp_covariance_scale: float = 10.0
    r_floor: List[float] = field(default_factory=lambda: [1e-6, 1e-6, 1e-6])
    gyro_variance: Optional[float] = 1e-4
    heading_from: str = "icp+gyro"
    observation_bug: bool = False
    odometry_noise: Optional[List[float]] = field(default_factory=lambda: list(DEFAULT_ODOMETRY_NOISE))
    calibrate_odometry: bool = True


def _yaml_where(exc: BaseException) -> str:
    """' at line L, column C: problem' of a YAML parser error (one line, no parser dump)."""
    mark, problem = getattr(exc, "problem_mark", None), getattr(exc, "problem", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{where}: {problem}" if problem else (where or f": {type(exc).__name__}")


def _three_nonnegative(value: Any) -> bool:
    """True for three finite numbers >= 0."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return v.shape == (3,) and bool(np.isfinite(v).all() and (v >= 0).all())


@dataclass
class GridConfig:
    """The occupancy grid (see :class:`lidarmap.OccupancyGrid`).

    Algorithm 1 adds log(p_occ / p_free) to a hit cell and log(p_free / p_occ) to every cell
    a ray passes, so only the ratio p_occ / p_free matters: the thesis's 0.6 / 0.4 gives
    steps of +-0.41, the default preset's 0.7 / 0.45 steps of +-0.44. The default's 20 mm
    cells halve the thesis's 40 mm quantisation of obstacle distances. A growable grid is
    tiled, its memory following the area seen; ``max_size`` (m) caps its side, None (the
    default) leaves it unlimited.

    The ray model: ``band`` (m) and ``band_per_m`` (m per m of range) give the obstacle
    thickness of the inverse range sensor model, alpha(z) = band + band_per_m * z at measured
    range z: the cells of a ray within alpha / 2 before its hit are hits too. ``hits_win``:
    a cell hit by a ray of a scan is not cleared by the same scan's other rays. Both
    presets have neither (0, 0, false: Algorithm 1): a band moves a board's face on the map
    by its cells. A band of 40 mm + 3.5 % of the range
    is two cells (where a ray starts and ends is known to a cell each) plus one standard
    deviation of the X4's range noise beyond 1 m: without it a 20 mm wall cell, hit by only
    the rays whose noisy return lands in it and cleared by those landing beyond it, comes out
    mostly free (docs/theory.md, the ray model)."""

    size: float = DEFAULT_GRID["size"]
    resolution: float = DEFAULT_GRID["resolution"]
    p_occ: float = DEFAULT_GRID["p_occ"]
    p_free: float = DEFAULT_GRID["p_free"]
    clamp: float = DEFAULT_GRID["clamp"]
    growable: bool = DEFAULT_GRID["growable"]
    max_size: Optional[float] = DEFAULT_GRID["max_size"]
    band: float = DEFAULT_GRID["band"]
    band_per_m: float = DEFAULT_GRID["band_per_m"]
    hits_win: bool = DEFAULT_GRID["hits_win"]


@dataclass
class RobotConfig:
    """The robot (docs/theory.md section 1): differential drive, LM393 encoders, thesis commands.

    wheel_radius (m), track (L, m), encoder_slots (pulses per wheel turn);
    odometry : use the robot's odometry (encoders, commands, a log's odometry poses); False
        is scan-only mapping: the motion comes from matching alone (constant velocity
        between scans, with wide noise), for robots without odometry or with odometry that
        cannot be trusted;
    forward_speed (m/s) and turn_rate (rad/s) are what the discrete commands 1-4 mean
    when no encoder data is there.
    """

    wheel_radius: float = 0.035
    track: float = 0.135
    encoder_slots: int = 20
    odometry: bool = True
    forward_speed: float = 120.0 * 2.0 * np.pi / 60.0 * 0.035
    turn_rate: float = 2.0 * 120.0 * 2.0 * np.pi / 60.0 * 0.035 / 0.135


@dataclass
class LoopConfig:
    """Loop closure (:mod:`lidarmap.loops`), run by :meth:`lidarmap.Mapper.close_loops` at
    the end of a run: the keyframes as a pose graph, with loop edges where a keyframe's scan
    aligns with old keyframes near its estimated position.

    enabled : run it (the pipeline and the CLI call it after the last revolution).
    search_radius (m) : old keyframes this close to a keyframe's estimate are candidates;
        min_separation : ... if at least this many keyframes older; max_visits : at most
        this many earlier visits of the place are tried; stride : after a search, the
        next stride - 1 keyframes are not searched.
    submap_keyframes : the candidate's neighbours on each side joined into its submap;
        voxel (m) : its voxel filter.
    coarse_voxel (m), coarse_distance (m) : the coarse point-to-point stage (Cauchy kernel)
        on voxelised clouds, which absorbs the drift; max_distance (m) : the fine
        point-to-line gate.
    min_fitness, max_rmse (m) : the fine alignment must explain this much of the scan this
        tightly; max_correction (m, rad) : and move it at most this far from the estimate;
        max_position_sigma (m), max_heading_sigma (rad) : and constrain every direction.
    adaptive_gates : widen those gates to what this log's own right matches reach
        (keyframes aligned to the submap of the keyframes just before them: fitness their
        10th percentile, RMSE their 90th, the standard deviations by the RMSE's factor),
        never stricter than the values above, nor looser than ``widest_gates`` (fitness,
        RMSE m; the tracking's own gates by default): :func:`lidarmap.mapping.loops.loop_gates`.
    covariance_scale, covariance_floor (m^2, m^2, rad^2) : a loop edge's covariance from
        the alignment's.
    odometry_sigma (m, rad), odometry_drift (per m or rad) : standard deviations of the
        EKF's relative pose between consecutive keyframes.
    kernel, kernel_scale : robust kernel on the loop edges' whitened error.
    max_iterations : of the optimiser; rounds : search-and-optimise rounds.
    global_search : where no old keyframe lies within search_radius, search the submaps of
        older keyframes with the correlative matcher (branch and bound, Hess et al. 2016)
        over windows that grow with the path travelled since: global_window (m, rad) plus
        global_drift (per m of path) times that path, capped at global_max_window m and pi;
        of the submaps whose keyframe lies within its window, the max_visits nearest
        (relative to the window) are searched, at most every global_stride keyframes, with
        the scan's returns within global_range m;
        global_resolution (m) is the likelihood field's cell, global_min_score (in [0, 1])
        the least mean field value a candidate needs before ICP verifies it.
    keep_visits : a keyframe within 2 icp.keyframe_distance m and icp.keyframe_angle rad
        (any heading for a sensor that sees all around) of kept keyframes of this many
        earlier visits, or of twice as many kept keyframes, keeps its node in the graph but
        not its scan or its views (:class:`lidarmap.mapping.keyframes.KeyframeScans`): a
        robot that comes back again and again adds memory with the area it sees, not with
        time (0: keep every keyframe's).
    """

    enabled: bool = True
    search_radius: float = 3.0
    min_separation: int = 30
    max_visits: int = 2
    stride: int = 3
    submap_keyframes: int = 3
    voxel: float = 0.02
    coarse_voxel: float = 0.05
    coarse_distance: float = 0.5
    max_distance: float = 0.1
    min_fitness: float = 0.8
    max_rmse: float = 0.03
    max_correction: List[float] = field(default_factory=lambda: [1.5, 0.35])
    max_position_sigma: float = 0.01
    max_heading_sigma: float = 0.005
    adaptive_gates: bool = True
    widest_gates: List[float] = field(default_factory=lambda: [0.5, 0.05])
    covariance_scale: float = 10.0
    covariance_floor: List[float] = field(default_factory=lambda: [1e-4, 1e-4, 1e-4])
    odometry_sigma: List[float] = field(default_factory=lambda: [0.01, 0.005])
    odometry_drift: float = 0.05
    kernel: str = "cauchy"
    kernel_scale: float = 3.0
    max_iterations: int = 30
    rounds: int = 2
    global_search: bool = True
    global_window: List[float] = field(default_factory=lambda: [0.5, 0.2])
    global_drift: List[float] = field(default_factory=lambda: [0.05, 0.02])
    global_max_window: float = 8.0
    global_stride: int = 20
    global_range: float = 15.0
    global_resolution: float = 0.05
    global_min_score: float = 0.6
    keep_visits: int = 3


@dataclass
class MapperConfig:
    """Everything the :class:`lidarmap.Mapper` needs. ``MapperConfig.preset(name)``,
    ``MapperConfig.from_yaml(path)``, ``config.to_yaml(path)``."""

    preset_name: str = "default"
    scan: ScanConfig = field(default_factory=ScanConfig)
    icp: IcpConfig = field(default_factory=IcpConfig)
    ekf: EkfConfig = field(default_factory=EkfConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)

    def __post_init__(self) -> None:
        self.validate()

    # -- presets ---------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str) -> "MapperConfig":
        """The named preset: "default" or "thesis" (see the module docstring)."""
        if name == "default":
            return cls()
        if name == "thesis":
            return cls(
                preset_name="thesis",
                scan=ScanConfig(min_range=0.12, max_range=1.0, deskew=False, min_points=3),
                icp=IcpConfig(
                    mode="scan_to_scan",
                    method="point_to_point",
                    max_distance=0.04,
                    max_iterations=500,
                    tolerance=1e-6,
                    kernel="none",
                    min_fitness=0.0,
                    max_rmse=float("inf"),
                    recover=False,
                ),
                ekf=EkfConfig(
                    **{k: list(v) for k, v in THESIS_EKF.items()},
                    r_from_icp=False,
                    gyro_variance=None,
                    heading_from="gyro",
                    odometry_noise=None,
                    calibrate_odometry=False,
                ),
                grid=GridConfig(
                    **{
                        k: THESIS_GRID[k]
                        for k in ("size", "resolution", "p_occ", "p_free", "growable", "band", "band_per_m", "hits_win")
                    }
                ),
                loop=LoopConfig(enabled=False),
            )
        raise ConfigError(f"preset must be one of {PRESETS}, got {name!r}")

    # -- YAML ------------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        d = dataclasses.asdict(self)
        d["preset"] = d.pop("preset_name")
        return _plain(d)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "config") -> "MapperConfig":
        """Build from a mapping; a ``preset`` key picks the base, other keys override it.
        Unknown keys raise ValueError naming them."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
        data = dict(data)
        preset = data.pop("preset", "default")
        if preset not in PRESETS:
            raise ConfigError(f"{where}: preset must be one of {PRESETS}, got {preset!r}")
        base = cls.preset(preset)
        sections = {f.name: f for f in dataclasses.fields(cls) if f.name != "preset_name"}
        kwargs: Dict[str, Any] = {"preset_name": base.preset_name}
        for key, value in data.items():
            if key not in sections:
                raise ConfigError(f"{where}: unknown section {key!r} (expected one of {sorted(sections)} or 'preset')")
        for name in sections:
            current = getattr(base, name)
            override = data.get(name) or {}
            if not isinstance(override, Mapping):
                raise ConfigError(f"{where}: section {name!r} must be a mapping, got {type(override).__name__}")
            known = {f.name for f in dataclasses.fields(current)}
            unknown = set(override) - known
            if unknown:
                raise ConfigError(
                    f"{where}: unknown key(s) {sorted(map(str, unknown))} in section {name!r} (known: {sorted(known)})"
                )
            kwargs[name] = dataclasses.replace(current, **dict(override))
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: Union[str, Path]) -> "MapperConfig":
        """Read a YAML file. A missing file raises FileNotFoundError (a directory or FIFO
        OSError); a file that is not YAML, or a bad value, ConfigError naming the file and
        the key path."""
        from .io._stream import open_regular

        p = Path(path)
        with open_regular(p, "configuration file") as fh:
            raw = fh.read((16 << 20) + 1)
        if len(raw) > 16 << 20:
            raise ConfigError(f"{p}: larger than 16 MiB: not a configuration file")
        try:
            data = yaml.safe_load(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: not UTF-8 text: {exc}") from None
        except (yaml.YAMLError, RecursionError) as exc:
            raise ConfigError(f"{p}: not valid YAML{_yaml_where(exc)}") from None
        return cls.from_dict(data or {}, where=str(p))

    def to_yaml(self, path: Union[str, Path, None] = None) -> str:
        """The configuration as YAML text; also written to ``path`` when given."""
        text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        if path is not None:
            Path(path).write_text(text)
        return text

    # -- checks ----------------------------------------------------------------------
    def validate(self) -> None:
        """Raise ConfigError (a ValueError) naming the first bad setting by its key path:
        first the types (a boolean only from a YAML boolean, a number from a number, a
        whole number where a count is meant), then the ranges."""
        for f in dataclasses.fields(self):
            if f.name != "preset_name":
                _check_types(getattr(self, f.name), f.name)
        s, i, e, g = self.scan, self.icp, self.ekf, self.grid
        _check(0.0 <= s.min_range < s.max_range, "scan.min_range/max_range", "0 <= min_range < max_range (m)")
        _check(s.min_points >= 3, "scan.min_points", ">= 3")
        _check(i.mode in ("scan_to_map", "scan_to_scan"), "icp.mode", "'scan_to_map' or 'scan_to_scan'")
        _check(i.method in _ICP_METHODS, "icp.method", f"one of {_ICP_METHODS}")
        _check(i.kernel in _ICP_KERNELS, "icp.kernel", f"one of {_ICP_KERNELS}")
        for name in (
            "max_distance",
            "kernel_scale",
            "keyframe_distance",
            "keyframe_angle",
            "voxel",
            "max_shift",
            "max_turn",
        ):
            _check(float(getattr(i, name)) > 0, f"icp.{name}", "> 0")
        _check(int(i.max_iterations) >= 1, "icp.max_iterations", ">= 1")
        _check(0.0 <= i.min_fitness <= 1.0, "icp.min_fitness", "in [0, 1]")
        _check(i.max_rmse > 0, "icp.max_rmse", "> 0 (m)")
        _check(int(i.local_map_keyframes) >= 1, "icp.local_map_keyframes", ">= 1")
        _check(int(i.local_map_min_points) >= 0, "icp.local_map_min_points", ">= 0")
        _check(
            0.0 < i.recover_step <= math.pi and 0.0 <= i.recover_angle <= math.pi,
            "icp.recover_step/recover_angle",
            "0 < recover_step <= pi and 0 <= recover_angle <= pi (rad)",
        )
        _check(0.0 <= i.recover_margin < 1.0, "icp.recover_margin", "a fitness margin in [0, 1)")
        for name, nonneg in (("P0", False), ("Q", True), ("R", False), ("r_floor", True)):
            v = np.asarray(getattr(e, name), dtype=float)
            _check(
                v.shape == (3,) and np.isfinite(v).all() and ((v >= 0).all() if nonneg else (v > 0).all()),
                f"ekf.{name}",
                f"three {'non-negative' if nonneg else 'positive'} variances",
            )
        _check(e.gyro_variance is None or float(e.gyro_variance) > 0, "ekf.gyro_variance", "> 0 (rad^2) or null")
        _check(
            e.odometry_noise is None or _three_nonnegative(e.odometry_noise),
            "ekf.odometry_noise",
            "three non-negative variance rates (m^2/m, rad^2/m, rad^2/rad) or null",
        )
        _check(e.heading_from in ("icp+gyro", "gyro"), "ekf.heading_from", "'icp+gyro' or 'gyro'")
        _check(e.icp_covariance_scale > 0, "ekf.icp_covariance_scale", "> 0")
        _check(g.size > 0 and g.resolution > 0, "grid.size/resolution", "> 0 (m)")
        _check(
            g.max_size is None
            or (not isinstance(g.max_size, bool) and isinstance(g.max_size, (int, float)) and g.max_size > 0),
            "grid.max_size",
            "> 0 (m) or null for no limit",
        )
        _check(0.0 < g.p_occ < 1.0 and 0.0 < g.p_free < 1.0, "grid.p_occ/p_free", "probabilities in (0, 1)")
        _check(g.clamp > 0, "grid.clamp", "> 0")
        for name, unit in (("band", "m"), ("band_per_m", "m per m of range")):
            _check(0.0 <= float(getattr(g, name)) < math.inf, f"grid.{name}", f">= 0 and finite ({unit})")
        _check(e.gyro_variance is None or math.isfinite(e.gyro_variance), "ekf.gyro_variance", "finite (rad^2) or null")
        lp = self.loop
        for name in (
            "search_radius",
            "voxel",
            "coarse_voxel",
            "coarse_distance",
            "max_distance",
            "max_rmse",
            "max_position_sigma",
            "max_heading_sigma",
            "covariance_scale",
            "kernel_scale",
        ):
            _check(float(getattr(lp, name)) > 0, f"loop.{name}", "> 0")
        _check(
            int(lp.min_separation) >= 1
            and int(lp.max_visits) >= 1
            and int(lp.submap_keyframes) >= 0
            and int(lp.stride) >= 1,
            "loop.min_separation/max_visits/submap_keyframes/stride",
            "min_separation >= 1, max_visits >= 1, submap_keyframes >= 0, stride >= 1",
        )
        _check(0.0 <= lp.min_fitness <= 1.0, "loop.min_fitness", "in [0, 1]")
        _check(
            len(lp.widest_gates) == 2 and 0.0 <= float(lp.widest_gates[0]) <= 1.0 and float(lp.widest_gates[1]) > 0,
            "loop.widest_gates",
            "[fitness in [0, 1], RMSE > 0 m]",
        )
        _check(
            len(lp.max_correction) == 2 and all(float(v) > 0 for v in lp.max_correction),
            "loop.max_correction",
            "two positive limits [m, rad]",
        )
        _check(
            len(lp.odometry_sigma) == 2 and all(float(v) > 0 for v in lp.odometry_sigma) and lp.odometry_drift >= 0,
            "loop.odometry_sigma/odometry_drift",
            "two positive deviations [m, rad] and a drift >= 0",
        )
        _check(
            len(lp.covariance_floor) == 3 and all(float(v) >= 0 for v in lp.covariance_floor),
            "loop.covariance_floor",
            "three non-negative variances",
        )
        _check(lp.kernel in _GRAPH_KERNELS, "loop.kernel", f"one of {_GRAPH_KERNELS}")
        _check(int(lp.max_iterations) >= 1 and int(lp.rounds) >= 1, "loop.max_iterations/rounds", ">= 1")
        _check(int(lp.keep_visits) >= 0, "loop.keep_visits", ">= 0 (0: keep every keyframe's scan)")
        r = self.robot
        _check(
            r.wheel_radius > 0 and r.track > 0 and r.encoder_slots >= 1,
            "robot",
            "positive wheel_radius, track, encoder_slots",
        )
        _check(r.forward_speed > 0 and r.turn_rate > 0, "robot.forward_speed/turn_rate", "> 0 (m/s, rad/s)")


def _check(ok: bool, name: str, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{name} must be {expected}")


# Settings that may be infinite (a check switched off); every other number must be finite.
_MAY_BE_INFINITE = {"icp.max_rmse", "icp.max_shift", "icp.max_turn", "loop.max_rmse", "grid.max_size"}
_MAX_COUNT = 2**31 - 1  # counts go to the C++ core as 32-bit ints


def _describe(v: Any) -> str:
    return f"the string {v!r}" if isinstance(v, str) else f"{v!r} ({type(v).__name__})"


def _number(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ConfigError(f"{key} must be a number, got {_describe(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise ConfigError(f"{key} must be a finite number, got {v!r}") from None
    if math.isnan(x) or (math.isinf(x) and key not in _MAY_BE_INFINITE):
        raise ConfigError(f"{key} must be a finite number, got {v!r}")
    return x


def _check_types(section: Any, name: str) -> None:
    """Check and normalise every field of a section by its declared type."""
    for f in dataclasses.fields(section):
        key = f"{name}.{f.name}"
        v = getattr(section, f.name)
        t = str(f.type)
        if t == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise ConfigError(f"{key} must be a boolean (true or false), got {_describe(v)}")
            v = bool(v)
        elif t == "int":
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not float(v).is_integer():
                raise ConfigError(f"{key} must be a whole number, got {_describe(v)}")
            v = int(v)
            if abs(v) > _MAX_COUNT:
                raise ConfigError(f"{key} must be at most {_MAX_COUNT}, got {v}")
        elif t == "float":
            v = _number(v, key)
        elif t == "Optional[float]":
            v = None if v is None else _number(v, key)
        elif t == "str":
            if not isinstance(v, str):
                raise ConfigError(f"{key} must be a string, got {_describe(v)}")
        elif t == "List[float]":
            if not isinstance(v, (list, tuple, np.ndarray)) or isinstance(v, str):
                raise ConfigError(f"{key} must be a list of numbers, got {_describe(v)}")
            v = [_number(x, f"{key}[{k}]") for k, x in enumerate(v)]
        setattr(section, f.name, v)


def _plain(v: Any) -> Any:
    """Plain Python types for YAML (floats, not NumPy scalars; lists, not tuples)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v
