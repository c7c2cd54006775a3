#include "lidarmap/nearest_grid.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace lidarmap {

NearestGrid::NearestGrid(const PointsRef& points, double radius, std::size_t max_cells) {
  if (!(radius > 0.0) || !std::isfinite(radius)) throw std::invalid_argument("radius must be positive");
  const Eigen::Index n = points.rows();
  if (n == 0) return;
  const double xmin = points.col(0).minCoeff(), xmax = points.col(0).maxCoeff();
  const double ymin = points.col(1).minCoeff(), ymax = points.col(1).maxCoeff();
  const double w = xmax - xmin, h = ymax - ymin;
  if (max_cells == 0) max_cells = std::max<std::size_t>(4096, 64 * static_cast<std::size_t>(n));
  double cell = radius;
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
    const std::uint32_t c =
        static_cast<std::uint32_t>(cy) * static_cast<std::uint32_t>(nx_) + static_cast<std::uint32_t>(cx);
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

}  // namespace lidarmap
