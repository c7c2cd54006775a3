#include "lidarmap/grid.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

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
  if (o.growable && (!(o.max_size > 0.0) || !std::isfinite(o.max_size)))
    throw std::invalid_argument("max_size must be positive and finite (m), got " + fmt(o.max_size));
}

void check_resolution(double resolution) {
  if (!(resolution > 0.0) || !std::isfinite(resolution))
    throw std::invalid_argument("resolution must be positive and finite (m), got " + fmt(resolution));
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
  if (n * n > static_cast<double>(OccupancyGrid::kMaxCells))
    throw std::invalid_argument("a grid of " + fmt(n) + " x " + fmt(n) + " cells is too large (at most " +
                                std::to_string(OccupancyGrid::kMaxCells) + " cells)");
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
  if (g.rows < 1 || g.cols < 1 || g.rows > kMaxCells / g.cols)
    throw std::invalid_argument("a grid needs 1 to " + std::to_string(kMaxCells) + " cells, got " +
                                std::to_string(g.rows) + " x " + std::to_string(g.cols));
  if (!std::isfinite(g.origin_x) || !std::isfinite(g.origin_y))
    throw std::invalid_argument("origin must be finite (m)");
  const double side = static_cast<double>(std::max(g.rows, g.cols)) * g.resolution;
  if (options.growable && side > options.max_size * (1 + 1e-9))
    throw std::invalid_argument("max_size (" + fmt(options.max_size) + " m) is smaller than the grid (" +
                                fmt(side) + " m)");
  // Eq. 33/35 increments, computed as the thesis computed them.
  l_occ_ = std::log(options.p_occ / options.p_free);
  l_free_ = std::log(options.p_free / options.p_occ);
  data_ = std::make_shared<LogOddsMatrix>(LogOddsMatrix::Zero(g.rows, g.cols));  // p = 0.5 everywhere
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
  const double gi = std::floor((y - anchor_y_) / resolution_) - static_cast<double>(row0_);
  const double gj = std::floor((x - anchor_x_) / resolution_) - static_cast<double>(col0_);
  if (gi < 0 || gj < 0 || gi >= static_cast<double>(rows()) || gj >= static_cast<double>(cols()))
    return std::nullopt;
  return Cell{static_cast<std::int64_t>(gi), static_cast<std::int64_t>(gj)};
}

void OccupancyGrid::reserve(Cell lo, Cell hi) {
  const std::int64_t r0 = row0_, c0 = col0_, r1 = row0_ + rows() - 1, c1 = col0_ + cols() - 1;
  if (lo.i >= r0 && lo.j >= c0 && hi.i <= r1 && hi.j <= c1) return;
  if (!options_.growable) return;  // rays are clipped instead
  const auto max_side = static_cast<std::int64_t>(std::floor(options_.max_size / resolution_ + 1e-9));
  // Grow each side that must grow by at least half the current extent, so that a long log
  // copies the map O(log n) times; the margin gives way to max_size.
  auto extend = [max_side](std::int64_t a0, std::int64_t a1, std::int64_t need0, std::int64_t need1,
                           std::int64_t& n0, std::int64_t& n1) {
    n0 = std::min(a0, need0);
    n1 = std::max(a1, need1);
    if (n1 - n0 + 1 > max_side) return false;
    const std::int64_t margin = (a1 - a0 + 1) / 2;
    if (need0 < a0) n0 = std::min(n0, a0 - margin);
    if (need1 > a1) n1 = std::max(n1, a1 + margin);
    const std::int64_t excess = (n1 - n0 + 1) - max_side;
    if (excess > 0) {  // trim the margins, never the cells needed
      const std::int64_t low_slack = std::min(excess, std::min(a0, need0) - n0);
      n0 += low_slack;
      n1 -= excess - low_slack;
    }
    return true;
  };
  std::int64_t nr0, nr1, nc0, nc1;
  if (!extend(r0, r1, lo.i, hi.i, nr0, nr1) || !extend(c0, c1, lo.j, hi.j, nc0, nc1) ||
      (nr1 - nr0 + 1) > kMaxCells / (nc1 - nc0 + 1)) {
    const double w = static_cast<double>(std::max(c1, hi.j) - std::min(c0, lo.j) + 1) * resolution_;
    const double h = static_cast<double>(std::max(r1, hi.i) - std::min(r0, lo.i) + 1) * resolution_;
    throw std::length_error("the growable grid would need " + fmt(w) + " m x " + fmt(h) +
                            " m, beyond max_size = " + fmt(options_.max_size) + " m (or " +
                            std::to_string(kMaxCells) + " cells); raise max_size or start a new map");
  }
  auto grown = std::make_shared<LogOddsMatrix>(LogOddsMatrix::Zero(nr1 - nr0 + 1, nc1 - nc0 + 1));
  grown->block(r0 - nr0, c0 - nc0, rows(), cols()) = *data_;
  data_ = std::move(grown);
  row0_ = nr0;
  col0_ = nc0;
}

void OccupancyGrid::cast(Cell sensor, const std::vector<Cell>& ends, const std::vector<char>& hit) {
  Cell lo = sensor, hi = sensor;
  for (const Cell& e : ends) {
    lo = {std::min(lo.i, e.i), std::min(lo.j, e.j)};
    hi = {std::max(hi.i, e.i), std::max(hi.j, e.j)};
  }
  reserve(lo, hi);  // every cell of a ray lies in the box of its endpoints
  const Cell s{sensor.i - row0_, sensor.j - col0_};
  const std::int64_t R = rows(), C = cols();
  double* const buf = data_->data();
  const double lim = options_.clamp, l_occ = l_occ_, l_free = l_free_;
  auto add = [buf, C, lim](std::int64_t i, std::int64_t j, double delta) {
    double& l = buf[i * C + j];
    l = std::max(-lim, std::min(lim, l + delta));  // clamped at every addition
  };
  for (std::size_t k = 0; k < ends.size(); ++k) {
    const Cell e{ends[k].i - row0_, ends[k].j - col0_};
    if (hit[k]) {
      for_each_cell_clipped(s, e, R, C, [&](std::int64_t i, std::int64_t j, bool last) {
        add(i, j, last ? l_occ : l_free);  // eq. 33 on the hit cell, eq. 35 on the cells before it
      });
    } else {
      for_each_cell_clipped(s, e, R, C, [&](std::int64_t i, std::int64_t j, bool) { add(i, j, l_free); });
    }
  }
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
  cast(sensor, ends, std::vector<char>(ends.size(), 1));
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
  }
  cast(sensor, ends, hit);
}

void OccupancyGrid::decay(double amount) {
  if (!(amount >= 0.0) || !std::isfinite(amount))
    throw std::invalid_argument("amount must be >= 0 and finite, got " + fmt(amount));
  // The thesis's attenuation: l > 0 -> max(0, l - a); l < 0 -> min(0, l + a).
  double* p = data_->data();
  for (Eigen::Index k = 0; k < data_->size(); ++k) {
    const double l = p[k];
    p[k] = l > 0.0 ? std::max(0.0, l - amount) : (l < 0.0 ? std::min(0.0, l + amount) : l);
  }
}

LogOddsMatrix OccupancyGrid::probability() const {
  // Eq. 16: p = 1 - 1 / (1 + e^l).
  return data_->unaryExpr([](double l) { return 1.0 - 1.0 / (1.0 + std::exp(l)); });
}

}  // namespace lidarmap
