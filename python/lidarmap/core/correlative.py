"""Correlative scan matching: a global search that ICP's local one cannot replace.

The map becomes a likelihood field (Olson 2009, "Real-time correlative scan matching"):
each cell of ``resolution`` m holds ``exp(-d^2 / (2 sigma^2))``, d the distance (m) from the
cell's centre to the nearest map point, 0 beyond 3 sigma. A scan (points in the sensor
frame, m) is scored at a pose by the mean field value over its points, in [0, 1].

:meth:`CorrelativeMatcher.match` returns the best pose among every candidate of a window
around a centre pose: translations on the grid's cells (``-w..w`` cells on each axis,
``w = ceil(linear_window / resolution)``) and headings ``angular_step`` apart reaching
``+-angular_window`` (``pi``: every heading). It searches them by the branch and bound of
Hess, Kohler, Rapp and Andor (2016, "Real-time loop closure in 2D LIDAR SLAM", section V):
exact, the same score as scoring every candidate (``exhaustive=True``), in milliseconds for
a local window and a small fraction of a second for a lost robot's +-3 m, every heading.
Use it to close loops after large drift, to relocalise a lost robot, or to align scans too
sparse for ICP (40 returns), then refine with ICP if sub-cell accuracy is wanted.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from .. import _core
from ._validate import as_points, as_pose, positive, real
from .grid import OCCUPIED_THRESH

__all__ = ["CorrelativeMatcher", "CorrelativeResult", "default_angular_step"]

_DEFAULT_SIGMA = 1.0  # the field's default width, in cells


@dataclass(frozen=True)
class CorrelativeResult:
    """The best candidate of one search.

    Attributes
    ----------
    pose : (3,) (x m, y m, theta rad) of the best candidate; the centre when not found.
    score : its mean field value over the scan's points, in [0, 1] (0 when not found).
    found : ``score >= min_score``.
    candidates : nodes scored, branch-and-bound bounds included (exhaustive: every
        candidate); the search's cost, in units of one scan's worth of look-ups.
    angular_step : heading step searched, rad.
    headings : number of headings searched.
    linear_cells : w: translations of ``-w..w`` cells were searched on each axis.
    depth : branch-and-bound levels used (0 for the exhaustive search).
    """

    pose: np.ndarray
    score: float
    found: bool
    candidates: int
    angular_step: float
    headings: int
    linear_cells: int
    depth: int


def _unit_interval(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number in [0, 1], got {type(value).__name__}")
    v = float(value)
    if not (0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be in [0, 1], got {value}")
    return v


def default_angular_step(resolution: float, max_range: float) -> float:
    """Heading step (rad) used when none is given: ``acos(1 - r^2 / (2 d^2))`` for cells of
    ``resolution`` r m and a scan reaching ``max_range`` d m, so that no point moves more than
    one cell from one heading to the next (Hess et al. 2016); at most pi / 4."""
    r = positive(resolution, "resolution", "m")
    d = real(max_range, "max_range", "m", minimum=0.0)
    return float(_core.correlative_angular_step(r, d))


class CorrelativeMatcher:
    """A map's likelihood field, built once, against which scans are matched globally.

    Parameters
    ----------
    points : (N, 2) map points in the map frame, m (N >= 1), e.g. a submap's scans
        transformed into the map frame, or the occupied cells of a map.
    resolution : cell side, m; also the translation step of the search.
    sigma : the field's width, m (default: ``resolution``): about the spread of the map's
        and the scan's points around the true walls plus the search's half-cell
        discretisation. Much narrower fields miss noisy scans; much wider ones blur detail
        (on real scans 1.5 cells relocalised as reliably as 1 cell, in less time).
    margin : the grid covers the points' bounding box grown by this, m (default: 3 sigma,
        the reach of the field; scan points beyond the grid score 0).

    The grid may hold at most 2^24 cells (e.g. 205 m x 205 m at 5 cm). :meth:`match` runs in
    C++ without the GIL and is safe from several threads on one matcher; the
    branch-and-bound levels are built on the first match that needs them and kept.
    """

    def __init__(
        self, points, resolution: float = 0.05, sigma: Optional[float] = None, margin: Optional[float] = None
    ) -> None:
        res = positive(resolution, "resolution", "m")
        sig = _DEFAULT_SIGMA * res if sigma is None else positive(sigma, "sigma", "m")
        mar = 3.0 * sig if margin is None else real(margin, "margin", "m", minimum=0.0)
        pts = as_points(points, "points", allow_empty=False, check_finite=False)  # C++ checks finiteness
        self._grid = _core.CorrelationGrid.from_points(pts, res, sig, mar)

    @classmethod
    def from_probability(
        cls, image, resolution: float, origin, *, sigma: Optional[float] = None, occupied: float = OCCUPIED_THRESH
    ) -> "CorrelativeMatcher":
        """A matcher for a saved occupancy map.

        Parameters
        ----------
        image : (rows, cols) occupancy probabilities in [0, 1], rows along y with row 0 at
            the bottom (as :meth:`lidarmap.OccupancyGrid.probability` returns them).
        resolution : cell side, m.
        origin : (x, y) m of the lower-left corner of cell (0, 0)
            (:attr:`lidarmap.OccupancyGrid.origin`).
        sigma : the field's width, m (default: ``resolution``).
        occupied : cells of probability >= this are map points at their centres (default
            0.65, ROS map_server's occupied threshold); unknown (0.5) and free cells are not.

        The field has the image's cells, and equals ``CorrelativeMatcher(centres)`` of the
        occupied cells' centres on those cells.
        """
        res = positive(resolution, "resolution", "m")
        sig = _DEFAULT_SIGMA * res if sigma is None else positive(sigma, "sigma", "m")
        if isinstance(occupied, bool) or not isinstance(occupied, numbers.Real) or not (0.0 < float(occupied) <= 1.0):
            raise ValueError(f"occupied must be a probability in (0, 1], got {occupied!r}")
        o = np.asarray(origin, dtype=np.float64) if not isinstance(origin, np.ndarray) else origin.astype(np.float64)
        if o.shape != (2,) or not np.isfinite(o).all():
            raise ValueError(f"origin must be a finite (x, y) in metres, got {origin!r}")
        img = np.asarray(image)
        if img.dtype == object or not (
            np.issubdtype(img.dtype, np.floating) or np.issubdtype(img.dtype, np.integer) or img.dtype == bool
        ):
            raise TypeError(f"image must hold probabilities (real numbers), got dtype {img.dtype}")
        if img.ndim != 2 or img.size == 0:
            raise ValueError(f"image must be a non-empty 2-D array (rows = y, cols = x), got shape {img.shape}")
        img = np.ascontiguousarray(img, dtype=np.float64)
        self = cls.__new__(cls)
        self._grid = _core.CorrelationGrid.from_probability(img, res, float(o[0]), float(o[1]), sig, float(occupied))
        return self

    # ------------------------------------------------------------------ matching
    def match(
        self,
        scan,
        centre,
        linear_window: float,
        angular_window: float,
        *,
        angular_step: Optional[float] = None,
        min_score: float = 0.0,
        depth: Optional[int] = None,
        exhaustive: bool = False,
    ) -> CorrelativeResult:
        """The best pose of ``scan`` among the candidates around ``centre``.

        Parameters
        ----------
        scan : (N, 2) points in the sensor frame, m (N >= 1).
        centre : (x m, y m, theta rad) the search is centred on (a prior, e.g. odometry).
        linear_window : half-width of the x and y search, m (>= 0).
        angular_window : half-width of the heading search, rad (>= 0; ``math.pi``: every
            heading).
        angular_step : largest heading step, rad (default: :func:`default_angular_step`
            of the scan's largest range); shrunk so that the headings reach the window.
        min_score : a best score below this (in [0, 1]) is reported as not found.
        depth : branch-and-bound levels (default: enough for one root per heading, at most
            8); it changes the time, never the result.
        exhaustive : score every candidate instead (the reference; slow).

        Raises ValueError for non-finite input, an empty scan, negative windows, more than
        4096 cells of linear window or more than 2^20 headings.
        """
        pts = as_points(scan, "scan", allow_empty=False, check_finite=False)  # C++ checks finiteness
        c = as_pose(centre, "centre")
        lw = real(linear_window, "linear_window", "m", minimum=0.0)
        aw = real(angular_window, "angular_window", "rad", minimum=0.0)
        step = 0.0 if angular_step is None else positive(angular_step, "angular_step", "rad")
        ms = _unit_interval(min_score, "min_score")
        if depth is None:
            d = 0
        elif isinstance(depth, bool) or not isinstance(depth, numbers.Integral) or not (1 <= depth <= 12):
            raise ValueError(f"depth must be a whole number in [1, 12] or None, got {depth!r}")
        else:
            d = int(depth)
        r = self._grid.match(pts, c, lw, aw, step, d, ms, bool(exhaustive))
        return CorrelativeResult(**r)

    def score(self, scan, pose) -> float:
        """Mean field value in [0, 1] of ``scan`` (N, 2, sensor frame, m) placed at ``pose``
        (x m, y m, theta rad)."""
        pts = as_points(scan, "scan", allow_empty=False, check_finite=False)
        return float(self._grid.score(pts, as_pose(pose, "pose")))

    # ------------------------------------------------------------------ the field
    @property
    def field(self) -> np.ndarray:
        """A copy (rows, cols) of the field in [0, 1], rows along y, row 0 at the bottom."""
        return self._grid.cells.astype(np.float64) / _core.CORRELATION_ONE

    @property
    def shape(self) -> Tuple[int, int]:
        """(rows, cols) of the grid."""
        return (self._grid.rows, self._grid.cols)

    @property
    def resolution(self) -> float:
        """Cell side, m."""
        return self._grid.resolution

    @property
    def origin(self) -> Tuple[float, float]:
        """(x, y) m of the lower-left corner of cell (0, 0)."""
        return (self._grid.origin_x, self._grid.origin_y)

    @property
    def sigma(self) -> float:
        """The field's width, m."""
        return self._grid.sigma

    def __repr__(self) -> str:
        rows, cols = self.shape
        return (
            f"CorrelativeMatcher({rows} x {cols} cells of {self.resolution:g} m, sigma {self.sigma:g} m, "
            f"origin ({self.origin[0]:g}, {self.origin[1]:g}) m)"
        )
