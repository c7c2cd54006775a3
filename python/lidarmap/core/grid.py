"""Log-odds occupancy grid (thesis 3.1.2 and 5.4-5.6: Algorithm 1, eq. 16 and 31-35).

A square grid of side ``size`` m with cells of ``resolution`` m, centred on the origin:
the point (x, y) lies in row i = floor((y + S/2) / c) and column j = floor((x + S/2) / c)
(eq. 32), so row 0 is the bottom of the map (draw it with ``origin="lower"``). Every cell
starts at log-odds 0 (p = 0.5). For each hit, the cells of the Bresenham line from the
sensor's cell to the hit's cell, the hit excluded, get log(p_free / p_occ) (eq. 35), the hit
cell gets log(p_occ / p_free) (eq. 33), and every addition is clamped to [-clamp, clamp]:
the thesis's Algorithm 1, with the same cells as the PyPI ``bresenham`` package it used.

Rays that leave a fixed grid are clipped: the cells inside are updated, the ones outside are
skipped, whether the hit or the sensor itself lies outside. (The thesis's program wrapped
negative indices round to the far side of the map; cells are never written there here.)

A growable grid has no size limit: it is tiled, in tiles of 64 x 64 cells allocated when a ray
first reaches one of their cells, so that its memory follows the area the rays have touched
(:attr:`OccupancyGrid.memory_bytes`, :attr:`OccupancyGrid.tile_count`), not the map's
extent. Every cell keeps its place in the world. Its :attr:`~OccupancyGrid.shape` and
:attr:`~OccupancyGrid.origin` describe the box holding the initial square and every cell ever
updated; :attr:`~OccupancyGrid.log_odds` and :meth:`~OccupancyGrid.probability` copy that box
out densely (unknown cells 0 / 0.5), :meth:`~OccupancyGrid.log_odds_window` any part of it.

The map files of :meth:`~OccupancyGrid.save` and :meth:`~OccupancyGrid.load` are written and read in
``_grid_files``; what stays here, a little over 400 lines, is the one class's options, updates and views.
"""

from __future__ import annotations

import math
import numbers
import os
import threading
from pathlib import Path
from typing import Optional, Tuple, Union

import numpy as np

from .. import _core
from ._validate import as_points, as_pose, as_vector, positive, real
from ._grid_files import FREE_THRESH, OCCUPIED_THRESH, PIXEL_FREE, PIXEL_OCCUPIED, PIXEL_UNKNOWN  # noqa: F401  (importable here as before)
from ._grid_files import load_map, save_map
from .defaults import THESIS_GRID  # the C++ GridOptions defaults are the same values

__all__ = ["OccupancyGrid", "bresenham_line"]

# save() and load() move the map through NumPy in blocks of whole rows of at most this many
# cells (32 MiB of float64), so that a large growable map never needs a dense copy of itself.
_BLOCK_CELLS = 1 << 22

PathLike = Union[str, "os.PathLike[str]"]


def bresenham_line(i0: int, j0: int, i1: int, j1: int) -> np.ndarray:
    """Cells (N, 2) of the line from cell (i0, j0) to (i1, j1), both included, in the order and
    with the tie-breaking of the PyPI package ``bresenham`` 0.2.1's ``bresenham(i0, j0, i1, j1)``."""
    return _core.bresenham_line(int(i0), int(j0), int(i1), int(j1))


def _max_size(value) -> float:
    """max_size in m; None (no limit) becomes +inf."""
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"max_size must be a number (m) or None for no limit, got {type(value).__name__}")
    v = float(value)
    if not (v > 0.0):
        raise ValueError(f"max_size must be positive (m) or None for no limit, got {value}")
    return v


def _probability_in(value, name: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not (lo < v < hi):
        raise ValueError(f"{name} must be a probability in ({lo}, {hi}), got {value}")
    return v


class OccupancyGrid:
    """A log-odds occupancy grid, updated by the thesis's Algorithm 1 in C++.

    Parameters
    ----------
    size : side of the square grid, m (the thesis: 4.0). ``size / resolution`` must be a whole
        number of cells n to within 1e-6 (floating-point noise such as 0.3 / 0.1 is rounded
        away; 4.0 / 0.03 is refused); the side is then exactly n * resolution.
    resolution : side of a cell, m (the thesis: 0.04, and 0.01).
    p_occ : P(occupied) given a hit, in (0.5, 1); the hit cell gets log(p_occ / p_free).
    p_free : P(occupied) of a cell a ray passes through, in (0, 0.5); it gets log(p_free / p_occ).
    clamp : log-odds stay in [-clamp, clamp] (the thesis: 10), > 0.
    growable : when a scan touches cells outside the grid, extend the grid (by whole cells,
        every cell keeping its place) instead of clipping the rays. For long logs: the grid is
        then tiled and its memory grows with the area seen (32.5 KiB per 64 x 64 cells a ray
        has touched), whatever the extent.
    max_size : None (the default): no limit. Otherwise the largest side (m) a growable grid's
        box may reach; a scan that would need more is refused with ValueError and leaves the
        grid unchanged. Points 2^28 cells or more from the grid are refused in any case.
    center : (x, y) m the grid is centred on, rounded to whole cells (default: the origin).
    band, band_per_m : the obstacle band of the inverse range sensor model (Probabilistic
        Robotics, Table 9.2): a hit at measured range z m also marks as hits the cells of its
        ray within alpha(z) / 2 before it, alpha(z) = band + band_per_m * z (band in m,
        band_per_m in m per m of range; both >= 0). Both 0 (the default): Algorithm 1, the
        hit's own cell only. A thin wall seen through range noise of a cell or more is hit by
        only a fraction of the rays and crossed by those whose return lands beyond it; the
        band keeps those from clearing it.
    hits_win : a cell that a ray of a scan marks as a hit (its band included) is not also
        cleared by the scan's other rays (Cartographer's insertion; hits first, then misses).
        False (the default): Algorithm 1, each ray updates every cell it crosses in turn.

    Calls are serialised by a lock, and the C++ work runs without the GIL, so other Python
    threads (a socket reader, a plot) keep running during an update.
    """

    #: Cells a side of a growable grid's tiles, and the bytes of one tile (one column of padding).
    TILE_SIDE: int = _core.OccupancyGrid.tile_side
    TILE_BYTES: int = _core.OccupancyGrid.tile_bytes

    def __init__(
        self,
        size: float = THESIS_GRID["size"],
        resolution: float = THESIS_GRID["resolution"],
        *,
        p_occ: float = THESIS_GRID["p_occ"],
        p_free: float = THESIS_GRID["p_free"],
        clamp: float = THESIS_GRID["clamp"],
        growable: bool = THESIS_GRID["growable"],
        max_size: Optional[float] = THESIS_GRID["max_size"],
        center=(0.0, 0.0),
        band: float = THESIS_GRID["band"],
        band_per_m: float = THESIS_GRID["band_per_m"],
        hits_win: bool = THESIS_GRID["hits_win"],
    ) -> None:
        size = positive(size, "size", "m")
        resolution = positive(resolution, "resolution", "m")
        args = self._check_options(p_occ, p_free, clamp, growable, max_size, band, band_per_m, hits_win)
        if growable and args[4] < size:
            raise ValueError(f"max_size must be at least size ({size} m), got {max_size}")
        c = np.asarray(center, dtype=np.float64)
        if c.shape != (2,) or not np.isfinite(c).all():
            raise ValueError(f"center must be a finite point (x m, y m), got {center!r}")
        self._g = _core.OccupancyGrid(size, resolution, *args)
        if c.any():
            # The same number of cells, moved by whole cells so that the grid stays on the
            # lattice of a grid centred on the origin (cell edges at multiples of resolution
            # from -size/2).
            x0, y0 = self._g.origin_x, self._g.origin_y
            shift = np.round(c / resolution) * resolution
            rows, cols = self._g.rows, self._g.cols
            self._g = _core.OccupancyGrid(
                int(rows), int(cols), resolution, float(x0 + shift[0]), float(y0 + shift[1]), *args
            )
        self._lock = threading.Lock()

    @staticmethod
    def _check_options(p_occ, p_free, clamp, growable, max_size, band=0.0, band_per_m=0.0, hits_win=False) -> tuple:
        for flag, name in ((growable, "growable"), (hits_win, "hits_win")):
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{name} must be True or False, got {type(flag).__name__}")
        return (
            _probability_in(p_occ, "p_occ", 0.5, 1.0),
            _probability_in(p_free, "p_free", 0.0, 0.5),
            positive(clamp, "clamp"),
            bool(growable),
            _max_size(max_size),
            real(band, "band", "m", minimum=0.0),
            real(band_per_m, "band_per_m", "m per m of range", minimum=0.0),
            bool(hits_win),
        )

    @classmethod
    def _from_geometry(
        cls, rows: int, cols: int, resolution: float, origin: Tuple[float, float], **options
    ) -> "OccupancyGrid":
        self = cls.__new__(cls)
        merged = dict(p_occ=0.6, p_free=0.4, clamp=10.0, growable=False, max_size=None)  # Algorithm 1
        merged.update(options)
        args = cls._check_options(**merged)
        self._g = _core.OccupancyGrid(
            int(rows), int(cols), float(resolution), float(origin[0]), float(origin[1]), *args
        )
        self._lock = threading.Lock()
        return self

    # ------------------------------------------------------------------ updates
    def insert(self, pose, points) -> None:
        """Insert one scan: ``points`` (N, 2) are hits in the sensor frame, m; ``pose``
        (x m, y m, theta rad) is the sensor's pose in the map frame (eq. 2/3 place the hits).

        NaN or inf coordinates raise ValueError (drop them first); points so far away that
        their cell index would pass 2^28 also raise. Any (N, 2) real array is accepted (other
        dtypes and Fortran order are converted); a C-contiguous float64 array crosses without
        a copy.
        """
        # NaN and inf are refused by C++ (which leaves the grid untouched): the NumPy checks
        # run only then, for their precise message.
        p = (
            pose
            if type(pose) is np.ndarray and pose.dtype == np.float64 and pose.shape == (3,)
            else as_pose(pose, "pose")
        )
        pts = as_points(points, "points", check_finite=False)
        try:
            with self._lock:
                self._g.insert(p, pts)
        except ValueError:
            as_pose(pose, "pose")
            as_points(points, "points")
            raise

    def insert_ranges(self, pose, ranges, angles, max_range: float) -> None:
        """Insert one scan given as beams: ``ranges`` (N,) m and ``angles`` (N,) rad in the
        sensor frame (eq. 26), the sensor at ``pose`` (x, y, theta).

        A beam with a valid return (finite, 0 < r < max_range) is inserted as a hit. A beam
        with no return -- 0, NaN or +inf, as the X4 reports it -- or with r >= max_range clears
        the cells out to ``max_range`` m, its last cell included, without a hit. Negative
        ranges and non-finite angles raise ValueError.
        """
        p = as_pose(pose, "pose")
        r = as_vector(ranges, "ranges")
        a = as_vector(angles, "angles", finite=True)
        if r.shape != a.shape:
            raise ValueError(f"ranges and angles must have the same length, got {r.shape[0]} and {a.shape[0]}")
        if (r < 0).any():
            raise ValueError(f"ranges must be >= 0 m (0, NaN or inf mean no return), got {r[r < 0][0]}")
        m = positive(max_range, "max_range", "m")
        with self._lock:
            self._g.insert_ranges(p, r, a, m)

    def decay(self, amount: float) -> None:
        """The thesis's attenuation: move every cell ``amount`` (log-odds, >= 0) towards 0,
        never past it (l > 0: max(0, l - amount); l < 0: min(0, l + amount))."""
        if isinstance(amount, bool) or not isinstance(amount, numbers.Real) or not (0.0 <= float(amount) < math.inf):
            raise ValueError(f"amount must be a finite number >= 0, got {amount!r}")
        with self._lock:
            self._g.decay(float(amount))

    # ------------------------------------------------------------------ reading
    @property
    def log_odds(self) -> np.ndarray:
        """The log-odds, (rows, cols), row i from y (row 0 at the bottom).

        Fixed grid: a writable NumPy view of the C++ buffer, not a copy; writes through it
        change the map, and it stays valid as long as it is alive.

        Growable grid: a read-only copy of the whole box (cells never reached are 0), made
        from the tiles at 8 bytes and one read per cell of the box, refused with ValueError
        beyond 2^28 cells; it does not follow later inserts. Write with :meth:`set_log_odds`;
        read parts with :meth:`log_odds_window`.
        """
        with self._lock:
            return self._g.log_odds

    def probability(self) -> np.ndarray:
        """Occupancy probability of every cell, p = 1 - 1 / (1 + e^l) (eq. 16): a new
        (rows, cols) array, 8 bytes a cell (refused with ValueError beyond 2^28 cells)."""
        with self._lock:
            return self._g.probability()

    def log_odds_window(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """A copy of the log-odds of rows i0..i1 and columns j0..j1 (ends excluded, as in
        ``log_odds[i0:i1, j0:j1]``, but without copying the rest); cells outside the grid or
        never reached are 0. Cost: 8 bytes per cell of the window."""
        i0, i1, j0, j1 = self._window(i0, i1, j0, j1)
        with self._lock:
            return self._g.window(i0, j0, i1 - i0, j1 - j0)

    def probability_window(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """:meth:`log_odds_window` as probabilities (eq. 16); 0.5 outside the grid."""
        i0, i1, j0, j1 = self._window(i0, i1, j0, j1)
        with self._lock:
            return self._g.probability_window(i0, j0, i1 - i0, j1 - j0)

    def set_log_odds(self, values, i0: int = 0, j0: int = 0) -> None:
        """Overwrite the cells from (i0, j0) with ``values`` (2-D, finite log-odds), which must
        lie inside the grid's (rows, cols). The way to write a growable grid (its
        :attr:`log_odds` is a copy); a growable grid allocates only the tiles that receive a
        value != 0."""
        v = np.asarray(values, dtype=np.float64)
        if v.ndim != 2:
            raise ValueError(f"values must be a 2-D array of log-odds, got {v.ndim} dimension(s)")
        if not np.isfinite(v).all():
            raise ValueError("values must be finite log-odds (no NaN or inf)")
        for x, n in ((i0, "i0"), (j0, "j0")):
            if isinstance(x, bool) or not isinstance(x, numbers.Integral):
                raise TypeError(f"{n} must be an integer cell index, got {type(x).__name__}")
        rows, cols = self.shape
        if not (0 <= i0 and 0 <= j0 and i0 + v.shape[0] <= rows and j0 + v.shape[1] <= cols):
            raise ValueError(
                f"values {v.shape} from cell ({i0}, {j0}) must lie inside the grid's {rows} x {cols} cells"
            )
        with self._lock:
            self._g.set_window(int(i0), int(j0), v)

    def observed_box(self) -> Optional[Tuple[int, int, int, int]]:
        """(i0, i1, j0, j1), ends excluded: the smallest block of cells holding every cell
        whose log-odds is not 0, or None when there is none. Cost: one read per stored cell."""
        with self._lock:
            return self._g.observed_box()

    @staticmethod
    def _window(i0, i1, j0, j1) -> Tuple[int, int, int, int]:
        for x, n in ((i0, "i0"), (i1, "i1"), (j0, "j0"), (j1, "j1")):
            if isinstance(x, bool) or not isinstance(x, numbers.Integral):
                raise TypeError(f"{n} must be an integer cell index, got {type(x).__name__}")
        if i1 < i0 or j1 < j0:
            raise ValueError(f"a window needs i0 <= i1 and j0 <= j1, got rows {i0}..{i1}, columns {j0}..{j1}")
        return int(i0), int(i1), int(j0), int(j1)

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the log-odds: the dense buffer of a fixed grid, or a growable grid's
        tiles (:attr:`TILE_BYTES`, 32.5 KiB, each) and their index. Cheap (no pass over the
        cells)."""
        return self._g.memory_bytes

    @property
    def tile_count(self) -> int:
        """Tiles of 64 x 64 cells a growable grid has allocated (0 for a fixed grid)."""
        return self._g.tile_count

    def cell(self, x: float, y: float) -> Optional[Tuple[int, int]]:
        """(i, j) of the cell holding the point (x, y) m (eq. 32), or None when it is outside."""
        for v, n in ((x, "x"), (y, "y")):
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"{n} must be a number (m), got {type(v).__name__}")
            if not math.isfinite(v):
                raise ValueError(f"{n} must be finite (m), got {v!r}")
        return self._g.cell(float(x), float(y))

    @property
    def shape(self) -> Tuple[int, int]:
        """(rows, cols)."""
        return (self._g.rows, self._g.cols)

    @property
    def resolution(self) -> float:
        """Side of a cell, m."""
        return self._g.resolution

    @property
    def origin(self) -> Tuple[float, float]:
        """(x, y) m of the lower-left corner of cell (0, 0); (-S/2, -S/2) until a growable grid grows."""
        return (self._g.origin_x, self._g.origin_y)

    @property
    def extent(self) -> Tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) m, for ``plt.imshow(grid.probability(), origin="lower", extent=grid.extent)``."""
        x0, y0 = self.origin
        rows, cols = self.shape
        c = self.resolution
        return (x0, x0 + cols * c, y0, y0 + rows * c)

    @property
    def p_occ(self) -> float:
        return self._g.p_occ

    @property
    def p_free(self) -> float:
        return self._g.p_free

    @property
    def clamp(self) -> float:
        return self._g.clamp

    @property
    def growable(self) -> bool:
        return self._g.growable

    @property
    def max_size(self) -> float:
        """Largest side of a growable grid, m; ``math.inf`` when unlimited."""
        return self._g.max_size

    @property
    def band(self) -> float:
        """The obstacle band's constant part, m (0: Algorithm 1)."""
        return self._g.band

    @property
    def band_per_m(self) -> float:
        """The obstacle band's growth with the measured range, m per m (0: Algorithm 1)."""
        return self._g.band_per_m

    @property
    def hits_win(self) -> bool:
        """Whether a scan's hits are kept from being cleared by the same scan's rays."""
        return self._g.hits_win

    def __repr__(self) -> str:
        rows, cols = self.shape
        x0, x1, y0, y1 = self.extent
        return (
            f"OccupancyGrid({rows} x {cols} cells of {self.resolution} m, x in [{x0:g}, {x1:g}] m, "
            f"y in [{y0:g}, {y1:g}] m{', growable' if self.growable else ''})"
        )

    # ------------------------------------------------------------------ files
    def save(self, path: PathLike) -> Path:
        """Write the map as a ROS map_server pair: ``<stem>.pgm`` and ``<stem>.yaml``.

        ``path`` may name either file or the stem. The PGM is binary (P5), 8 bit, one pixel per
        cell of the whole (rows, cols) box; its first row is the top of the map (largest y).
        Trinary: occupied cells (p > 0.65) are 0, free cells (p < 0.196) 254, the others 205
        (unknown), which map_server reads back with the YAML's occupied_thresh 0.65,
        free_thresh 0.196 and negate 0. The YAML's origin is the lower-left corner of the map,
        [x, y, 0] in m. Returns the YAML's path.

        However large a growable map is, the image is whole: it is written in blocks of rows
        (at most 2^22 cells, 32 MiB, at a time), so memory stays bounded; the file takes one
        byte per cell of the box (a 1 km x 1 km box at 5 cm: 400 MB).
        """
        return save_map(self, path, _BLOCK_CELLS)

    @classmethod
    def load(cls, path_yaml: PathLike, **options) -> "OccupancyGrid":
        """Read a ROS map_server pair (YAML + 8-bit PGM, trinary mode) such as :meth:`save` writes.

        Pixels are classified as map_server does (with the YAML's negate and thresholds).
        The probabilities come back quantised to the three classes: occupied cells get
        log-odds +clamp, free cells -clamp, unknown cells 0. ``options`` are the constructor's
        keywords (p_occ, p_free, clamp, growable, max_size, band, band_per_m, hits_win); with ``growable=True`` the map
        comes back tiled, holding tiles only where it has known cells, and may be larger than
        a fixed grid's 2^28 cells.

        A missing file raises FileNotFoundError, a directory or FIFO OSError (at once); a
        file that is not a map YAML or an image that cannot be decoded raises
        :class:`lidarmap.MapFileError` (a ValueError) naming the file.
        """
        return load_map(cls, path_yaml, _BLOCK_CELLS, **options)
