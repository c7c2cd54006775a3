#pragma once
// Exact gated nearest-neighbour and radius search on a uniform grid.
//
// ICP asks, thousands of times per alignment, "the nearest target point within
// max_distance". With square cells as wide as that distance, the disc of radius
// max_distance around a query lies inside the 3x3 block of cells around the query's own
// cell. The search reads the query's own cell first, which usually holds the answer, and
// then only those neighbouring cells that come closer to the query than the best point so
// far: on a scan's thin curves that is one or two cells, a handful of distance tests.
// Points are stored sorted by cell, so each cell is one contiguous run of memory.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

class NearestGrid {
 public:
  /// Index `points` for queries of radius up to `radius` m (> 0): cells of `radius`. When
  /// the bounding box would need more than `max_cells` cells (by default 4096 or 64 per
  /// point, whichever is more) the cells grow, which keeps every query exact at some cost
  /// in speed.
  NearestGrid(const PointsRef& points, double radius, std::size_t max_cells = 0);

  /// Nearest point within sqrt(max_dist2), which must not exceed radius(). False if none.
  bool nearest(const Vec2& q, std::uint32_t* index, double* dist2, double max_dist2) const {
    double best = max_dist2;
    std::uint32_t best_k = 0;
    visit(q, best, [&](std::uint32_t k, double d2) {
      best_k = d2 < best ? k : best_k;
      best = std::min(best, d2);
    });
    if (!(best < max_dist2)) return false;
    *index = order_[best_k];
    *dist2 = best;
    return true;
  }

  /// As nearest(), and also a lower bound on the squared distance from q to every other
  /// point (the second nearest within the gate, else max_dist2): an answer that stays
  /// valid while q moves less than half the gap between the two distances.
  bool nearest2(const Vec2& q, std::uint32_t* index, double* dist2, double* second2, double max_dist2) const {
    double best = max_dist2, second = max_dist2;
    std::uint32_t best_k = 0;
    // Branch-free updates (min/max and a conditional move): which candidate wins is
    // data, and mispredicted branches cost more than the arithmetic.
    visit(q, second, [&](std::uint32_t k, double d2) {
      best_k = d2 < best ? k : best_k;
      second = std::min(second, std::max(best, d2));
      best = std::min(best, d2);
    });
    *second2 = second;
    if (!(best < max_dist2)) return false;
    *index = order_[best_k];
    *dist2 = best;
    return true;
  }

  /// The k nearest points to q, nearest first (indices and squared distances); returns
  /// how many were found, fewer than k only when the grid holds fewer points. Exact at
  /// any distance: rings of cells around q are read until no unread cell can hold a
  /// point nearer than the k-th found. A search not settled after `max_ring` rings
  /// returns 0, for the caller to ask a structure suited to far neighbours (a kd-tree).
  std::size_t knn(const Vec2& q, std::size_t k, std::uint32_t* index, double* dist2,
                  long max_ring = std::numeric_limits<long>::max()) const;

  /// The squared distance from q to its k-th nearest point (k >= 1), exact. Reads the
  /// 5x5 block around q's cell as five contiguous runs and selects the k-th, which
  /// settles it whenever that distance is within the block's margin; otherwise asks
  /// knn() with `max_ring`. -1 when that does not settle it either, or the grid holds
  /// fewer than k points. `scratch` is the caller's buffer.
  double kth_nearest2(const Vec2& q, std::size_t k, std::vector<double>& scratch,
                      long max_ring = std::numeric_limits<long>::max()) const;

  /// Call f(x, y, index) for every point within sqrt(radius2) of q; radius2 must not
  /// exceed radius()^2.
  template <class F>
  void for_each_within(const Vec2& q, double radius2, F&& f) const {
    const double r2 = radius2;
    visit(q, r2, [&](std::uint32_t k, double d2) {
      if (d2 <= r2) f(xy_[2 * k], xy_[2 * k + 1], order_[k]);
    });
  }

  /// Call f(k, l, dx, dy) once for every pair of stored points k != l within
  /// sqrt(radius2) of each other (radius2 must not exceed radius()^2), (dx, dy) being
  /// point l minus point k. k and l are positions in the grid's own order, cell by cell:
  /// see original_index(). Each cell is paired with itself and four
  /// of its eight neighbours, so that every pair is seen once: half the distance tests of
  /// a radius query per point.
  template <class F>
  void for_each_pair_within(double radius2, F&& f) const {
    auto pair_cells = [&](std::size_t a, std::size_t b) {
      for (std::uint32_t k = start_[a], ke = start_[a + 1]; k < ke; ++k) {
        const double x = xy_[2 * k], y = xy_[2 * k + 1];
        for (std::uint32_t l = a == b ? k + 1 : start_[b], le = start_[b + 1]; l < le; ++l) {
          const double dx = xy_[2 * l] - x, dy = xy_[2 * l + 1] - y;
          if (dx * dx + dy * dy <= radius2) f(k, l, dx, dy);
        }
      }
    };
    const std::size_t w = static_cast<std::size_t>(nx_);
    for (int y = 0; y < ny_; ++y) {
      for (int x = 0; x < nx_; ++x) {
        const std::size_t c = static_cast<std::size_t>(y) * w + static_cast<std::size_t>(x);
        if (start_[c] == start_[c + 1]) continue;
        pair_cells(c, c);
        if (x + 1 < nx_) pair_cells(c, c + 1);
        if (y + 1 < ny_) {
          if (x > 0) pair_cells(c, c + w - 1);
          pair_cells(c, c + w);
          if (x + 1 < nx_) pair_cells(c, c + w + 1);
        }
      }
    }
  }

  /// The original index of the point at position k of the grid's order.
  std::uint32_t original_index(std::uint32_t k) const { return order_[k]; }

  /// The largest query radius, m (the cell size).
  double radius() const { return cell_; }
  std::size_t size() const { return order_.size(); }

 private:
  // f(k, squared distance) for every stored point k of each cell of the query's 3x3 block
  // that comes closer to q than sqrt(bound2); `bound2` is read again before each step, so
  // a search that shrinks it prunes the cells still to come. The query's own cell first,
  // then its row's neighbours, then the nearer and the farther row, each row's cells one
  // contiguous run.
  template <class F>
  void visit(const Vec2& q, const double& bound2, F&& f) const {
    if (order_.empty()) return;
    const double fx = (q.x() - x0_) * inv_cell_, fy = (q.y() - y0_) * inv_cell_;
    if (!(fx > -1.0 && fy > -1.0 && fx < nx_ + 1.0 && fy < ny_ + 1.0)) return;  // block outside the grid
    const int cx = static_cast<int>(fx + 1.0) - 1, cy = static_cast<int>(fy + 1.0) - 1;  // floor
    // Squared distances from q to the column on the left and right, the row below and above.
    const double ux = (fx - cx) * cell_, uy = (fy - cy) * cell_;
    const double left = ux * ux, right = (cell_ - ux) * (cell_ - ux);
    const double below = uy * uy, above = (cell_ - uy) * (cell_ - uy);
    auto run = [&](int y, int x0, int x1) {  // cells x0..x1 of row y, clipped to the grid
      if (y < 0 || y >= ny_) return;
      x0 = x0 < 0 ? 0 : x0;
      x1 = x1 >= nx_ ? nx_ - 1 : x1;
      if (x0 > x1) return;
      const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(nx_);
      for (std::uint32_t k = start_[row + static_cast<std::size_t>(x0)], e = start_[row + static_cast<std::size_t>(x1) + 1];
           k < e; ++k) {
        const double dx = xy_[2 * k] - q.x(), dy = xy_[2 * k + 1] - q.y();
        f(k, dx * dx + dy * dy);
      }
    };
    run(cy, cx, cx);
    if (left < bound2) run(cy, cx - 1, cx - 1);
    if (right < bound2) run(cy, cx + 1, cx + 1);
    const bool down_first = below <= above;
    for (int pass = 0; pass < 2; ++pass) {
      const bool down = (pass == 0) == down_first;
      const double dy2 = down ? below : above;
      if (!(dy2 < bound2)) continue;
      run(down ? cy - 1 : cy + 1, dy2 + left < bound2 ? cx - 1 : cx, dy2 + right < bound2 ? cx + 1 : cx);
    }
  }

  double x0_ = 0.0, y0_ = 0.0, cell_ = 1.0, inv_cell_ = 1.0;
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> start_;  // nx*ny + 1 offsets into order_/xy_
  std::vector<std::uint32_t> order_;  // original index of each sorted point
  std::vector<double> xy_;            // sorted coordinates, interleaved x, y
};

}  // namespace lidarmap
