#pragma once
// Log-odds occupancy grid with Bresenham ray casting: the thesis's Algorithm 1 (docs/theory.md §3.5,
// eq. 33/35), its map configuration (eq. 31/32) and the probability of eq. 16.
//
// Geometry. Cell (i, j) covers x in [origin_x + j c, origin_x + (j + 1) c) and
// y in [origin_y + i c, origin_y + (i + 1) c): row i from y, column j from x. A square grid
// of side S centred on the origin has origin = (-S/2, -S/2), so the index of a point is
// eq. 32: i = floor((y + S/2) / c), j = floor((x + S/2) / c).
//
// Storage. A fixed grid is one dense row-major buffer; rays that leave it are clipped: cells
// outside are skipped, the cells inside are exactly those of the full line. A growable grid
// is tiled: square tiles of kTileSide x kTileSide cells, allocated on the first write to one
// of their cells and addressed by their global tile index, so every cell keeps its place in
// the world and the memory is proportional to the area the rays have touched, not to the
// map's extent. Its rows() x cols() (the "view") is the box holding the initial geometry and
// every cell ever updated; it is what dense() and probability() copy out, unknown cells
// being 0. An optional max_size caps the view's side.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "lidarmap/se2.hpp"
#include "lidarmap/types.hpp"

namespace lidarmap {

/// Row-major log-odds buffer, rows = y.
using LogOddsMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A grid cell: row i (from y), column j (from x). Indices may lie outside a grid.
struct Cell {
  std::int64_t i = 0;
  std::int64_t j = 0;
  bool operator==(const Cell& o) const { return i == o.i && j == o.j; }
  bool operator!=(const Cell& o) const { return !(*this == o); }
};

/// The cells of the line from `a` to `b`, both included, in order from `a`, exactly as the
/// PyPI package `bresenham` 0.2.1 yields them for bresenham(a.i, a.j, b.i, b.j) (the
/// thesis's ray caster), tie-breaking included: max(|di|, |dj|) + 1 cells, 8-connected.
/// |di| and |dj| must stay below 2^29.
std::vector<Cell> bresenham_line(Cell a, Cell b);

namespace detail {
inline std::int64_t floor_div(std::int64_t a, std::int64_t b) {  // b > 0
  return a >= 0 ? a / b : -((-a + b - 1) / b);
}
inline std::int64_t ceil_div(std::int64_t a, std::int64_t b) { return -floor_div(-a, b); }  // b > 0
}  // namespace detail

/// Visit, in order, the cells of bresenham_line(a, b) whose step x (0 at `a`, max(|di|, |dj|)
/// at `b`) lies in [x_min, x_max] and that lie in [0, rows) x [0, cols): visit(i, j, x). The
/// part of the line inside the grid is found in closed form, so the cost is the number of
/// cells visited, however far the endpoints lie. |coordinates|, rows and cols must stay below
/// 2^29 (no integer overflow).
template <class Visit>
void for_each_step_clipped(Cell a, Cell b, std::int64_t rows, std::int64_t cols, std::int64_t x_min, std::int64_t x_max,
                           Visit&& visit) {
  // The package's loop: the major axis (the larger |delta|, the second one on a tie) steps
  // every cell; the minor one steps when D >= 0, i.e. at step x it is offset by
  // y(x) = floor((2 x dy + dx) / (2 dx)) (rounding x dy / dx half up).
  const std::int64_t di = b.i - a.i, dj = b.j - a.j;
  const std::int64_t si = di > 0 ? 1 : -1, sj = dj > 0 ? 1 : -1;
  const bool major_i = (di < 0 ? -di : di) > (dj < 0 ? -dj : dj);
  const std::int64_t dx = major_i ? si * di : sj * dj;  // major extent
  const std::int64_t dy = major_i ? sj * dj : si * di;  // minor extent
  const std::int64_t m0 = major_i ? a.i : a.j, n0 = major_i ? a.j : a.i;
  const std::int64_t sm = major_i ? si : sj, sn = major_i ? sj : si;
  const std::int64_t m_size = major_i ? rows : cols, n_size = major_i ? cols : rows;

  // Steps x in [0, dx] whose major coordinate m0 + x sm lies in [0, m_size).
  std::int64_t x_lo = sm > 0 ? -m0 : m0 - (m_size - 1);
  std::int64_t x_hi = sm > 0 ? m_size - 1 - m0 : m0;
  // Minor offsets y whose coordinate n0 + y sn lies in [0, n_size).
  std::int64_t y_lo = sn > 0 ? -n0 : n0 - (n_size - 1);
  std::int64_t y_hi = sn > 0 ? n_size - 1 - n0 : n0;
  if (y_lo < 0) y_lo = 0;
  if (y_hi > dy) y_hi = dy;
  if (y_lo > y_hi) return;
  if (dy > 0) {  // y(x) >= y_lo  <=>  x >= (2 dx y_lo - dx) / (2 dy);  y(x) <= y_hi likewise.
    x_lo = std::max(x_lo, detail::ceil_div(2 * dx * y_lo - dx, 2 * dy));
    x_hi = std::min(x_hi, detail::floor_div(2 * dx * (y_hi + 1) - dx - 1, 2 * dy));
  }
  x_lo = std::max(x_lo, std::max(x_min, std::int64_t(0)));
  x_hi = std::min(x_hi, std::min(x_max, dx));
  if (x_lo > x_hi) return;

  std::int64_t y = dx > 0 ? detail::floor_div(2 * x_lo * dy + dx, 2 * dx) : 0;
  std::int64_t D = 2 * dy * (x_lo + 1) - dx - 2 * dx * y;  // the package's D at step x_lo
  for (std::int64_t x = x_lo; x <= x_hi; ++x) {
    const std::int64_t m = m0 + x * sm, n = n0 + y * sn;
    if (major_i)
      visit(m, n, x);
    else
      visit(n, m, x);
    if (D >= 0) {
      ++y;
      D -= 2 * dx;
    }
    D += 2 * dy;
  }
}

/// Visit, in order, the cells of bresenham_line(a, b) that lie in [0, rows) x [0, cols):
/// visit(i, j, is_last) with is_last true for b (for_each_step_clipped over every step).
template <class Visit>
void for_each_cell_clipped(Cell a, Cell b, std::int64_t rows, std::int64_t cols, Visit&& visit) {
  const std::int64_t di = b.i - a.i, dj = b.j - a.j;
  const std::int64_t dx = std::max(di < 0 ? -di : di, dj < 0 ? -dj : dj);
  for_each_step_clipped(a, b, rows, cols, 0, dx,
                        [&](std::int64_t i, std::int64_t j, std::int64_t x) { visit(i, j, x == dx); });
}

/// Where a grid lies: rows x cols cells of `resolution` m, the lower-left corner of cell
/// (0, 0) at (origin_x, origin_y) m.
struct GridGeometry {
  std::int64_t rows = 100;
  std::int64_t cols = 100;
  double resolution = 0.04;
  double origin_x = -2.0;
  double origin_y = -2.0;

  /// Square of side `size` m centred on the origin (eq. 31/32). size / resolution must be a
  /// whole number n of cells to within 1e-6 (floating-point noise is rounded away); the side
  /// is then exactly n * resolution. Throws std::invalid_argument otherwise, or when n reaches
  /// OccupancyGrid::kMaxIndex (a fixed grid is further limited to kMaxCells cells).
  static GridGeometry centred(double size, double resolution);
};

/// Sensor model and growth of a grid.
struct GridOptions {
  double p_occ = 0.6;    ///< P(occupied | hit), in (0.5, 1)
  double p_free = 0.4;   ///< P(occupied | ray passes), in (0, 0.5)
  double clamp = 10.0;   ///< log-odds stay in [-clamp, clamp], > 0
  bool growable = false;  ///< tiled storage that extends to every cell a ray reaches
  /// m, the largest side a growable grid's view may reach; +inf (the default): no limit.
  double max_size = std::numeric_limits<double>::infinity();
  /// The obstacle band (the inverse range sensor model's thickness alpha, Probabilistic
  /// Robotics Table 9.2): a hit at measured range z marks as hits the cells of its ray that lie
  /// within alpha(z) / 2 before it, alpha(z) = band + band_per_m * z. band in m (>= 0),
  /// band_per_m in m per m of range (>= 0); both 0 (the default): the thesis's Algorithm 1,
  /// only the hit's own cell.
  double band = 0.0;
  double band_per_m = 0.0;
  /// Hits win within one scan: a cell that any ray of a scan marks as a hit (its band
  /// included) is not also cleared by the scan's other rays passing through it. false (the
  /// default): Algorithm 1, every ray updates every cell it crosses.
  bool hits_win = false;
  /// Whether these options ask for anything beyond Algorithm 1.
  bool thesis_model() const { return band == 0.0 && band_per_m == 0.0 && !hits_win; }
};

class OccupancyGrid {
 public:
  /// Largest number of cells of a dense buffer or dense copy (2^28, 2 GiB of log-odds).
  static constexpr std::int64_t kMaxCells = std::int64_t(1) << 28;
  /// Points whose cell index lies 2^28 cells or more from the grid's anchor are refused.
  static constexpr std::int64_t kMaxIndex = std::int64_t(1) << 28;
  /// Tiles of a growable grid: kTileSide x kTileSide cells (64 x 64), rows of kTileStride
  /// doubles (one of padding, so that the rows of a tile, and the same cell of different
  /// tiles, do not all fall in the same few cache sets): kTileBytes (32.5 KiB) a tile.
  static constexpr int kTileShift = 6;
  static constexpr std::int64_t kTileSide = std::int64_t(1) << kTileShift;
  static constexpr std::int64_t kTileStride = kTileSide + 1;
  static constexpr std::size_t kTileBytes = static_cast<std::size_t>(kTileSide * kTileStride) * sizeof(double);

  /// Square grid of side `size` m with cells of `resolution` m, centred on the origin
  /// (GridGeometry::centred).
  OccupancyGrid(double size, double resolution, const GridOptions& options = {});
  /// Any geometry; every cell starts at log-odds 0 (p = 0.5). Throws std::invalid_argument
  /// on a bad geometry or options. A growable grid allocates nothing until it is written.
  explicit OccupancyGrid(const GridGeometry& geometry, const GridOptions& options = {});

  /// Algorithm 1 for one scan (with the options' obstacle band and hits-win model when they
  /// ask for it, see GridOptions): `points` are hits in the sensor frame, one per row (m); the
  /// sensor's pose in the map frame places them (eq. 2/3). For each hit in order, the cells of
  /// the Bresenham line from the sensor's cell to the hit's cell, the hit excluded, get
  /// log(p_free / p_occ) (eq. 35) and the hit cell log(p_occ / p_free) (eq. 33), clamped to
  /// [-clamp, clamp] at every addition. Throws std::invalid_argument for non-finite input or
  /// points beyond kMaxIndex, std::length_error when a growable grid's view would exceed
  /// max_size; the grid is left untouched then.
  void insert(const Pose2& pose, const PointsRef& points);

  /// Beams (range m, bearing rad in the sensor frame, eq. 26). A valid return (finite,
  /// 0 < r < max_range) is inserted as a hit; a beam with no return (0, NaN, +inf) or with
  /// r >= max_range clears the cells out to max_range, its last cell included, without a hit.
  /// Negative ranges and non-finite bearings throw std::invalid_argument.
  void insert_ranges(const Pose2& pose, const VectorRef& ranges, const VectorRef& angles, double max_range);

  /// The thesis's attenuation: every cell moves `amount` towards 0 without crossing it.
  /// Cost: the dense buffer, or the allocated tiles.
  void decay(double amount);

  /// Occupancy probability of every cell of the view, p = 1 - 1 / (1 + e^l) (eq. 16): a new
  /// rows() x cols() matrix (8 bytes a cell). Throws std::length_error beyond kMaxCells.
  LogOddsMatrix probability() const;

  /// The cell (view index) holding (x, y) m, or nothing when it lies outside the view.
  std::optional<Cell> cell(double x, double y) const;

  /// The dense buffer of a fixed grid. A growable (tiled) grid has none: these throw
  /// std::logic_error; use dense(), window() and set_window() instead.
  const LogOddsMatrix& log_odds() const;
  LogOddsMatrix& log_odds();
  /// The dense buffer of a fixed grid, shared; nullptr for a growable grid.
  std::shared_ptr<LogOddsMatrix> buffer() const { return data_; }

  /// Copy of the log-odds of the whole view, rows() x cols(), unknown cells 0. Cost: 8 bytes
  /// and one read per cell of the view. Throws std::length_error beyond kMaxCells.
  LogOddsMatrix dense() const { return window(0, 0, rows(), cols()); }
  /// Copy of the log-odds of `rows` x `cols` cells from view cell (i0, j0); cells outside the
  /// view or in no tile are 0. Throws std::invalid_argument for negative sizes, std::length_error
  /// beyond kMaxCells.
  LogOddsMatrix window(std::int64_t i0, std::int64_t j0, std::int64_t rows, std::int64_t cols) const;
  /// window() as probabilities (eq. 16).
  LogOddsMatrix probability_window(std::int64_t i0, std::int64_t j0, std::int64_t rows, std::int64_t cols) const;
  /// Overwrite the cells from view cell (i0, j0) with `values`, which must lie inside the view
  /// and be finite (std::invalid_argument otherwise, nothing written). A growable grid
  /// allocates only the tiles that receive a non-zero value.
  void set_window(std::int64_t i0, std::int64_t j0, const LogOddsMatrix& values);
  /// Smallest box of view cells holding every cell with log-odds != 0: (lo, hi), both
  /// included; nothing when every cell is 0. Cost: one read per stored cell.
  std::optional<std::pair<Cell, Cell>> observed_box() const;

  bool tiled() const { return !data_; }
  /// Number of allocated tiles (0 for a fixed grid).
  std::int64_t tile_count() const { return static_cast<std::int64_t>(tiles_.size()); }
  /// Bytes held by the log-odds: the dense buffer, or the tiles plus their index.
  std::size_t memory_bytes() const;

  std::int64_t rows() const { return hi_.i - lo_.i + 1; }
  std::int64_t cols() const { return hi_.j - lo_.j + 1; }
  double resolution() const { return resolution_; }
  /// Lower-left corner of cell (0, 0), m.
  double origin_x() const { return anchor_x_ + static_cast<double>(lo_.j) * resolution_; }
  double origin_y() const { return anchor_y_ + static_cast<double>(lo_.i) * resolution_; }
  const GridOptions& options() const { return options_; }
  double hit_log_odds() const { return l_occ_; }    ///< log(p_occ / p_free)
  double miss_log_odds() const { return l_free_; }  ///< log(p_free / p_occ)

 private:
  static constexpr std::int64_t kTileCells = kTileSide * kTileStride;  // padding included
  static constexpr std::int64_t kTileMask = kTileSide - 1;
  struct Tile {
    std::array<double, static_cast<std::size_t>(kTileCells)> l{};  // row-major, zero-initialised
  };
  static_assert(sizeof(Tile) == kTileBytes, "a tile is its cells");
  // Global cell index + kMaxIndex is in [0, 2^29): tile keys pack the two tile indices.
  static std::uint64_t tile_key(std::int64_t gi, std::int64_t gj) {
    return (static_cast<std::uint64_t>(gi + kMaxIndex) >> kTileShift) << 32 |
           (static_cast<std::uint64_t>(gj + kMaxIndex) >> kTileShift);
  }
  static std::size_t tile_offset(std::int64_t gi, std::int64_t gj) {
    return static_cast<std::size_t>((gi & kTileMask) * kTileStride + (gj & kTileMask));
  }
  double* tile(std::uint64_t key);                     // allocated on first use
  const double* find_tile(std::uint64_t key) const;  // nullptr when absent

  // Index of the cell holding a coordinate along one axis, counted from the anchor (eq. 32).
  std::int64_t axis_index(double v, double anchor, const char* what) const;
  Cell global_cell(double x, double y, const char* what) const;
  // Make a growable grid's view hold every cell of [lo, hi] (global indices), or throw
  // before changing anything.
  void reserve(Cell lo, Cell hi);
  void check_window(std::int64_t rows, std::int64_t cols) const;
  // Rays from the sensor's cell to each endpoint, in order; `hit[k]` says whether endpoint k
  // is a hit (eq. 33) or the end of a free beam (eq. 35 on all its cells).
  void cast(Cell sensor, const std::vector<Cell>& ends, const std::vector<char>& hit);
  // The obstacle band and hits-win model (options band, band_per_m, hits_win): `band[k]` is
  // the number of cells before endpoint k that are hits with it (0 for a free beam). Hits
  // first (every band cell of every hit ray gets l_occ, once per ray), then the rays' other
  // cells get l_free, those marked as hits of this scan skipped when hits_win.
  void cast_band(Cell sensor, const std::vector<Cell>& ends, const std::vector<char>& hit,
                 const std::vector<std::int64_t>& band);
  // Cells of the band of a hit at measured range `range` (m), its ray from cell `sensor` to
  // cell `end`: the steps of the ray within alpha(range) / 2 before `end`.
  std::int64_t band_cells(Cell sensor, Cell end, double range) const;

  double resolution_;
  GridOptions options_;
  double l_occ_, l_free_;
  // World position of the corner of global cell (0, 0); view cell (i, j) is global
  // (i + lo_.i, j + lo_.j). The view [lo_, hi_] only ever widens, by whole cells.
  double anchor_x_, anchor_y_;
  Cell lo_, hi_;
  std::shared_ptr<LogOddsMatrix> data_;  // fixed grid: the dense buffer, view = buffer
  std::unordered_map<std::uint64_t, std::unique_ptr<Tile>> tiles_;  // growable grid
  std::vector<std::uint8_t> marks_;  // cast_band: the scan's hit cells (all 0 between scans)
};

}  // namespace lidarmap
