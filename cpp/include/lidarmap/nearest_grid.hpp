#pragma once
// Exact gated nearest-neighbour search on a uniform grid.
//
// ICP asks, thousands of times per alignment, "the nearest target point within
// max_distance". With square cells of twice that distance, the disc of radius
// max_distance around any query lies inside one 2x2 block of cells: the block whose
// lower-left cell holds the point half a cell below and to the left of the query. Points
// are stored sorted by cell, row by row, so the block is two contiguous runs of memory:
// a handful of distance tests, no tree descent and no branching per cell.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

class NearestGrid {
 public:
  /// Index `points` for queries of radius up to `radius` m (> 0): cells of 2 * radius.
  /// When the bounding box would need more than `max_cells` cells the cells grow, which
  /// keeps every query exact at some cost in speed.
  NearestGrid(const PointsRef& points, double radius, std::size_t max_cells = std::size_t(1) << 20);

  /// Nearest point within sqrt(max_dist2), which must not exceed radius(). False if none.
  bool nearest(const Vec2& q, std::uint32_t* index, double* dist2, double max_dist2) const {
    double best = max_dist2;
    std::uint32_t best_k = 0;
    bool found = false;
    for_each_candidate(q, [&](std::uint32_t k, double d2) {
      if (d2 < best) {
        best = d2;
        best_k = k;
        found = true;
      }
    });
    if (!found) return false;
    *index = order_[best_k];
    *dist2 = best;
    return true;
  }

  /// Call f(x, y, index) for every point within sqrt(radius2) of q; radius2 must not
  /// exceed radius()^2.
  template <class F>
  void for_each_within(const Vec2& q, double radius2, F&& f) const {
    for_each_candidate(q, [&](std::uint32_t k, double d2) {
      if (d2 <= radius2) f(xy_[2 * k], xy_[2 * k + 1], order_[k]);
    });
  }

  /// The largest query radius, m (half a cell).
  double radius() const { return 0.5 * cell_; }
  std::size_t size() const { return order_.size(); }

 private:
  // f(k, squared distance) for every stored point k of the query's 2x2 block.
  template <class F>
  void for_each_candidate(const Vec2& q, F&& f) const {
    if (order_.empty()) return;
    const double fx = (q.x() - x0_) * inv_cell_ - 0.5, fy = (q.y() - y0_) * inv_cell_ - 0.5;
    if (!(fx > -2.0 && fy > -2.0 && fx < nx_ && fy < ny_)) return;  // no cell of the block in the grid
    const int cx = static_cast<int>(fx + 2.0) - 2, cy = static_cast<int>(fy + 2.0) - 2;  // floor
    const int x_lo = cx < 0 ? 0 : cx, x_hi = cx + 1 >= nx_ ? nx_ - 1 : cx + 1;
    for (int y = cy < 0 ? 0 : cy, y_end = cy + 1 >= ny_ ? ny_ - 1 : cy + 1; y <= y_end; ++y) {
      const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(nx_);
      const std::uint32_t e = start_[row + static_cast<std::size_t>(x_hi) + 1];
      for (std::uint32_t k = start_[row + static_cast<std::size_t>(x_lo)]; k < e; ++k) {
        const double dx = xy_[2 * k] - q.x(), dy = xy_[2 * k + 1] - q.y();
        f(k, dx * dx + dy * dy);
      }
    }
  }

  double x0_ = 0.0, y0_ = 0.0, cell_ = 1.0, inv_cell_ = 1.0;
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> start_;  // nx*ny + 1 offsets into order_/xy_
  std::vector<std::uint32_t> order_;  // original index of each sorted point
  std::vector<double> xy_;            // sorted coordinates, interleaved x, y
};

}  // namespace lidarmap
