#pragma once
// A 2D kd-tree over its own copy of the points (nanoflann needs the data to outlive the
// index, so the tree owns it). Queries are const and thread-safe.
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

class KdTree2 {
 public:
  /// Copies `points` and builds the index. `leaf_size` 10-20 suits ICP's many queries.
  explicit KdTree2(const PointsRef& points, int leaf_size = 10);
  ~KdTree2();
  KdTree2(KdTree2&&) noexcept;
  KdTree2& operator=(KdTree2&&) noexcept;
  KdTree2(const KdTree2&) = delete;
  KdTree2& operator=(const KdTree2&) = delete;

  std::size_t size() const { return static_cast<std::size_t>(points_.rows()); }
  const Points2& points() const { return points_; }

  /// Nearest point to q within sqrt(max_dist2). Returns false (and leaves the outputs
  /// alone) when there is none. Distances are squared, as in nanoflann.
  bool nearest(const Vec2& q, std::uint32_t* index, double* dist2,
               double max_dist2 = std::numeric_limits<double>::infinity()) const;

  /// The k nearest points to q, nearest first. Returns how many were found (< k only
  /// when the tree holds fewer than k points).
  std::size_t knn(const Vec2& q, std::size_t k, std::uint32_t* indices, double* dists2) const;

  /// All points within sqrt(radius2) of q (unsorted).
  std::vector<std::uint32_t> radius(const Vec2& q, double radius2) const;

 private:
  struct Impl;
  Points2 points_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lidarmap
