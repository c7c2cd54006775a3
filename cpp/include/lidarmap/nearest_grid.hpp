#pragma once
// Exact gated nearest-neighbour search on a uniform grid.
//
// ICP asks, thousands of times per alignment, "the nearest target point within
// max_distance". With cells no smaller than that distance, the answer lies in the query's
// cell or one of its eight neighbours: a handful of distance tests, no tree descent.
// Points are stored sorted by cell (compressed rows) for cache locality.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

class NearestGrid {
 public:
  /// Index `points` with square cells of side `cell` m (> 0). When the bounding box would
  /// need more than `max_cells` cells the cell grows to fit, which keeps the search exact
  /// (a larger cell still covers the gate) at some cost in speed.
  NearestGrid(const PointsRef& points, double cell, std::size_t max_cells = std::size_t(1) << 20);

  /// Nearest point within sqrt(max_dist2), which must not exceed cell(). False if none.
  bool nearest(const Vec2& q, std::uint32_t* index, double* dist2, double max_dist2) const;

  /// Call f(x, y, index) for every point within sqrt(radius2) of q, which must not
  /// exceed cell().
  template <class F>
  void for_each_within(const Vec2& q, double radius2, F&& f) const {
    if (order_.empty()) return;
    const double fx = (q.x() - x0_) * inv_cell_, fy = (q.y() - y0_) * inv_cell_;
    if (!(fx > -1.0 && fy > -1.0 && fx < nx_ + 1.0 && fy < ny_ + 1.0)) return;
    const int cx = static_cast<int>(fx < 0 ? -1 : fx), cy = static_cast<int>(fy < 0 ? -1 : fy);
    const int x_lo = cx - 1 < 0 ? 0 : cx - 1, x_hi = cx + 1 > nx_ - 1 ? nx_ - 1 : cx + 1;
    const int y_lo = cy - 1 < 0 ? 0 : cy - 1, y_hi = cy + 1 > ny_ - 1 ? ny_ - 1 : cy + 1;
    for (int y = y_lo; y <= y_hi; ++y) {
      const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(nx_);
      const std::uint32_t e = start_[row + static_cast<std::size_t>(x_hi) + 1];
      for (std::uint32_t k = start_[row + static_cast<std::size_t>(x_lo)]; k < e; ++k) {
        const double x = xy_[2 * k], yy = xy_[2 * k + 1];
        const double dx = x - q.x(), dy = yy - q.y();
        if (dx * dx + dy * dy <= radius2) f(x, yy, order_[k]);
      }
    }
  }

  double cell() const { return cell_; }
  std::size_t size() const { return order_.size(); }

 private:
  double x0_ = 0.0, y0_ = 0.0, cell_ = 1.0, inv_cell_ = 1.0;
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> start_;  // nx*ny + 1 offsets into order_/xy_
  std::vector<std::uint32_t> order_;  // original index of each sorted point
  std::vector<double> xy_;            // sorted coordinates, interleaved x, y
};

}  // namespace lidarmap
