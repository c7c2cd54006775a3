#include "lidarmap/scan.hpp"

#include <cmath>
#include <cstdint>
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

Points2 voxel_downsample(const PointsRef& points, double size) {
  if (!(size > 0.0) || !std::isfinite(size)) throw std::invalid_argument("size must be a positive number of metres");
  const auto n = static_cast<std::size_t>(points.rows());
  // Open addressing with linear probing over a power-of-two table at most half full: one
  // allocation, no per-node cost (std::unordered_set was ten times slower here).
  std::size_t cap = 16;
  while (cap < 2 * n) cap <<= 1;
  std::vector<std::uint64_t> table(cap);
  std::vector<std::uint8_t> used(cap, 0);  // every key value is possible, so no sentinel key
  std::vector<Eigen::Index> keep;
  keep.reserve(n);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const double x = points(i, 0), y = points(i, 1);
    if (!std::isfinite(x) || !std::isfinite(y)) throw std::invalid_argument("points must be finite");
    const double fx = std::floor(x / size), fy = std::floor(y / size);
    if (std::abs(fx) > 2e9 || std::abs(fy) > 2e9) throw std::invalid_argument("points too far from the origin for this voxel size");
    const auto kx = static_cast<std::uint32_t>(static_cast<std::int32_t>(fx));
    const auto ky = static_cast<std::uint32_t>(static_cast<std::int32_t>(fy));
    const std::uint64_t key = (static_cast<std::uint64_t>(kx) << 32) | ky;
    std::size_t h = static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> 20) & (cap - 1);
    while (used[h] && table[h] != key) h = (h + 1) & (cap - 1);
    if (!used[h]) {
      used[h] = 1;
      table[h] = key;
      keep.push_back(i);
    }
  }
  Points2 out(static_cast<Eigen::Index>(keep.size()), 2);
  for (std::size_t k = 0; k < keep.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = points.row(keep[k]);
  return out;
}

}  // namespace lidarmap
