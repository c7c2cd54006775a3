#include "lidarmap/grid_reference.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>

// As grid.cpp: the transform is rounded after every operation (no fused multiply-add).
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

namespace lidarmap {

void insert_plain(LogOddsMatrix& buffer, double origin_x, double origin_y, double resolution, const Pose2& pose,
                  const PointsRef& points, double l_occ, double l_free, double clamp) {
  const std::int64_t rows = buffer.rows(), cols = buffer.cols();
  double* const cells = buffer.data();
  auto index = [resolution](double v, double origin) {
    return static_cast<std::int64_t>(std::floor((v - origin) / resolution));
  };
  auto add = [&](std::int64_t i, std::int64_t j, double delta) {
    if (i < 0 || i >= rows || j < 0 || j >= cols) return;
    double& l = cells[i * cols + j];
    l = std::max(-clamp, std::min(clamp, l + delta));
  };
  const std::int64_t i0 = index(pose.y, origin_y), j0 = index(pose.x, origin_x);
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  for (Eigen::Index k = 0; k < points.rows(); ++k) {
    const double xr = points(k, 0), yr = points(k, 1);
    const double xw = xr * c - yr * s + pose.x;
    const double yw = xr * s + yr * c + pose.y;
    const std::int64_t i1 = index(yw, origin_y), j1 = index(xw, origin_x);
    // The PyPI package bresenham's loop, from (i0, j0) to (i1, j1).
    std::int64_t dx = i1 - i0, dy = j1 - j0;
    const std::int64_t xsign = dx > 0 ? 1 : -1, ysign = dy > 0 ? 1 : -1;
    dx = std::llabs(dx);
    dy = std::llabs(dy);
    std::int64_t xx, xy, yx, yy;
    if (dx > dy) {
      xx = xsign, xy = 0, yx = 0, yy = ysign;
    } else {
      std::swap(dx, dy);
      xx = 0, xy = ysign, yx = xsign, yy = 0;
    }
    std::int64_t D = 2 * dy - dx, y = 0;
    for (std::int64_t x = 0; x <= dx; ++x) {
      add(i0 + x * xx + y * yx, j0 + x * xy + y * yy, x == dx ? l_occ : l_free);
      if (D >= 0) {
        ++y;
        D -= 2 * dx;
      }
      D += 2 * dy;
    }
  }
}

}  // namespace lidarmap
