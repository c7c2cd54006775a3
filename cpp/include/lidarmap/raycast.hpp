#pragma once
// Ray casting against a 2D world made of line segments: the virtual LiDAR's hot loop.
//
// The segments are indexed once in a uniform grid over their bounding box; a ray walks
// the grid cell by cell (Amanatides and Woo's traversal) and tests only the segments
// listed in the cells it crosses, stopping as soon as the nearest hit found lies inside
// the cells already walked. Queries are const and thread-safe.
#include <cstdint>
#include <limits>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

/// Segments, one per row: x0, y0, x1, y1 (m). Row-major so that a C-contiguous NumPy
/// (N, 4) float64 array maps onto it without a copy.
using Segments = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>;
using SegmentsRef = Eigen::Ref<const Segments>;

/// The first hit of one ray: distance along the ray (m, +inf when nothing is hit within
/// the maximum range) and the row of the segment hit (-1 when none).
struct RayHit {
  double range = std::numeric_limits<double>::infinity();
  std::int32_t segment = -1;
};

/// Intersection of the ray origin + t (cos angle, sin angle), 0 <= t <= max_range, with
/// one segment, written into `hit` when it is nearer than `hit` already is (ties go to
/// the lower segment index). Exposed so that every caster shares one test.
void intersect_segment(const Vec2& origin, const Vec2& direction, double max_range, const SegmentsRef& segments,
                       std::int32_t index, RayHit* hit);

/// Reference caster: tests every segment. For tests and as the definition of the result.
RayHit cast_brute_force(const SegmentsRef& segments, const Vec2& origin, double angle, double max_range);

class RayCaster {
 public:
  /// Copies and indexes `segments`. `cell_size` (m) of the grid; 0 chooses one from the
  /// world's extent and segment count. Throws std::invalid_argument on a non-finite or
  /// zero-length segment or a negative or non-finite cell size.
  explicit RayCaster(const SegmentsRef& segments, double cell_size = 0.0);

  /// The first segment hit by the ray from `origin` (m) at `angle` (rad, world frame)
  /// within `max_range` (m). Identical to cast_brute_force.
  RayHit cast(const Vec2& origin, double angle, double max_range) const;

  /// One ray per row of `origins` with the matching entry of `angles`; fills `ranges`
  /// (m, +inf for no hit) and `segments` (-1 for no hit), which must have the same length.
  void cast_many(const PointsRef& origins, const VectorRef& angles, double max_range, Eigen::Ref<Eigen::VectorXd> ranges,
                 Eigen::Ref<Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1>> segments) const;

  const Segments& segments() const { return segments_; }
  double cell_size() const { return cell_; }
  int columns() const { return nx_; }
  int rows() const { return ny_; }

 private:
  Segments segments_;
  double cell_ = 1.0;
  Vec2 min_{0.0, 0.0};
  int nx_ = 0, ny_ = 0;
  // Compressed lists: the segments of cell (row, column) are
  // cell_items_[cell_start_[k] .. cell_start_[k + 1]) with k = row * nx_ + column.
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::int32_t> cell_items_;
};

}  // namespace lidarmap
