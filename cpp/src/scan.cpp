#include "lidarmap/scan.hpp"

#include <cmath>
#include <stdexcept>

namespace lidarmap {

Points2 polar_to_cartesian(const VectorRef& ranges, const VectorRef& angles, double min_range,
                           double max_range, std::vector<std::size_t>* kept) {
  if (ranges.size() != angles.size())
    throw std::invalid_argument("ranges and angles must have the same length");
  const Eigen::Index n = ranges.size();
  Points2 out(n, 2);
  Eigen::Index m = 0;
  if (kept) kept->clear();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = ranges[i], a = angles[i];
    if (!std::isfinite(r) || !std::isfinite(a) || r <= 0.0 || r < min_range || r > max_range) continue;
    out(m, 0) = r * std::cos(a);
    out(m, 1) = r * std::sin(a);
    ++m;
    if (kept) kept->push_back(static_cast<std::size_t>(i));
  }
  out.conservativeResize(m, 2);
  return out;
}

std::vector<std::size_t> revolution_starts(const VectorRef& angles, double min_drop) {
  std::vector<std::size_t> starts;
  constexpr double kTwoPi = 2.0 * M_PI;
  double prev = 0.0;
  bool have_prev = false;
  for (Eigen::Index i = 0; i < angles.size(); ++i) {
    if (!std::isfinite(angles[i])) continue;
    double a = std::fmod(angles[i], kTwoPi);
    if (a < 0) a += kTwoPi;
    if (have_prev && std::abs(prev - a) > min_drop) starts.push_back(static_cast<std::size_t>(i));
    prev = a;
    have_prev = true;
  }
  return starts;
}

}  // namespace lidarmap
