#include "lidarmap/raycast.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace lidarmap {

namespace {
// Tolerance on the segment parameter s in [0, 1], so that a ray through the vertex two
// segments share hits at least one of them despite rounding.
constexpr double kVertexSlack = 1e-12;
// Most cells along one axis of the grid.
constexpr int kMaxCellsPerAxis = 4096;

void check_ray(const Vec2& origin, double angle, double max_range) {
  if (!std::isfinite(origin.x()) || !std::isfinite(origin.y()))
    throw std::invalid_argument("ray origin must be finite");
  if (!std::isfinite(angle)) throw std::invalid_argument("ray angle must be finite");
  if (!(max_range >= 0.0)) throw std::invalid_argument("max_range must be >= 0 (m)");
}
}  // namespace

void intersect_segment(const Vec2& o, const Vec2& d, double max_range, const SegmentsRef& seg, std::int32_t i,
                       RayHit* hit) {
  // o + t d = a + s e with e = b - a and w = a - o:
  // t = (w x e) / (d x e),  s = (w x d) / (d x e).
  const double ax = seg(i, 0), ay = seg(i, 1);
  const double ex = seg(i, 2) - ax, ey = seg(i, 3) - ay;
  const double den = d.x() * ey - d.y() * ex;
  if (den == 0.0) return;  // parallel: a grazing ray is caught by the neighbouring segments
  const double wx = ax - o.x(), wy = ay - o.y();
  const double t = (wx * ey - wy * ex) / den;
  const double s = (wx * d.y() - wy * d.x()) / den;
  if (s < -kVertexSlack || s > 1.0 + kVertexSlack || t < 0.0 || t > max_range) return;
  if (t < hit->range || (t == hit->range && i < hit->segment)) {
    hit->range = t;
    hit->segment = i;
  }
}

RayHit cast_brute_force(const SegmentsRef& segments, const Vec2& origin, double angle, double max_range) {
  check_ray(origin, angle, max_range);
  const Vec2 d(std::cos(angle), std::sin(angle));
  RayHit hit;
  for (Eigen::Index i = 0; i < segments.rows(); ++i)
    intersect_segment(origin, d, max_range, segments, static_cast<std::int32_t>(i), &hit);
  return hit;
}

RayCaster::RayCaster(const SegmentsRef& segments, double cell_size) : segments_(segments) {
  if (!std::isfinite(cell_size) || cell_size < 0.0)
    throw std::invalid_argument("cell_size must be >= 0 (m; 0 = automatic), got " + std::to_string(cell_size));
  const Eigen::Index n = segments_.rows();
  if (segments_.size() > 0 && !segments_.allFinite())
    throw std::invalid_argument("segments must be finite (no NaN or inf)");
  for (Eigen::Index i = 0; i < n; ++i) {
    if (segments_(i, 0) == segments_(i, 2) && segments_(i, 1) == segments_(i, 3))
      throw std::invalid_argument("segment " + std::to_string(i) + " has zero length");
  }
  if (n == 0) return;

  Vec2 lo(segments_.col(0).minCoeff(), segments_.col(1).minCoeff());
  Vec2 hi(segments_.col(0).maxCoeff(), segments_.col(1).maxCoeff());
  lo = lo.cwiseMin(Vec2(segments_.col(2).minCoeff(), segments_.col(3).minCoeff()));
  hi = hi.cwiseMax(Vec2(segments_.col(2).maxCoeff(), segments_.col(3).maxCoeff()));
  const double w = hi.x() - lo.x(), h = hi.y() - lo.y(), extent = std::max(w, h);
  // About two cells per segment by default; never more than kMaxCellsPerAxis per axis.
  if (cell_size == 0.0) cell_size = std::sqrt(w * h / (2.0 * static_cast<double>(n)));
  cell_ = std::max(cell_size, extent / kMaxCellsPerAxis);
  // A margin of a small fraction of a cell keeps every endpoint strictly inside the grid.
  const double margin = 1e-6 * cell_;
  min_ = lo - Vec2(margin, margin);
  nx_ = static_cast<int>(std::floor((w + 2 * margin) / cell_)) + 1;
  ny_ = static_cast<int>(std::floor((h + 2 * margin) / cell_)) + 1;

  // Each segment goes into every cell its bounding box (grown by the margin) touches:
  // conservative, and exact for the axis-aligned walls most worlds are made of.
  auto cell_range = [&](Eigen::Index i, int* x0, int* x1, int* y0, int* y1) {
    const double sx0 = std::min(segments_(i, 0), segments_(i, 2)) - margin;
    const double sx1 = std::max(segments_(i, 0), segments_(i, 2)) + margin;
    const double sy0 = std::min(segments_(i, 1), segments_(i, 3)) - margin;
    const double sy1 = std::max(segments_(i, 1), segments_(i, 3)) + margin;
    *x0 = std::clamp(static_cast<int>(std::floor((sx0 - min_.x()) / cell_)), 0, nx_ - 1);
    *x1 = std::clamp(static_cast<int>(std::floor((sx1 - min_.x()) / cell_)), 0, nx_ - 1);
    *y0 = std::clamp(static_cast<int>(std::floor((sy0 - min_.y()) / cell_)), 0, ny_ - 1);
    *y1 = std::clamp(static_cast<int>(std::floor((sy1 - min_.y()) / cell_)), 0, ny_ - 1);
  };
  const std::size_t cells = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);
  std::vector<std::uint32_t> count(cells + 1, 0);
  int x0, x1, y0, y1;
  for (Eigen::Index i = 0; i < n; ++i) {
    cell_range(i, &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) ++count[static_cast<std::size_t>(y) * nx_ + x + 1];
  }
  for (std::size_t k = 0; k < cells; ++k) count[k + 1] += count[k];
  cell_start_ = count;
  cell_items_.resize(cell_start_.back());
  for (Eigen::Index i = 0; i < n; ++i) {
    cell_range(i, &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) cell_items_[count[static_cast<std::size_t>(y) * nx_ + x]++] = static_cast<std::int32_t>(i);
  }
}

RayHit RayCaster::cast(const Vec2& o, double angle, double max_range) const {
  check_ray(o, angle, max_range);
  RayHit hit;
  if (nx_ == 0) return hit;
  const Vec2 d(std::cos(angle), std::sin(angle));

  // Clip the ray to the grid's box (slab test): it lives in [t0, t1].
  double t0 = 0.0, t1 = max_range;
  const Vec2 box_hi = min_ + Vec2(nx_ * cell_, ny_ * cell_);
  for (int k = 0; k < 2; ++k) {
    if (d[k] == 0.0) {
      if (o[k] < min_[k] || o[k] > box_hi[k]) return hit;
      continue;
    }
    const double ta = (min_[k] - o[k]) / d[k], tb = (box_hi[k] - o[k]) / d[k];
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  if (t0 > t1) return hit;

  // Amanatides-Woo traversal from the cell holding o + t0 d.
  const Vec2 p = o + t0 * d;
  int cx = std::clamp(static_cast<int>(std::floor((p.x() - min_.x()) / cell_)), 0, nx_ - 1);
  int cy = std::clamp(static_cast<int>(std::floor((p.y() - min_.y()) / cell_)), 0, ny_ - 1);
  const double inf = std::numeric_limits<double>::infinity();
  const int step_x = d.x() > 0 ? 1 : -1, step_y = d.y() > 0 ? 1 : -1;
  const double delta_x = d.x() != 0.0 ? cell_ / std::abs(d.x()) : inf;
  const double delta_y = d.y() != 0.0 ? cell_ / std::abs(d.y()) : inf;
  double next_x = d.x() != 0.0 ? (min_.x() + (cx + (step_x > 0 ? 1 : 0)) * cell_ - o.x()) / d.x() : inf;
  double next_y = d.y() != 0.0 ? (min_.y() + (cy + (step_y > 0 ? 1 : 0)) * cell_ - o.y()) / d.y() : inf;
  const SegmentsRef segs(segments_);
  for (;;) {
    const std::size_t k = static_cast<std::size_t>(cy) * nx_ + cx;
    for (std::uint32_t j = cell_start_[k]; j < cell_start_[k + 1]; ++j) intersect_segment(o, d, max_range, segs, cell_items_[j], &hit);
    const double t_exit = std::min(next_x, next_y);
    if (hit.range <= t_exit || t_exit > t1) return hit;
    if (next_x < next_y) {
      cx += step_x;
      next_x += delta_x;
      if (cx < 0 || cx >= nx_) return hit;
    } else {
      cy += step_y;
      next_y += delta_y;
      if (cy < 0 || cy >= ny_) return hit;
    }
  }
}

void RayCaster::cast_many(const PointsRef& origins, const VectorRef& angles, double max_range,
                          Eigen::Ref<Eigen::VectorXd> ranges,
                          Eigen::Ref<Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1>> segments) const {
  const Eigen::Index n = origins.rows();
  if (angles.size() != n || ranges.size() != n || segments.size() != n)
    throw std::invalid_argument("origins, angles, ranges and segments must have the same length");
  for (Eigen::Index i = 0; i < n; ++i) {
    const RayHit h = cast(origins.row(i).transpose(), angles[i], max_range);
    ranges[i] = h.range;
    segments[i] = h.segment;
  }
}

}  // namespace lidarmap
