#include "lidarmap/correlative.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace lidarmap {

namespace {

constexpr int kMaxLinearCells = 1 << 12;  // w: +-4096 cells of translation
constexpr int kMaxHeadings = 1 << 20;
constexpr int kAutoMaxDepth = 8;
constexpr double kMaxRoots = double(1 << 22);
constexpr double kMaxExhaustiveLookups = 68719476736.0;  // 2^36
// |coordinate| / resolution beyond this cannot be indexed safely (and means a unit mistake).
constexpr double kMaxCellCoordinate = 1e12;

[[noreturn]] void fail(const std::string& message) { throw std::invalid_argument(message); }

std::string str(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void require_positive(double v, const char* name) {
  if (!(v > 0.0) || !std::isfinite(v)) fail(std::string(name) + " must be positive and finite (m), got " + str(v));
}

void require_cells(double rows, double cols) {
  if (!(rows * cols <= static_cast<double>(CorrelationGrid::kMaxCells)))
    fail("the correlation grid would have " + str(rows) + " x " + str(cols) + " cells, more than the cap of " +
         std::to_string(CorrelationGrid::kMaxCells) + " (2^24): use a coarser resolution or fewer points");
}

// A view of one level: level 0 is the field itself (pad 0).
struct LevelView {
  std::int64_t pad = 0, rows = 0, cols = 0;
  const std::uint16_t* cells = nullptr;
};

}  // namespace

struct CorrelationGrid::Cache {
  std::mutex mutex;
  std::vector<std::unique_ptr<Level>> levels;  // levels[h - 1] is level h, built in order
};

CorrelationGrid::CorrelationGrid(CorrelationGrid&&) noexcept = default;
CorrelationGrid& CorrelationGrid::operator=(CorrelationGrid&&) noexcept = default;
CorrelationGrid::~CorrelationGrid() = default;

namespace {

// Min squared distance from every cell centre to the points within `cutoff` of it, then the
// quantised Gaussian; cells farther than cutoff from every point are 0.
std::vector<std::uint16_t> likelihood_field(const PointsRef& points, std::int64_t rows, std::int64_t cols,
                                            double resolution, double origin_x, double origin_y, double sigma) {
  const double cutoff = 3.0 * sigma;
  const double cut2 = cutoff * cutoff;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> d2(static_cast<std::size_t>(rows * cols), inf);
  for (Eigen::Index k = 0; k < points.rows(); ++k) {
    const double px = points(k, 0), py = points(k, 1);
    // Cells whose centre may lie within cutoff, one more on each side against rounding: the
    // distance test below decides.
    const double u = (px - origin_x) / resolution - 0.5, v = (py - origin_y) / resolution - 0.5;
    const double reach = cutoff / resolution + 1.0;
    const double j0 = std::max(0.0, std::floor(u - reach)), j1 = std::min(double(cols - 1), std::ceil(u + reach));
    const double i0 = std::max(0.0, std::floor(v - reach)), i1 = std::min(double(rows - 1), std::ceil(v + reach));
    if (j0 > j1 || i0 > i1) continue;
    for (auto i = static_cast<std::int64_t>(i0); i <= static_cast<std::int64_t>(i1); ++i) {
      const double dy = origin_y + (double(i) + 0.5) * resolution - py;
      double* row = d2.data() + i * cols;
      for (auto j = static_cast<std::int64_t>(j0); j <= static_cast<std::int64_t>(j1); ++j) {
        const double dx = origin_x + (double(j) + 0.5) * resolution - px;
        const double e = dx * dx + dy * dy;
        if (e < row[j]) row[j] = e;
      }
    }
  }
  std::vector<std::uint16_t> cells(d2.size(), 0);
  const double inv = 1.0 / (2.0 * sigma * sigma);
  for (std::size_t c = 0; c < d2.size(); ++c)
    if (d2[c] <= cut2)
      cells[c] = static_cast<std::uint16_t>(std::lround(CorrelationGrid::kOne * std::exp(-d2[c] * inv)));
  return cells;
}

}  // namespace

CorrelationGrid CorrelationGrid::from_points(const PointsRef& points, double resolution, double sigma,
                                             double margin) {
  require_positive(resolution, "resolution");
  require_positive(sigma, "sigma");
  if (!(margin >= 0.0) || !std::isfinite(margin)) fail("margin must be >= 0 and finite (m), got " + str(margin));
  if (points.rows() == 0) fail("points must hold at least one map point");
  if (!points.allFinite()) fail("points must be finite (no NaN or inf)");
  const double xmin = points.col(0).minCoeff() - margin, xmax = points.col(0).maxCoeff() + margin;
  const double ymin = points.col(1).minCoeff() - margin, ymax = points.col(1).maxCoeff() + margin;
  for (const double c : {xmin, xmax, ymin, ymax})
    if (!(std::abs(c) / resolution < kMaxCellCoordinate))
      fail("points lie too far from the origin for resolution " + str(resolution) + " m (|x| or |y| = " +
           str(std::abs(c)) + " m): check the units");
  const double j0 = std::floor(xmin / resolution), j1 = std::floor(xmax / resolution);
  const double i0 = std::floor(ymin / resolution), i1 = std::floor(ymax / resolution);
  require_cells(i1 - i0 + 1, j1 - j0 + 1);
  CorrelationGrid g;
  g.rows_ = static_cast<std::int64_t>(i1 - i0) + 1;
  g.cols_ = static_cast<std::int64_t>(j1 - j0) + 1;
  g.resolution_ = resolution;
  g.origin_x_ = j0 * resolution;
  g.origin_y_ = i0 * resolution;
  g.sigma_ = sigma;
  g.cells_ = likelihood_field(points, g.rows_, g.cols_, resolution, g.origin_x_, g.origin_y_, sigma);
  g.cache_ = std::make_unique<Cache>();
  return g;
}

CorrelationGrid CorrelationGrid::from_probability(const ImageRef& probability, double resolution, double origin_x,
                                                  double origin_y, double sigma, double occupied) {
  require_positive(resolution, "resolution");
  require_positive(sigma, "sigma");
  if (!std::isfinite(origin_x) || !std::isfinite(origin_y))
    fail("origin must be finite (m), got (" + str(origin_x) + ", " + str(origin_y) + ")");
  if (!(occupied > 0.0 && occupied <= 1.0)) fail("occupied must be in (0, 1], got " + str(occupied));
  if (probability.rows() == 0 || probability.cols() == 0) fail("the probability image must not be empty");
  require_cells(double(probability.rows()), double(probability.cols()));
  if (!probability.allFinite()) fail("the probability image must be finite (no NaN or inf)");
  if (probability.minCoeff() < 0.0 || probability.maxCoeff() > 1.0)
    fail("the probability image must hold values in [0, 1], got [" + str(probability.minCoeff()) + ", " +
         str(probability.maxCoeff()) + "]");
  for (const double c : {origin_x, origin_y, origin_x + probability.cols() * resolution,
                         origin_y + probability.rows() * resolution})
    if (!(std::abs(c) / resolution < kMaxCellCoordinate))
      fail("the image lies too far from the origin for resolution " + str(resolution) + " m: check the units");
  const Eigen::Index n = (probability.array() >= occupied).count();
  Points2 centres(n, 2);
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < probability.rows(); ++i)
    for (Eigen::Index j = 0; j < probability.cols(); ++j)
      if (probability(i, j) >= occupied) {
        centres(k, 0) = origin_x + (double(j) + 0.5) * resolution;
        centres(k, 1) = origin_y + (double(i) + 0.5) * resolution;
        ++k;
      }
  CorrelationGrid g;
  g.rows_ = probability.rows();
  g.cols_ = probability.cols();
  g.resolution_ = resolution;
  g.origin_x_ = origin_x;
  g.origin_y_ = origin_y;
  g.sigma_ = sigma;
  g.cells_ = likelihood_field(centres, g.rows_, g.cols_, resolution, origin_x, origin_y, sigma);
  g.cache_ = std::make_unique<Cache>();
  return g;
}

double CorrelationGrid::value(std::int64_t i, std::int64_t j) const {
  if (i < 0 || j < 0 || i >= rows_ || j >= cols_) return 0.0;
  return cells_[static_cast<std::size_t>(i * cols_ + j)] / double(kOne);
}

double CorrelationGrid::value_at(double x, double y) const {
  const double j = std::floor((x - origin_x_) / resolution_), i = std::floor((y - origin_y_) / resolution_);
  if (!(i >= 0.0 && j >= 0.0 && i < double(rows_) && j < double(cols_))) return 0.0;
  return value(static_cast<std::int64_t>(i), static_cast<std::int64_t>(j));
}

const CorrelationGrid::Level& CorrelationGrid::level(int h) const {
  if (h < 1 || h > kMaxDepth)
    fail("level must be in [1, " + std::to_string(kMaxDepth) + "] (level 0 is cells()), got " + std::to_string(h));
  std::lock_guard<std::mutex> lock(cache_->mutex);
  auto& levels = cache_->levels;
  while (static_cast<int>(levels.size()) < h) {
    // Level l from level l - 1 by doubling: the 2^l window at (i, j) is the union of the four
    // 2^(l-1) windows at (i, j), (i, j + s), (i + s, j), (i + s, j + s), s = 2^(l-1); max along
    // x first, then along y. Cells outside the previous level's domain are 0.
    const int l = static_cast<int>(levels.size()) + 1;
    const std::int64_t s = std::int64_t(1) << (l - 1);
    LevelView prev{0, rows_, cols_, cells_.data()};
    if (l > 1) prev = {levels.back()->pad, levels.back()->rows, levels.back()->cols, levels.back()->cells.data()};
    auto next = std::make_unique<Level>();
    next->pad = static_cast<int>((std::int64_t(1) << l) - 1);
    next->rows = rows_ + next->pad;
    next->cols = cols_ + next->pad;
    // Cell (i, j) of a level is stored at (i + pad, j + pad); going from prev to next shifts
    // stored indices by delta = next.pad - prev.pad = s.
    const std::int64_t delta = next->pad - prev.pad;
    std::vector<std::uint16_t> tmp(static_cast<std::size_t>(prev.rows * next->cols), 0);  // prev rows, next cols
    for (std::int64_t r = 0; r < prev.rows; ++r) {
      const std::uint16_t* src = prev.cells + r * prev.cols;
      std::uint16_t* dst = tmp.data() + r * next->cols;
      for (std::int64_t c = 0; c < next->cols; ++c) {
        const std::int64_t a = c - delta, b = a + s;  // prev stored columns of (j) and (j + s)
        const std::uint16_t va = (a >= 0 && a < prev.cols) ? src[a] : 0;
        const std::uint16_t vb = (b >= 0 && b < prev.cols) ? src[b] : 0;
        dst[c] = std::max(va, vb);
      }
    }
    next->cells.assign(static_cast<std::size_t>(next->rows * next->cols), 0);
    for (std::int64_t r = 0; r < next->rows; ++r) {
      const std::int64_t a = r - delta, b = a + s;
      std::uint16_t* dst = next->cells.data() + r * next->cols;
      const bool ha = a >= 0 && a < prev.rows, hb = b >= 0 && b < prev.rows;
      const std::uint16_t* ra = ha ? tmp.data() + a * next->cols : nullptr;
      const std::uint16_t* rb = hb ? tmp.data() + b * next->cols : nullptr;
      for (std::int64_t c = 0; c < next->cols; ++c)
        dst[c] = std::max(ha ? ra[c] : std::uint16_t(0), hb ? rb[c] : std::uint16_t(0));
    }
    levels.push_back(std::move(next));
  }
  return *levels[static_cast<std::size_t>(h - 1)];
}

double correlative_angular_step(double resolution, double max_range) {
  require_positive(resolution, "resolution");
  if (!(max_range >= 0.0) || !std::isfinite(max_range))
    fail("max_range must be >= 0 and finite (m), got " + str(max_range));
  constexpr double kMaxStep = M_PI / 4.0;
  if (max_range <= resolution) return kMaxStep;
  return std::min(kMaxStep, std::acos(1.0 - resolution * resolution / (2.0 * max_range * max_range)));
}

namespace {

struct Candidate {
  std::int64_t sum = 0;     // bound (or exact score when a leaf), in units of 1 / kOne
  std::int32_t heading = 0;
  std::int16_t a = 0, b = 0;  // translation offsets in cells along x and y (|a|, |b| <= 4096)
  std::int8_t level = 0;      // the node covers translations [a, a + 2^level) x [b, b + 2^level)
};

// The discrete search: headings, translation window and the scan's points per heading.
class Search {
 public:
  Search(const CorrelationGrid& grid, const PointsRef& scan, const Pose2& centre, const CorrelativeOptions& o,
         bool exhaustive)
      : grid_(grid), scan_(scan), centre_(centre) {
    if (scan.rows() == 0) fail("scan must hold at least one point");
    if (!scan.allFinite()) fail("scan must be finite (no NaN or inf)");
    if (!std::isfinite(centre.x) || !std::isfinite(centre.y) || !std::isfinite(centre.theta))
      fail("centre must be a finite pose (x m, y m, theta rad)");
    if (!(o.linear_window >= 0.0) || !std::isfinite(o.linear_window))
      fail("linear_window must be >= 0 and finite (m), got " + str(o.linear_window));
    if (!(o.angular_window >= 0.0) || !std::isfinite(o.angular_window))
      fail("angular_window must be >= 0 and finite (rad; pi or more: every heading), got " + str(o.angular_window));
    if (!(o.angular_step >= 0.0) || !std::isfinite(o.angular_step))
      fail("angular_step must be >= 0 and finite (rad; 0: automatic), got " + str(o.angular_step));
    if (o.depth < 0 || o.depth > CorrelationGrid::kMaxDepth)
      fail("depth must be in [0, " + std::to_string(CorrelationGrid::kMaxDepth) + "] (0: automatic), got " +
           std::to_string(o.depth));
    if (!(o.min_score >= 0.0 && o.min_score <= 1.0)) fail("min_score must be in [0, 1], got " + str(o.min_score));
    const double r = grid.resolution();

    const double q = o.linear_window / r;
    if (!(q <= kMaxLinearCells))
      fail("linear_window / resolution = " + str(q) + " cells, more than the cap of " +
           std::to_string(kMaxLinearCells) + ": narrow the window or coarsen the grid");
    w_ = static_cast<int>(std::ceil(q - 1e-9 * std::max(1.0, q)));  // 0.5 / 0.05 is 10 cells, not 11
    if (w_ < 0) w_ = 0;

    double max_range = 0.0;
    for (Eigen::Index k = 0; k < scan.rows(); ++k) max_range = std::max(max_range, scan.row(k).norm());
    const double s0 = o.angular_step > 0.0 ? o.angular_step : correlative_angular_step(r, max_range);
    if (o.angular_window >= M_PI) {
      const double n = std::ceil(2.0 * M_PI / s0 - 1e-9);
      if (!(n <= kMaxHeadings)) too_many_headings(n);
      headings_ = std::max(1, static_cast<int>(n));
      step_ = 2.0 * M_PI / headings_;
      first_ = -(headings_ / 2);
    } else {
      const double K = std::ceil(o.angular_window / s0 - 1e-9);
      if (!(2.0 * K + 1.0 <= kMaxHeadings)) too_many_headings(2.0 * K + 1.0);
      const int k = std::max(0, static_cast<int>(K));
      headings_ = 2 * k + 1;
      step_ = k > 0 ? o.angular_window / k : s0;
      first_ = -k;
    }

    const double side = 2.0 * w_ + 1.0;
    if (exhaustive) {
      if (!(side * side * headings_ * double(scan.rows()) <= kMaxExhaustiveLookups))
        fail("the exhaustive search would make " + str(side * side * headings_ * double(scan.rows())) +
             " look-ups, more than the cap of 2^36: narrow the windows (match() has no such cap)");
    } else {
      int needed = 0;  // smallest depth whose blocks cover the window: one root per heading
      while ((1 << needed) < 2 * w_ + 1) ++needed;
      depth_ = o.depth > 0 ? std::min(o.depth, needed) : std::min(needed, kAutoMaxDepth);
      auto roots = [&](int d) {
        const double per_axis = std::ceil(side / double(1 << d));
        return per_axis * per_axis * headings_;
      };
      if (o.depth == 0)  // deeper than kAutoMaxDepth only when the roots would not fit
        while (roots(depth_) > kMaxRoots && depth_ < needed) ++depth_;
      if (roots(depth_) > kMaxRoots)
        fail("the search would start from " + str(roots(depth_)) + " nodes, more than the cap of 2^22: raise depth, " +
             "narrow the windows or raise angular_step");
    }
    levels_.resize(static_cast<std::size_t>(depth_) + 1);
    levels_[0] = {0, grid.rows(), grid.cols(), grid.cells().data()};
    for (int h = 1; h <= depth_; ++h) {
      const auto& L = grid.level(h);
      levels_[static_cast<std::size_t>(h)] = {L.pad, L.rows, L.cols, L.cells.data()};
    }
    const double total = double(scan.rows()) * CorrelationGrid::kOne;
    total_ = total;
    // Sums below this are below min_score whatever the rounding of the final division.
    threshold_ = static_cast<std::int64_t>(std::floor(o.min_score * total)) - 1;
    min_score_ = o.min_score;
    // Each heading's cells are computed once and kept (best first returns to headings in any
    // order), unless that would take more than kMaxKeptCells entries: then one heading's.
    const std::size_t per = static_cast<std::size_t>(scan.rows());
    keep_ = !exhaustive && per * static_cast<std::size_t>(headings_) <= kMaxKeptCells;
    cells_.resize(keep_ ? per * static_cast<std::size_t>(headings_) : per);
    counts_.assign(keep_ ? static_cast<std::size_t>(headings_) : 0, -1);
  }

  int headings() const { return headings_; }
  int w() const { return w_; }
  int depth() const { return depth_; }
  std::int64_t threshold() const { return threshold_; }

  // The scan's cells at heading k with the centre's translation, less the points that no
  // offset of the window can bring into the grid at any level (they add 0 everywhere).
  void discretise(int k) {
    if (k == current_) return;
    current_ = k;
    std::array<std::int32_t, 2>* out = cells_.data();
    if (keep_) {
      out += static_cast<std::size_t>(k) * static_cast<std::size_t>(scan_.rows());
      if (counts_[static_cast<std::size_t>(k)] >= 0) {
        at_ = out;
        count_ = static_cast<std::size_t>(counts_[static_cast<std::size_t>(k)]);
        return;
      }
    }
    const double theta = centre_.theta + double(first_ + k) * step_;
    const double c = std::cos(theta), s = std::sin(theta);
    const double r = grid_.resolution();
    const double reach = double(w_) + double(levels_.back().pad);
    const double lo = -reach - 1.0, hi_i = double(grid_.rows()) + w_, hi_j = double(grid_.cols()) + w_;
    const double ox = grid_.origin_x(), oy = grid_.origin_y();
    // floor(t) for t in [lo, hi): the bounds are whole numbers, so testing t tests floor(t);
    // the cast and compare avoid a call to floor() on targets without a rounding instruction.
    auto floor_int = [](double t) {
      const auto q = static_cast<std::int32_t>(t);
      return static_cast<std::int32_t>(q - (t < double(q)));
    };
    const double cx = centre_.x, cy = centre_.y;
    const Eigen::Index n_points = scan_.rows();
    std::size_t m = 0;
    for (Eigen::Index n = 0; n < n_points; ++n) {
      const double px = scan_(n, 0), py = scan_(n, 1);
      const double u = (c * px - s * py + cx - ox) / r, v = (s * px + c * py + cy - oy) / r;
      if (v >= lo && v < hi_i && u >= lo && u < hi_j) out[m++] = {floor_int(v), floor_int(u)};
    }
    count_ = m;
    at_ = out;
    if (keep_) counts_[static_cast<std::size_t>(k)] = static_cast<std::int64_t>(m);
  }

  // Sum of level h over the current heading's cells shifted by (a, b) cells. Given a
  // `floor`, the sum may stop early, below the floor, as soon as the points left (kOne at
  // most each) cannot lift it to the floor: a node below min_score is dropped whatever its
  // exact bound, and a sum that reaches the floor is always exact.
  std::int64_t score(int h, int a, int b, std::int64_t floor = -1) const {
    const LevelView& L = levels_[static_cast<std::size_t>(h)];
    const std::int64_t di = b + L.pad, dj = a + L.pad;
    const auto rows = static_cast<std::uint64_t>(L.rows), cols = static_cast<std::uint64_t>(L.cols);
    std::int64_t sum = 0;
    const std::uint16_t* cells = L.cells;
    const std::array<std::int32_t, 2>* p = at_;
    constexpr std::size_t kChunk = 32;  // points between checks of the floor
    std::int64_t left = static_cast<std::int64_t>(count_) * CorrelationGrid::kOne;
    for (std::size_t n0 = 0; n0 < count_; n0 += kChunk) {
      const std::size_t n1 = std::min(count_, n0 + kChunk);
      for (std::size_t n = n0; n < n1; ++n) {
        const auto i = static_cast<std::uint64_t>(p[n][0] + di), j = static_cast<std::uint64_t>(p[n][1] + dj);
        if (i < rows && j < cols) sum += cells[i * cols + j];
      }
      left -= static_cast<std::int64_t>(n1 - n0) * CorrelationGrid::kOne;
      if (sum + left < floor) return sum;  // cannot reach the floor: below it, as the exact sum
    }
    return sum;
  }

  CorrelativeResult result(const Candidate* best, std::size_t candidates) const {
    CorrelativeResult out;
    out.candidates = candidates;
    out.angular_step = step_;
    out.headings = headings_;
    out.linear_cells = w_;
    out.depth = depth_;
    out.pose = centre_;
    if (best) {
      const double score = double(best->sum) / total_;
      if (score >= min_score_) {
        const double r = grid_.resolution();
        out.pose = Pose2(centre_.x + best->a * r, centre_.y + best->b * r,
                         wrap_angle(centre_.theta + double(first_ + best->heading) * step_));
        out.score = score;
        out.found = true;
      }
    }
    return out;
  }

 private:
  [[noreturn]] static void too_many_headings(double n) {
    fail("the angular window would take " + str(n) + " headings, more than the cap of " +
         std::to_string(kMaxHeadings) + ": raise angular_step or narrow angular_window");
  }

  const CorrelationGrid& grid_;
  const PointsRef& scan_;
  Pose2 centre_;
  int w_ = 0, headings_ = 1, first_ = 0, depth_ = 0, current_ = -1;
  double step_ = 0.0, total_ = 1.0, min_score_ = 0.0;
  std::int64_t threshold_ = -1;
  std::vector<LevelView> levels_;
  static constexpr std::size_t kMaxKeptCells = std::size_t(1) << 24;  // 128 MiB of cells
  // The scan's cells per heading (rows() slots each when kept, else one heading's); the
  // current heading's are the count_ from at_; counts_[k] < 0: heading k not computed yet.
  std::vector<std::array<std::int32_t, 2>> cells_;
  std::vector<std::int64_t> counts_;
  const std::array<std::int32_t, 2>* at_ = nullptr;
  bool keep_ = false;
  std::size_t count_ = 0;
};

}  // namespace

CorrelativeResult match(const CorrelationGrid& grid, const PointsRef& scan, const Pose2& centre,
                        const CorrelativeOptions& options) {
  Search search(grid, scan, centre, options, false);
  const int w = search.w(), depth = search.depth();
  const int block = 1 << depth;
  const std::int64_t threshold = search.threshold();
  std::size_t scored = 0;

  // Best first: the open node of highest bound is expanded next, so a candidate reaching the
  // top has a score no other open node can beat (the exact maximum), and only nodes whose
  // bound is at least the maximum are ever expanded. On equal bounds candidates come first.
  auto lower = [](const Candidate& x, const Candidate& y) {
    return x.sum < y.sum || (x.sum == y.sum && x.level > y.level);
  };
  std::vector<Candidate> open;
  const int per_axis = (2 * w + 1 + block - 1) / block;
  open.reserve(static_cast<std::size_t>(search.headings()) * static_cast<std::size_t>(per_axis * per_axis) + 256);
  // Roots: blocks of block x block translations at every heading, scored on the top level.
  for (int k = 0; k < search.headings(); ++k) {
    search.discretise(k);
    for (int a = -w; a <= w; a += block)
      for (int b = -w; b <= w; b += block) {
        const std::int64_t bound = search.score(depth, a, b, threshold);
        ++scored;
        if (bound >= threshold)
          open.push_back({bound, k, static_cast<std::int16_t>(a), static_cast<std::int16_t>(b),
                          static_cast<std::int8_t>(depth)});
      }
  }
  std::make_heap(open.begin(), open.end(), lower);
  while (!open.empty()) {
    std::pop_heap(open.begin(), open.end(), lower);
    const Candidate node = open.back();
    open.pop_back();
    if (node.level == 0) return search.result(&node, scored);  // a candidate: its bound is its score
    search.discretise(node.heading);
    const int h = node.level - 1, half = 1 << h;
    for (int da = 0; da <= half; da += half)
      for (int db = 0; db <= half; db += half) {
        const int a = node.a + da, b = node.b + db;
        if (a > w || b > w) continue;
        const std::int64_t bound = search.score(h, a, b, threshold);
        ++scored;
        if (bound < threshold) continue;
        open.push_back({bound, node.heading, static_cast<std::int16_t>(a), static_cast<std::int16_t>(b),
                        static_cast<std::int8_t>(h)});
        std::push_heap(open.begin(), open.end(), lower);
      }
  }
  return search.result(nullptr, scored);  // every candidate below min_score
}

CorrelativeResult match_exhaustive(const CorrelationGrid& grid, const PointsRef& scan, const Pose2& centre,
                                   const CorrelativeOptions& options) {
  Search search(grid, scan, centre, options, true);
  const int w = search.w();
  Candidate best;
  best.sum = -1;
  std::size_t scored = 0;
  for (int k = 0; k < search.headings(); ++k) {
    search.discretise(k);
    for (int a = -w; a <= w; ++a)
      for (int b = -w; b <= w; ++b) {
        const std::int64_t s = search.score(0, a, b);
        if (s > best.sum) best = {s, k, static_cast<std::int16_t>(a), static_cast<std::int16_t>(b), 0};
      }
    scored += static_cast<std::size_t>(2 * w + 1) * static_cast<std::size_t>(2 * w + 1);
  }
  return search.result(&best, scored);
}

double correlative_score(const CorrelationGrid& grid, const PointsRef& scan, const Pose2& pose) {
  if (scan.rows() == 0) fail("scan must hold at least one point");
  if (!scan.allFinite()) fail("scan must be finite (no NaN or inf)");
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.theta))
    fail("pose must be finite (x m, y m, theta rad)");
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  std::int64_t sum = 0;
  for (Eigen::Index n = 0; n < scan.rows(); ++n) {
    const double px = scan(n, 0), py = scan(n, 1);
    const double x = c * px - s * py + pose.x, y = s * px + c * py + pose.y;
    const double v = grid.value_at(x, y);
    sum += std::lround(v * CorrelationGrid::kOne);
  }
  return double(sum) / (double(scan.rows()) * CorrelationGrid::kOne);
}

}  // namespace lidarmap
