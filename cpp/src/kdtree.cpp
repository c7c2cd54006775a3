#include "lidarmap/kdtree.hpp"

#include <nanoflann.hpp>

namespace lidarmap {
namespace {

struct Adaptor {
  const Points2* pts;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(pts->rows()); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const {
    return (*pts)(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(d));
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>, Adaptor, 2,
                                                  std::uint32_t>;

/// A 1-NN result set that starts with a finite search radius, so that the tree prunes
/// every branch farther than the correspondence distance from the start: much cheaper
/// than an unbounded search followed by a distance test.
class BoundedNearest {
 public:
  explicit BoundedNearest(double max_dist2) : worst_(max_dist2) {}
  std::size_t size() const { return found_ ? 1 : 0; }
  bool full() const { return true; }
  bool addPoint(double dist, std::uint32_t index) {
    if (dist < worst_) {
      worst_ = dist;
      index_ = index;
      found_ = true;
    }
    return true;
  }
  double worstDist() const { return worst_; }
  bool found() const { return found_; }
  std::uint32_t index() const { return index_; }

 private:
  double worst_;
  std::uint32_t index_ = 0;
  bool found_ = false;
};

#if NANOFLANN_VERSION >= 0x150
using SearchParams = nanoflann::SearchParameters;
using RadiusMatch = nanoflann::ResultItem<std::uint32_t, double>;
#else
using SearchParams = nanoflann::SearchParams;
using RadiusMatch = std::pair<std::uint32_t, double>;
#endif

}  // namespace

struct KdTree2::Impl {
  Adaptor adaptor;
  Index index;
  Impl(const Points2* pts, int leaf)
      : adaptor{pts}, index(2, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf))) {}
};

KdTree2::KdTree2(const PointsRef& points, int leaf_size)
    : points_(points), impl_(std::make_unique<Impl>(&points_, leaf_size < 1 ? 1 : leaf_size)) {}

KdTree2::~KdTree2() = default;
// The index holds a pointer to points_; a moved Points2 keeps its heap buffer, and the
// adaptor points at the member, so rebind it after a move.
KdTree2::KdTree2(KdTree2&& o) noexcept : points_(std::move(o.points_)), impl_(std::move(o.impl_)) {
  if (impl_) impl_->adaptor.pts = &points_;
}
KdTree2& KdTree2::operator=(KdTree2&& o) noexcept {
  points_ = std::move(o.points_);
  impl_ = std::move(o.impl_);
  if (impl_) impl_->adaptor.pts = &points_;
  return *this;
}

bool KdTree2::nearest(const Vec2& q, std::uint32_t* index, double* dist2, double max_dist2) const {
  if (points_.rows() == 0) return false;
  BoundedNearest rs(max_dist2);
  const double query[2] = {q.x(), q.y()};
  impl_->index.findNeighbors(rs, query, SearchParams());
  if (!rs.found()) return false;
  *index = rs.index();
  *dist2 = rs.worstDist();
  return true;
}

std::size_t KdTree2::knn(const Vec2& q, std::size_t k, std::uint32_t* indices, double* dists2) const {
  if (points_.rows() == 0 || k == 0) return 0;
  const double query[2] = {q.x(), q.y()};
  return impl_->index.knnSearch(query, k, indices, dists2);
}

std::vector<std::uint32_t> KdTree2::radius(const Vec2& q, double radius2) const {
  std::vector<std::uint32_t> out;
  if (points_.rows() == 0) return out;
  std::vector<RadiusMatch> matches;
  const double query[2] = {q.x(), q.y()};
  SearchParams params;
  params.sorted = false;
  impl_->index.radiusSearch(query, radius2, matches, params);
  out.reserve(matches.size());
  for (const auto& m : matches) out.push_back(m.first);
  return out;
}

}  // namespace lidarmap
