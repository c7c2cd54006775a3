#include "lidarmap/nearest_grid.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace lidarmap {

NearestGrid::NearestGrid(const PointsRef& points, double cell, std::size_t max_cells) {
  if (!(cell > 0.0) || !std::isfinite(cell)) throw std::invalid_argument("cell must be positive");
  const Eigen::Index n = points.rows();
  if (n == 0) return;
  const double xmin = points.col(0).minCoeff(), xmax = points.col(0).maxCoeff();
  const double ymin = points.col(1).minCoeff(), ymax = points.col(1).maxCoeff();
  const double w = xmax - xmin, h = ymax - ymin;
  max_cells = std::max<std::size_t>(max_cells, 1);
  // Grow the cell until the grid fits in max_cells.
  while ((std::floor(w / cell) + 1.0) * (std::floor(h / cell) + 1.0) > static_cast<double>(max_cells)) cell *= 1.5;
  cell_ = cell;
  inv_cell_ = 1.0 / cell;
  x0_ = xmin;
  y0_ = ymin;
  nx_ = static_cast<int>(std::floor(w * inv_cell_)) + 1;
  ny_ = static_cast<int>(std::floor(h * inv_cell_)) + 1;
  const std::size_t ncell = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);

  std::vector<std::uint32_t> cell_of(static_cast<std::size_t>(n));
  start_.assign(ncell + 1, 0);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int cx = std::min(nx_ - 1, static_cast<int>((points(i, 0) - x0_) * inv_cell_));
    const int cy = std::min(ny_ - 1, static_cast<int>((points(i, 1) - y0_) * inv_cell_));
    const std::uint32_t c = static_cast<std::uint32_t>(cy) * static_cast<std::uint32_t>(nx_) + static_cast<std::uint32_t>(cx);
    cell_of[static_cast<std::size_t>(i)] = c;
    ++start_[c + 1];
  }
  for (std::size_t c = 0; c < ncell; ++c) start_[c + 1] += start_[c];
  std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
  order_.resize(static_cast<std::size_t>(n));
  xy_.resize(2 * static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    const std::uint32_t k = fill[cell_of[static_cast<std::size_t>(i)]]++;
    order_[k] = static_cast<std::uint32_t>(i);
    xy_[2 * k] = points(i, 0);
    xy_[2 * k + 1] = points(i, 1);
  }
}

bool NearestGrid::nearest(const Vec2& q, std::uint32_t* index, double* dist2, double max_dist2) const {
  if (order_.empty()) return false;
  const double fx = (q.x() - x0_) * inv_cell_, fy = (q.y() - y0_) * inv_cell_;
  // Outside the padded grid by more than a cell: nothing can be within the gate.
  if (!(fx > -1.0 && fy > -1.0 && fx < nx_ + 1.0 && fy < ny_ + 1.0)) return false;
  const int cx = static_cast<int>(std::floor(fx)), cy = static_cast<int>(std::floor(fy));
  const int x_lo = std::max(cx - 1, 0), x_hi = std::min(cx + 1, nx_ - 1);
  const int y_lo = std::max(cy - 1, 0), y_hi = std::min(cy + 1, ny_ - 1);
  double best = max_dist2;
  std::uint32_t best_k = 0;
  bool found = false;
  auto scan_cell = [&](int x, int y) {
    const std::size_t c = static_cast<std::size_t>(y) * static_cast<std::size_t>(nx_) + static_cast<std::size_t>(x);
    for (std::uint32_t k = start_[c], e = start_[c + 1]; k < e; ++k) {
      const double dx = xy_[2 * k] - q.x(), dy = xy_[2 * k + 1] - q.y();
      const double d2 = dx * dx + dy * dy;
      if (d2 < best) {
        best = d2;
        best_k = k;
        found = true;
      }
    }
  };
  const bool inside = cx >= 0 && cy >= 0 && cx < nx_ && cy < ny_;
  if (inside) scan_cell(cx, cy);
  // The neighbours, skipping any whose rectangle is already farther than the best.
  const double ox = fx - cx, oy = fy - cy;  // position inside the centre cell, in cells
  for (int y = y_lo; y <= y_hi; ++y) {
    const double gy = y < cy ? oy : (y > cy ? 1.0 - oy : 0.0);
    for (int x = x_lo; x <= x_hi; ++x) {
      if (x == cx && y == cy) continue;
      const double gx = x < cx ? ox : (x > cx ? 1.0 - ox : 0.0);
      if ((gx * gx + gy * gy) * cell_ * cell_ >= best) continue;
      scan_cell(x, y);
    }
  }
  if (!found) return false;
  *index = order_[best_k];
  *dist2 = best;
  return true;
}

}  // namespace lidarmap
