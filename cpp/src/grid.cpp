#include "lidarmap/grid.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unordered_set>

// a * b - c * d + e is rounded after every operation, as Python evaluates the thesis's
// transform, so that both place a point in the same cell: no fused multiply-add (GCC does not
// contract in ISO C++ mode; Clang needs telling).
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

namespace lidarmap {

namespace {

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void check_options(const GridOptions& o) {
  if (!(o.p_occ > 0.5 && o.p_occ < 1.0))
    throw std::invalid_argument("p_occ must be in (0.5, 1), got " + fmt(o.p_occ));
  if (!(o.p_free > 0.0 && o.p_free < 0.5))
    throw std::invalid_argument("p_free must be in (0, 0.5), got " + fmt(o.p_free));
  if (!(o.clamp > 0.0) || !std::isfinite(o.clamp))
    throw std::invalid_argument("clamp must be positive and finite, got " + fmt(o.clamp));
  if (!(o.band >= 0.0) || !std::isfinite(o.band))
    throw std::invalid_argument("band must be >= 0 and finite (m), got " + fmt(o.band));
  if (!(o.band_per_m >= 0.0) || !std::isfinite(o.band_per_m))
    throw std::invalid_argument("band_per_m must be >= 0 and finite (m per m of range), got " + fmt(o.band_per_m));
  if (o.growable && !(o.max_size > 0.0))
    throw std::invalid_argument("max_size must be positive (m; +inf for no limit), got " + fmt(o.max_size));
}

void check_resolution(double resolution) {
  if (!(resolution > 0.0) || !std::isfinite(resolution))
    throw std::invalid_argument("resolution must be positive and finite (m), got " + fmt(resolution));
}

// Eq. 16.
inline double probability_of(double l) { return 1.0 - 1.0 / (1.0 + std::exp(l)); }

// The tiles under a scan's box [lo, hi] (global cells) of a growable grid, found through a
// directory of those under the box (one pointer a tile, filled from the grid's index on
// first use), or -- when `use` is false, or the box spans more than kDirectory tiles (a stray
// far hit) -- through the index itself. `tile_of(key)` is the grid's tile lookup.
// Coordinates: global cell + kMaxIndex, in [0, 2^29).
template <class TileOf>
class TileDirectory {
 public:
  static constexpr std::int64_t kDirectory = std::int64_t(1) << 16;

  TileDirectory(Cell lo, Cell hi, bool use, TileOf tile_of)
      : t_i0_((lo.i + G::kMaxIndex) >> G::kTileShift),
        t_j0_((lo.j + G::kMaxIndex) >> G::kTileShift),
        n_tj_(((hi.j + G::kMaxIndex) >> G::kTileShift) - t_j0_ + 1),
        tile_of_(tile_of) {
    const std::int64_t n_ti = ((hi.i + G::kMaxIndex) >> G::kTileShift) - t_i0_ + 1;
    if (use && n_ti <= kDirectory / n_tj_) directory_.assign(static_cast<std::size_t>(n_ti * n_tj_), nullptr);
  }

  // The address of the cell (ui, uj).
  double* cell(std::int64_t ui, std::int64_t uj) {
    const std::int64_t ti = ui >> G::kTileShift, tj = uj >> G::kTileShift;
    const std::uint64_t key = static_cast<std::uint64_t>(ti) << 32 | static_cast<std::uint64_t>(tj);
    double* t;
    if (!directory_.empty()) {
      double*& d = directory_[static_cast<std::size_t>((ti - t_i0_) * n_tj_ + (tj - t_j0_))];
      if (!d) d = tile_of_(key);
      t = d;
    } else {
      t = tile_of_(key);
    }
    return t + (ui & kMask) * G::kTileStride + (uj & kMask);
  }

 private:
  using G = OccupancyGrid;
  static constexpr std::int64_t kMask = G::kTileSide - 1;
  std::int64_t t_i0_, t_j0_, n_tj_;
  TileOf tile_of_;
  std::vector<double*> directory_;
};

template <class TileOf>
TileDirectory<TileOf> tile_directory(Cell lo, Cell hi, bool use, TileOf tile_of) {
  return TileDirectory<TileOf>(lo, hi, use, tile_of);
}

}  // namespace

std::vector<Cell> bresenham_line(Cell a, Cell b) {
  std::vector<Cell> out;
  const auto span = std::max(std::abs(b.i - a.i), std::abs(b.j - a.j));
  constexpr std::int64_t kAll = std::int64_t(1) << 30;
  out.reserve(static_cast<std::size_t>(span) + 1);
  // The whole line lies in a box containing both endpoints: clipping to it keeps every cell.
  const Cell lo{std::min(a.i, b.i), std::min(a.j, b.j)};
  for_each_cell_clipped(Cell{a.i - lo.i, a.j - lo.j}, Cell{b.i - lo.i, b.j - lo.j}, kAll, kAll,
                        [&](std::int64_t i, std::int64_t j, bool) { out.push_back({i + lo.i, j + lo.j}); });
  return out;
}

GridGeometry GridGeometry::centred(double size, double resolution) {
  if (!(size > 0.0) || !std::isfinite(size))
    throw std::invalid_argument("size must be positive and finite (m), got " + fmt(size));
  check_resolution(resolution);
  // Eq. 31: the number of cells along a side.
  const double ratio = size / resolution;
  const double n = std::round(ratio);
  if (n < 1.0 || std::abs(ratio - n) > 1e-6 * std::max(1.0, n))
    throw std::invalid_argument("size must be a whole number of cells: size / resolution = " + fmt(ratio) +
                                "; try size = " + fmt(std::max(1.0, n) * resolution));
  if (n >= static_cast<double>(OccupancyGrid::kMaxIndex))
    throw std::invalid_argument("a grid of " + fmt(n) + " x " + fmt(n) + " cells is too large (fewer than " +
                                std::to_string(OccupancyGrid::kMaxIndex) + " cells a side)");
  // Eq. 32: centred on the origin; x - (-S/2) is exactly x + S/2.
  const double half = 0.5 * (n * resolution);
  return {static_cast<std::int64_t>(n), static_cast<std::int64_t>(n), resolution, -half, -half};
}

OccupancyGrid::OccupancyGrid(double size, double resolution, const GridOptions& options)
    : OccupancyGrid(GridGeometry::centred(size, resolution), options) {}

OccupancyGrid::OccupancyGrid(const GridGeometry& g, const GridOptions& options)
    : resolution_(g.resolution), options_(options), anchor_x_(g.origin_x), anchor_y_(g.origin_y) {
  check_resolution(g.resolution);
  check_options(options);
  if (g.rows < 1 || g.cols < 1 || g.rows >= kMaxIndex || g.cols >= kMaxIndex)
    throw std::invalid_argument("a grid needs 1 to " + std::to_string(kMaxIndex - 1) + " rows and columns, got " +
                                std::to_string(g.rows) + " x " + std::to_string(g.cols));
  if (!options.growable && g.rows > kMaxCells / g.cols)
    throw std::invalid_argument("a fixed grid of " + std::to_string(g.rows) + " x " + std::to_string(g.cols) +
                                " cells is too large (at most " + std::to_string(kMaxCells) +
                                " cells; a growable grid, tiled, has no such limit)");
  if (!std::isfinite(g.origin_x) || !std::isfinite(g.origin_y))
    throw std::invalid_argument("origin must be finite (m)");
  const double side = static_cast<double>(std::max(g.rows, g.cols)) * g.resolution;
  if (options.growable && side > options.max_size * (1 + 1e-9))
    throw std::invalid_argument("max_size (" + fmt(options.max_size) + " m) is smaller than the grid (" +
                                fmt(side) + " m)");
  // Eq. 33/35 increments, computed as the thesis computed them.
  l_occ_ = std::log(options.p_occ / options.p_free);
  l_free_ = std::log(options.p_free / options.p_occ);
  lo_ = {0, 0};
  hi_ = {g.rows - 1, g.cols - 1};
  if (!options.growable)
    data_ = std::make_shared<LogOddsMatrix>(LogOddsMatrix::Zero(g.rows, g.cols));  // p = 0.5 everywhere
}

const LogOddsMatrix& OccupancyGrid::log_odds() const {
  if (!data_)
    throw std::logic_error("a growable grid is tiled and has no dense buffer: use dense(), window() or set_window()");
  return *data_;
}

LogOddsMatrix& OccupancyGrid::log_odds() {
  if (!data_)
    throw std::logic_error("a growable grid is tiled and has no dense buffer: use dense(), window() or set_window()");
  return *data_;
}

std::size_t OccupancyGrid::memory_bytes() const {
  if (data_) return static_cast<std::size_t>(data_->size()) * sizeof(double);
  // Each tile, its map node (key, pointer, next) and bucket.
  const std::size_t node = sizeof(std::uint64_t) + 2 * sizeof(void*) + sizeof(std::size_t);
  return tiles_.size() * (kTileBytes + node) + tiles_.bucket_count() * sizeof(void*);
}

double* OccupancyGrid::tile(std::uint64_t key) {
  auto& t = tiles_[key];
  if (!t) t = std::make_unique<Tile>();  // all zero: p = 0.5
  return t->l.data();
}

const double* OccupancyGrid::find_tile(std::uint64_t key) const {
  const auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : it->second->l.data();
}

std::int64_t OccupancyGrid::axis_index(double v, double anchor, const char* what) const {
  // Eq. 32: floor((v + S/2) / c), the anchor being -S/2 for a centred grid.
  const double k = std::floor((v - anchor) / resolution_);
  if (!(std::abs(k) < static_cast<double>(kMaxIndex)))
    throw std::invalid_argument(std::string(what) + " at " + fmt(v) + " m is not finite or lies too far from the grid (" +
                                std::to_string(kMaxIndex) + " cells or more)");
  return static_cast<std::int64_t>(k);
}

Cell OccupancyGrid::global_cell(double x, double y, const char* what) const {
  return {axis_index(y, anchor_y_, what), axis_index(x, anchor_x_, what)};
}

std::optional<Cell> OccupancyGrid::cell(double x, double y) const {
  if (!std::isfinite(x) || !std::isfinite(y)) return std::nullopt;
  const double gi = std::floor((y - anchor_y_) / resolution_) - static_cast<double>(lo_.i);
  const double gj = std::floor((x - anchor_x_) / resolution_) - static_cast<double>(lo_.j);
  if (gi < 0 || gj < 0 || gi >= static_cast<double>(rows()) || gj >= static_cast<double>(cols()))
    return std::nullopt;
  return Cell{static_cast<std::int64_t>(gi), static_cast<std::int64_t>(gj)};
}

void OccupancyGrid::reserve(Cell lo, Cell hi) {
  if (data_) return;  // a fixed grid clips its rays instead
  const Cell nlo{std::min(lo_.i, lo.i), std::min(lo_.j, lo.j)};
  const Cell nhi{std::max(hi_.i, hi.i), std::max(hi_.j, hi.j)};
  const std::int64_t h = nhi.i - nlo.i + 1, w = nhi.j - nlo.j + 1;
  if (std::isfinite(options_.max_size)) {
    const double max_side = std::floor(options_.max_size / resolution_ + 1e-9);
    if (static_cast<double>(std::max(h, w)) > max_side)
      throw std::length_error("the growable grid would need " + fmt(static_cast<double>(w) * resolution_) + " m x " +
                              fmt(static_cast<double>(h) * resolution_) + " m, beyond max_size = " +
                              fmt(options_.max_size) + " m; raise max_size (or leave it unlimited) or start a new map");
  }
  lo_ = nlo;
  hi_ = nhi;
}

void OccupancyGrid::cast(Cell sensor, const std::vector<Cell>& ends, const std::vector<char>& hit) {
  const double lim = options_.clamp, l_occ = l_occ_, l_free = l_free_;
  if (data_) {  // fixed: the dense buffer, rays clipped to it
    const Cell s{sensor.i - lo_.i, sensor.j - lo_.j};
    const std::int64_t R = rows(), C = cols();
    double* const buf = data_->data();
    auto add = [buf, C, lim](std::int64_t i, std::int64_t j, double delta) {
      double& l = buf[i * C + j];
      l = std::max(-lim, std::min(lim, l + delta));  // clamped at every addition
    };
    // A ray whose both ends lie in the buffer (most of them) is walked with the package's
    // loop and a pointer, no clipping; the others are clipped in closed form.
    const bool sensor_inside = s.i >= 0 && s.i < R && s.j >= 0 && s.j < C;
    auto walk = [&](const Cell& e, double last_delta) {
      const std::int64_t di = e.i - s.i, dj = e.j - s.j;
      const bool major_i = (di < 0 ? -di : di) > (dj < 0 ? -dj : dj);
      const std::int64_t si = di > 0 ? 1 : -1, sj = dj > 0 ? 1 : -1;
      const std::int64_t dx = major_i ? si * di : sj * dj, dy = major_i ? sj * dj : si * di;
      const std::int64_t pm = major_i ? si * C : sj, pn = major_i ? sj : si * C;  // pointer steps
      double* p = buf + s.i * C + s.j;
      std::int64_t D = 2 * dy - dx;
      for (std::int64_t x = 0; x < dx; ++x) {
        *p = std::max(-lim, std::min(lim, *p + l_free));  // eq. 35, clamped at every addition
        p += pm;
        if (D >= 0) {
          p += pn;
          D -= 2 * dx;
        }
        D += 2 * dy;
      }
      *p = std::max(-lim, std::min(lim, *p + last_delta));
    };
    for (std::size_t k = 0; k < ends.size(); ++k) {
      const Cell e{ends[k].i - lo_.i, ends[k].j - lo_.j};
      if (sensor_inside && e.i >= 0 && e.i < R && e.j >= 0 && e.j < C) {
        walk(e, hit[k] ? l_occ : l_free);
      } else if (hit[k]) {
        for_each_cell_clipped(s, e, R, C, [&](std::int64_t i, std::int64_t j, bool last) {
          add(i, j, last ? l_occ : l_free);  // eq. 33 on the hit cell, eq. 35 on the cells before it
        });
      } else {
        for_each_cell_clipped(s, e, R, C, [&](std::int64_t i, std::int64_t j, bool) { add(i, j, l_free); });
      }
    }
    return;
  }
  if (ends.empty()) return;
  Cell lo = sensor, hi = sensor;
  for (const Cell& e : ends) {
    lo = {std::min(lo.i, e.i), std::min(lo.j, e.j)};
    hi = {std::max(hi.i, e.i), std::max(hi.j, e.j)};
  }
  reserve(lo, hi);  // every cell of a ray lies in the box of its endpoints: nothing is clipped
  // Tiled. The scan's box holds every ray whole, so no clipping: each ray is walked with the
  // package's loop from its first cell (for_each_cell_clipped's with x_lo = 0, no division),
  // a pointer stepping through the current tile; only when a step leaves the tile is the
  // next one looked up (TileDirectory). Coordinates: global cell + kMaxIndex, in [0, 2^29).
  auto tiles = tile_directory(lo, hi, true, [this](std::uint64_t key) { return tile(key); });
  auto cell_at = [&tiles](std::int64_t ui, std::int64_t uj) { return tiles.cell(ui, uj); };
  const std::int64_t ai = sensor.i + kMaxIndex, aj = sensor.j + kMaxIndex;
  for (std::size_t k = 0; k < ends.size(); ++k) {
    const std::int64_t di = ends[k].i + kMaxIndex - ai, dj = ends[k].j + kMaxIndex - aj;
    // As for_each_cell_clipped: the major axis (the larger |delta|, j on a tie) steps every
    // cell, the minor one when D >= 0.
    const bool major_i = (di < 0 ? -di : di) > (dj < 0 ? -dj : dj);
    const std::int64_t si = di > 0 ? 1 : -1, sj = dj > 0 ? 1 : -1;
    const std::int64_t dx = major_i ? si * di : sj * dj, dy = major_i ? sj * dj : si * di;
    const std::int64_t sm = major_i ? si : sj, sn = major_i ? sj : si;
    const std::int64_t pm = major_i ? sm * kTileStride : sm, pn = major_i ? sn : sn * kTileStride;  // pointer steps
    const double last_delta = hit[k] ? l_occ : l_free;  // eq. 33 on a hit, eq. 35 on a free beam's end
    // The walk: an inner loop over the cells of one tile, with nothing but the cell update
    // and the package's stepping; the outer loop moves to the next tile.
    const std::int64_t am = major_i ? ai : aj, an = major_i ? aj : ai;
    std::int64_t bm = am & ~kTileMask, bn = an & ~kTileMask;  // the tile's corner, major / minor
    std::int64_t lm = am - bm, ln = an - bn;                   // the cell within it
    double* p = cell_at(ai, aj);
    std::int64_t D = 2 * dy - dx, x = 0;
    for (;;) {
      for (;;) {
        const bool last = x == dx;
        *p = std::max(-lim, std::min(lim, *p + (last ? last_delta : l_free)));  // clamped at every addition
        if (last) goto next_ray;
        ++x;
        lm += sm;
        std::int64_t step = pm;
        if (D >= 0) {
          ln += sn;
          step += pn;
          D -= 2 * dx;
        }
        D += 2 * dy;
        if ((static_cast<std::uint64_t>(lm) | static_cast<std::uint64_t>(ln)) >= static_cast<std::uint64_t>(kTileSide))
          break;  // the next cell lies in another tile
        p += step;
      }
      const std::int64_t um = bm + lm, un = bn + ln;
      p = major_i ? cell_at(um, un) : cell_at(un, um);
      bm = um & ~kTileMask;
      bn = un & ~kTileMask;
      lm = um - bm;
      ln = un - bn;
    }
  next_ray:;
  }
}

std::int64_t OccupancyGrid::band_cells(Cell sensor, Cell end, double range) const {
  const double alpha = options_.band + options_.band_per_m * range;
  if (!(alpha > 0.0)) return 0;
  const std::int64_t di = end.i - sensor.i, dj = end.j - sensor.j;
  const std::int64_t dx = std::max(std::llabs(di), std::llabs(dj));
  if (dx == 0) return 0;
  // A step of the line covers hypot(di, dj) / dx cell sides along the ray.
  const double step =
      resolution_ * std::hypot(static_cast<double>(di), static_cast<double>(dj)) / static_cast<double>(dx);
  const double n = std::floor(0.5 * alpha / step + 1e-9);
  return n >= static_cast<double>(dx) ? dx : static_cast<std::int64_t>(n);
}

void OccupancyGrid::cast_band(Cell sensor, const std::vector<Cell>& ends, const std::vector<char>& hit,
                              const std::vector<std::int64_t>& band) {
  if (ends.empty()) return;
  const double lim = options_.clamp, l_occ = l_occ_, l_free = l_free_;
  // The scan's box (global cells): it holds every ray whole. A fixed grid clips it to the view.
  Cell lo = sensor, hi = sensor;
  for (const Cell& e : ends) {
    lo = {std::min(lo.i, e.i), std::min(lo.j, e.j)};
    hi = {std::max(hi.i, e.i), std::max(hi.j, e.j)};
  }
  if (data_) {
    lo = {std::max(lo.i, lo_.i), std::max(lo.j, lo_.j)};
    hi = {std::min(hi.i, hi_.i), std::min(hi.j, hi_.j)};
    if (lo.i > hi.i || lo.j > hi.j) return;  // no ray crosses the grid
  } else {
    reserve(lo, hi);
  }
  const std::int64_t H = hi.i - lo.i + 1, W = hi.j - lo.j + 1;
  // The cell (box coordinates) of every storage: the dense buffer, or the tiles through a
  // directory of those under the box (one pointer a tile), as cast() finds them.
  const std::int64_t C = cols();
  double* const buf = data_ ? data_->data() : nullptr;
  auto tiles = tile_directory(lo, hi, !data_, [this](std::uint64_t key) { return tile(key); });
  auto tiled_at = [&](std::int64_t i, std::int64_t j) -> double* {
    return tiles.cell(i + lo.i + kMaxIndex, j + lo.j + kMaxIndex);
  };
  // The scan's hit cells: one byte a cell of the box's rows (a fixed grid's whole rows, so
  // that a cell's mark and its log-odds share one offset), cleared again after the scan; or a
  // set of cells for a box beyond kMarkCells (a stray far hit).
  constexpr std::int64_t kMarkCells = std::int64_t(1) << 24;
  const bool win = options_.hits_win;
  const std::int64_t ms = buf ? C : W, mj = buf ? lo.j - lo_.j : 0;  // mark key = i * ms + j + mj
  const bool dense_marks = win && H <= kMarkCells / ms;
  std::unordered_set<std::int64_t> sparse_marks;
  std::vector<std::int64_t> marked;
  if (win) marked.reserve(ends.size() * 4);
  if (dense_marks && marks_.size() < static_cast<std::size_t>(H * ms))
    marks_.resize(static_cast<std::size_t>(H * ms), 0);
  std::uint8_t* const marks = marks_.data();
  const Cell s{sensor.i - lo.i, sensor.j - lo.j};
  auto update = [lim](double* p, double delta) { *p = std::max(-lim, std::min(lim, *p + delta)); };
  auto mark = [&](std::int64_t key) {
    if (dense_marks) {
      if (!marks[key]) {
        marks[key] = 1;
        marked.push_back(key);
      }
    } else {
      sparse_marks.insert(key);
    }
  };
  // Steps x0..x1 of the line from s to e, both in the box: visit(i * stride + j), the offset
  // stepped as the package's loop steps (no clipping, one division a ray).
  auto steps_inside = [&s](const Cell& e, std::int64_t x0, std::int64_t x1, std::int64_t stride, auto&& visit) {
    const std::int64_t di = e.i - s.i, dj = e.j - s.j;
    const bool major_i = (di < 0 ? -di : di) > (dj < 0 ? -dj : dj);
    const std::int64_t si = di > 0 ? 1 : -1, sj = dj > 0 ? 1 : -1;
    const std::int64_t dx = major_i ? si * di : sj * dj, dy = major_i ? sj * dj : si * di;
    const std::int64_t pm = major_i ? si * stride : sj, pn = major_i ? sj : si * stride;
    std::int64_t y = x0 > 0 ? detail::floor_div(2 * x0 * dy + dx, 2 * dx) : 0;
    std::int64_t D = 2 * dy * (x0 + 1) - dx - 2 * dx * y;
    std::int64_t off = s.i * stride + s.j + x0 * pm + y * pn;
    for (std::int64_t x = x0; x <= x1; ++x) {
      visit(off);
      off += pm;
      if (D >= 0) {
        off += pn;
        D -= 2 * dx;
      }
      D += 2 * dy;
    }
  };
  const bool sensor_inside = s.i >= 0 && s.i < H && s.j >= 0 && s.j < W;
  auto passes = [&](auto&& at) {
    // Hits: the band of every hit ray, its endpoint included.
    for (std::size_t k = 0; k < ends.size(); ++k) {
      if (!hit[k]) continue;
      const Cell e{ends[k].i - lo.i, ends[k].j - lo.j};
      const std::int64_t dx = std::max(std::llabs(e.i - s.i), std::llabs(e.j - s.j));
      if (buf && sensor_inside && e.i >= 0 && e.i < H && e.j >= 0 && e.j < W) {
        double* const base = buf + (lo.i - lo_.i) * C + (lo.j - lo_.j);
        steps_inside(e, dx - band[k], dx, C, [&](std::int64_t off) {
          update(base + off, l_occ);
          if (win) mark(off + mj);  // i * C + j + mj
        });
        continue;
      }
      for_each_step_clipped(s, e, H, W, dx - band[k], dx, [&](std::int64_t i, std::int64_t j, std::int64_t) {
        update(at(i, j), l_occ);
        if (win) mark(i * ms + j + mj);
      });
    }
    // Misses: the other cells of every ray (all of a free beam's), the scan's hits skipped when
    // they win.
    for (std::size_t k = 0; k < ends.size(); ++k) {
      const Cell e{ends[k].i - lo.i, ends[k].j - lo.j};
      const std::int64_t dx = std::max(std::llabs(e.i - s.i), std::llabs(e.j - s.j));
      const std::int64_t last = hit[k] ? dx - band[k] - 1 : dx;
      if (last < 0) continue;
      if (buf && sensor_inside && e.i >= 0 && e.i < H && e.j >= 0 && e.j < W && (!win || dense_marks)) {
        // A fixed grid's ray inside the box (most of them): one offset into the buffer and the marks.
        double* const base = buf + (lo.i - lo_.i) * C + (lo.j - lo_.j);
        if (win) {
          std::uint8_t* const mbase = marks + mj;
          steps_inside(e, 0, last, C, [&](std::int64_t off) {
            if (!mbase[off]) update(base + off, l_free);
          });
        } else {
          steps_inside(e, 0, last, C, [&](std::int64_t off) { update(base + off, l_free); });
        }
      } else if (!win) {
        for_each_step_clipped(s, e, H, W, 0, last,
                              [&](std::int64_t i, std::int64_t j, std::int64_t) { update(at(i, j), l_free); });
      } else if (dense_marks) {
        for_each_step_clipped(s, e, H, W, 0, last, [&](std::int64_t i, std::int64_t j, std::int64_t) {
          if (!marks[i * ms + j + mj]) update(at(i, j), l_free);
        });
      } else {
        for_each_step_clipped(s, e, H, W, 0, last, [&](std::int64_t i, std::int64_t j, std::int64_t) {
          if (!sparse_marks.count(i * ms + j + mj)) update(at(i, j), l_free);
        });
      }
    }
  };
  if (buf) {
    double* const base = buf + (lo.i - lo_.i) * C + (lo.j - lo_.j);  // box cell (0, 0)
    passes([base, C](std::int64_t i, std::int64_t j) { return base + i * C + j; });
  } else {
    passes(tiled_at);
  }
  for (const std::int64_t key : marked) marks_[static_cast<std::size_t>(key)] = 0;
}

void OccupancyGrid::insert(const Pose2& pose, const PointsRef& points) {
  const Cell sensor = global_cell(pose.x, pose.y, "pose: the sensor position");
  if (!std::isfinite(pose.theta)) throw std::invalid_argument("pose: theta must be finite (rad)");
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  std::vector<Cell> ends(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index k = 0; k < points.rows(); ++k) {
    const double xr = points(k, 0), yr = points(k, 1);
    // Eq. 2/3: sensor frame to map frame.
    const double xw = xr * c - yr * s + pose.x;
    const double yw = xr * s + yr * c + pose.y;
    ends[static_cast<std::size_t>(k)] = global_cell(xw, yw, "points: a hit");
  }
  const std::vector<char> hit(ends.size(), 1);
  if (options_.thesis_model()) return cast(sensor, ends, hit);
  std::vector<std::int64_t> band(ends.size());
  for (std::size_t k = 0; k < ends.size(); ++k) {
    const auto r = static_cast<Eigen::Index>(k);
    band[k] = band_cells(sensor, ends[k], std::hypot(points(r, 0), points(r, 1)));
  }
  cast_band(sensor, ends, hit, band);
}

void OccupancyGrid::insert_ranges(const Pose2& pose, const VectorRef& ranges, const VectorRef& angles,
                                  double max_range) {
  if (ranges.size() != angles.size())
    throw std::invalid_argument("ranges and angles must have the same length, got " +
                                std::to_string(ranges.size()) + " and " + std::to_string(angles.size()));
  if (!(max_range > 0.0) || !std::isfinite(max_range))
    throw std::invalid_argument("max_range must be positive and finite (m), got " + fmt(max_range));
  const Cell sensor = global_cell(pose.x, pose.y, "pose: the sensor position");
  if (!std::isfinite(pose.theta)) throw std::invalid_argument("pose: theta must be finite (rad)");
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  std::vector<Cell> ends(static_cast<std::size_t>(ranges.size()));
  std::vector<char> hit(ends.size());
  std::vector<double> ranges_used(ends.size());
  for (Eigen::Index k = 0; k < ranges.size(); ++k) {
    const double a = angles[k];
    double r = ranges[k];
    if (!std::isfinite(a)) throw std::invalid_argument("angles must be finite (rad)");
    if (r < 0.0) throw std::invalid_argument("ranges must be >= 0 (m; 0, NaN or inf mean no return), got " + fmt(r));
    const bool is_hit = std::isfinite(r) && r > 0.0 && r < max_range;
    if (!is_hit) r = max_range;
    // Eq. 26 then eq. 2/3.
    const double xr = r * std::cos(a), yr = r * std::sin(a);
    const double xw = xr * c - yr * s + pose.x;
    const double yw = xr * s + yr * c + pose.y;
    ends[static_cast<std::size_t>(k)] = global_cell(xw, yw, "ranges: a beam's end");
    hit[static_cast<std::size_t>(k)] = is_hit;
    ranges_used[static_cast<std::size_t>(k)] = r;
  }
  if (options_.thesis_model()) return cast(sensor, ends, hit);
  std::vector<std::int64_t> band(ends.size(), 0);
  for (std::size_t k = 0; k < ends.size(); ++k)
    if (hit[k]) band[k] = band_cells(sensor, ends[k], ranges_used[k]);
  cast_band(sensor, ends, hit, band);
}

void OccupancyGrid::decay(double amount) {
  if (!(amount >= 0.0) || !std::isfinite(amount))
    throw std::invalid_argument("amount must be >= 0 and finite, got " + fmt(amount));
  // The thesis's attenuation: l > 0 -> max(0, l - a); l < 0 -> min(0, l + a).
  auto attenuate = [amount](double* p, std::int64_t n) {
    for (std::int64_t k = 0; k < n; ++k) {
      const double l = p[k];
      p[k] = l > 0.0 ? std::max(0.0, l - amount) : (l < 0.0 ? std::min(0.0, l + amount) : l);
    }
  };
  if (data_) {
    attenuate(data_->data(), data_->size());
  } else {
    for (auto& kv : tiles_) attenuate(kv.second->l.data(), kTileCells);
  }
}

void OccupancyGrid::check_window(std::int64_t rows, std::int64_t cols) const {
  if (rows < 0 || cols < 0)
    throw std::invalid_argument("a window needs rows >= 0 and cols >= 0, got " + std::to_string(rows) + " x " +
                                std::to_string(cols));
  if (cols > 0 && rows > kMaxCells / cols)
    throw std::length_error("a dense copy of " + std::to_string(rows) + " x " + std::to_string(cols) +
                            " cells is beyond " + std::to_string(kMaxCells) +
                            " cells (2 GiB): read the map by windows (window(), or save() which streams)");
}

LogOddsMatrix OccupancyGrid::window(std::int64_t i0, std::int64_t j0, std::int64_t rows, std::int64_t cols) const {
  check_window(rows, cols);
  if (std::llabs(i0) >= kMaxIndex || std::llabs(j0) >= kMaxIndex)
    throw std::invalid_argument("a window must start fewer than " + std::to_string(kMaxIndex) +
                                " cells from the view, got (" + std::to_string(i0) + ", " + std::to_string(j0) + ")");
  LogOddsMatrix out = LogOddsMatrix::Zero(rows, cols);
  // The part of the window inside the view, in global cells.
  const std::int64_t gi0 = std::max(i0 + lo_.i, lo_.i), gi1 = std::min(i0 + rows - 1 + lo_.i, hi_.i);
  const std::int64_t gj0 = std::max(j0 + lo_.j, lo_.j), gj1 = std::min(j0 + cols - 1 + lo_.j, hi_.j);
  if (gi0 > gi1 || gj0 > gj1) return out;
  if (data_) {
    out.block(gi0 - lo_.i - i0, gj0 - lo_.j - j0, gi1 - gi0 + 1, gj1 - gj0 + 1) =
        data_->block(gi0 - lo_.i, gj0 - lo_.j, gi1 - gi0 + 1, gj1 - gj0 + 1);
    return out;
  }
  // Tile by tile: rows of a tile are contiguous runs of cells.
  const std::int64_t oi = i0 + lo_.i, oj = j0 + lo_.j;  // global cell of out(0, 0)
  for (std::int64_t ti = gi0 & ~kTileMask; ti <= gi1; ti += kTileSide) {
    for (std::int64_t tj = gj0 & ~kTileMask; tj <= gj1; tj += kTileSide) {
      const double* t = find_tile(tile_key(ti, tj));
      if (!t) continue;
      const std::int64_t r0 = std::max(ti, gi0), r1 = std::min(ti + kTileSide - 1, gi1);
      const std::int64_t c0 = std::max(tj, gj0), c1 = std::min(tj + kTileSide - 1, gj1);
      for (std::int64_t gi = r0; gi <= r1; ++gi)
        std::copy(t + tile_offset(gi, c0), t + tile_offset(gi, c0) + (c1 - c0 + 1), &out(gi - oi, c0 - oj));
    }
  }
  return out;
}

LogOddsMatrix OccupancyGrid::probability_window(std::int64_t i0, std::int64_t j0, std::int64_t rows,
                                                std::int64_t cols) const {
  LogOddsMatrix w = window(i0, j0, rows, cols);
  w = w.unaryExpr([](double l) { return probability_of(l); });
  return w;
}

void OccupancyGrid::set_window(std::int64_t i0, std::int64_t j0, const LogOddsMatrix& values) {
  const std::int64_t n = values.rows(), m = values.cols();
  if (i0 < 0 || j0 < 0 || n > rows() - i0 || m > cols() - j0)
    throw std::invalid_argument("values (" + std::to_string(n) + " x " + std::to_string(m) + " from cell (" +
                                std::to_string(i0) + ", " + std::to_string(j0) + ")) must lie inside the grid's " +
                                std::to_string(rows()) + " x " + std::to_string(cols()) + " cells");
  if (!values.allFinite()) throw std::invalid_argument("values must be finite log-odds");
  if (data_) {
    data_->block(i0, j0, n, m) = values;
    return;
  }
  const std::int64_t oi = i0 + lo_.i, oj = j0 + lo_.j;  // global cell of values(0, 0)
  for (std::int64_t ti = oi & ~kTileMask; ti < oi + n; ti += kTileSide) {
    for (std::int64_t tj = oj & ~kTileMask; tj < oj + m; tj += kTileSide) {
      const std::int64_t r0 = std::max(ti, oi), r1 = std::min(ti + kTileSide, oi + n) - 1;
      const std::int64_t c0 = std::max(tj, oj), c1 = std::min(tj + kTileSide, oj + m) - 1;
      const auto part = values.block(r0 - oi, c0 - oj, r1 - r0 + 1, c1 - c0 + 1);
      const std::uint64_t key = tile_key(ti, tj);
      if (tiles_.find(key) == tiles_.end() && (part.array() == 0.0).all())
        continue;  // zeros into a tile that does not exist: nothing to store
      double* const t = tile(key);
      for (std::int64_t gi = r0; gi <= r1; ++gi)
        for (std::int64_t gj = c0; gj <= c1; ++gj) t[tile_offset(gi, gj)] = values(gi - oi, gj - oj);
    }
  }
}

std::optional<std::pair<Cell, Cell>> OccupancyGrid::observed_box() const {
  Cell lo{std::numeric_limits<std::int64_t>::max(), std::numeric_limits<std::int64_t>::max()};
  Cell hi{std::numeric_limits<std::int64_t>::min(), std::numeric_limits<std::int64_t>::min()};
  auto see = [&](std::int64_t i, std::int64_t j) {  // view cell
    lo = {std::min(lo.i, i), std::min(lo.j, j)};
    hi = {std::max(hi.i, i), std::max(hi.j, j)};
  };
  if (data_) {
    for (std::int64_t i = 0; i < data_->rows(); ++i)
      for (std::int64_t j = 0; j < data_->cols(); ++j)
        if ((*data_)(i, j) != 0.0) see(i, j);
  } else {
    for (const auto& kv : tiles_) {
      const double* t = kv.second->l.data();
      const std::int64_t ti = static_cast<std::int64_t>(kv.first >> 32) * kTileSide - kMaxIndex;
      const std::int64_t tj = static_cast<std::int64_t>(kv.first & 0xffffffffu) * kTileSide - kMaxIndex;
      for (std::int64_t a = 0; a < kTileSide; ++a)
        for (std::int64_t b = 0; b < kTileSide; ++b)
          if (t[a * kTileStride + b] != 0.0) see(ti + a - lo_.i, tj + b - lo_.j);
    }
  }
  if (lo.i > hi.i) return std::nullopt;
  return std::make_pair(lo, hi);
}

LogOddsMatrix OccupancyGrid::probability() const {
  // Eq. 16: p = 1 - 1 / (1 + e^l).
  if (data_) return data_->unaryExpr([](double l) { return probability_of(l); });
  return probability_window(0, 0, rows(), cols());
}

}  // namespace lidarmap
