#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

#include "lidarmap/correlative.hpp"
#include "synthetic.hpp"

using namespace lidarmap;

namespace {

// An asymmetric room of 8 m x 6 m with a nook, a pillar and a free-standing wall: no two
// poses see the same walls.
std::vector<synth::Segment> big_room() {
  std::vector<Vec2> poly = {{-4, -3}, {4, -3}, {4, 1}, {2.5, 1}, {2.5, 3}, {-4, 3}};
  std::vector<synth::Segment> s;
  for (std::size_t i = 0; i < poly.size(); ++i) s.push_back({poly[i], poly[(i + 1) % poly.size()]});
  const Vec2 c(-1.5, 0.8);
  const double h = 0.3;
  s.push_back({c + Vec2(-h, -h), c + Vec2(h, -h)});
  s.push_back({c + Vec2(h, -h), c + Vec2(h, h)});
  s.push_back({c + Vec2(h, h), c + Vec2(-h, h)});
  s.push_back({c + Vec2(-h, h), c + Vec2(-h, -h)});
  s.push_back({{1.0, -3.0}, {1.0, -1.8}});
  return s;
}

// Map points every `spacing` m along the segments.
Points2 sample(const std::vector<synth::Segment>& segs, double spacing) {
  std::vector<Vec2> pts;
  for (const auto& s : segs) {
    const int n = std::max(1, static_cast<int>(std::ceil((s.b - s.a).norm() / spacing)));
    for (int k = 0; k <= n; ++k) pts.push_back(s.a + (s.b - s.a) * (double(k) / n));
  }
  Points2 p(static_cast<Eigen::Index>(pts.size()), 2);
  for (std::size_t k = 0; k < pts.size(); ++k) p.row(static_cast<Eigen::Index>(k)) = pts[k].transpose();
  return p;
}

// A 360 degree scan of n beams from `pose`, points in the sensor frame, Gaussian range noise.
Points2 scan_of(const std::vector<synth::Segment>& segs, const Pose2& pose, int n, double noise, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Points2 p(n, 2);
  int m = 0;
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * M_PI * k / n;
    double r = synth::cast(segs, pose.translation(), pose.theta + a);
    if (!std::isfinite(r)) continue;
    r += noise * g(rng);
    p(m, 0) = r * std::cos(a);
    p(m, 1) = r * std::sin(a);
    ++m;
  }
  p.conservativeResize(m, 2);
  return p;
}

// The field by brute force: every cell against every point.
std::vector<std::uint16_t> brute_field(const Points2& pts, std::int64_t rows, std::int64_t cols, double res, double ox,
                                       double oy, double sigma) {
  std::vector<std::uint16_t> out(static_cast<std::size_t>(rows * cols));
  for (std::int64_t i = 0; i < rows; ++i)
    for (std::int64_t j = 0; j < cols; ++j) {
      const double cx = ox + (double(j) + 0.5) * res, cy = oy + (double(i) + 0.5) * res;
      double d2 = std::numeric_limits<double>::infinity();
      for (Eigen::Index k = 0; k < pts.rows(); ++k) {
        const double dx = cx - pts(k, 0), dy = cy - pts(k, 1);
        d2 = std::min(d2, dx * dx + dy * dy);
      }
      const double v = d2 <= 9.0 * sigma * sigma ? std::exp(-d2 / (2 * sigma * sigma)) : 0.0;
      out[static_cast<std::size_t>(i * cols + j)] = static_cast<std::uint16_t>(std::lround(65535.0 * v));
    }
  return out;
}

// A candidate's score computed independently of the matcher: rotate, floor, shift, look up.
double candidate_score(const CorrelationGrid& g, const Points2& scan, const Pose2& centre, double theta, long a,
                       long b) {
  const double c = std::cos(theta), s = std::sin(theta);
  double sum = 0;
  for (Eigen::Index k = 0; k < scan.rows(); ++k) {
    const double x = c * scan(k, 0) - s * scan(k, 1) + centre.x, y = s * scan(k, 0) + c * scan(k, 1) + centre.y;
    const auto j = static_cast<std::int64_t>(std::floor((x - g.origin_x()) / g.resolution())) + a;
    const auto i = static_cast<std::int64_t>(std::floor((y - g.origin_y()) / g.resolution())) + b;
    if (i >= 0 && j >= 0 && i < g.rows() && j < g.cols()) sum += g.cells()[static_cast<std::size_t>(i * g.cols() + j)];
  }
  return sum / (double(scan.rows()) * 65535.0);
}

// The result's pose as a candidate (heading index and cell offsets), scored independently.
double rescore(const CorrelationGrid& g, const Points2& scan, const Pose2& centre, const CorrelativeResult& r) {
  const long a = std::lround((r.pose.x - centre.x) / g.resolution());
  const long b = std::lround((r.pose.y - centre.y) / g.resolution());
  const long k = std::lround(wrap_angle(r.pose.theta - centre.theta) / r.angular_step);
  EXPECT_NEAR(r.pose.x, centre.x + a * g.resolution(), 1e-9);
  EXPECT_NEAR(r.pose.y, centre.y + b * g.resolution(), 1e-9);
  EXPECT_LE(std::labs(a), r.linear_cells);
  EXPECT_LE(std::labs(b), r.linear_cells);
  return candidate_score(g, scan, centre, centre.theta + double(k) * r.angular_step, a, b);
}

double angle_error(double a, double b) { return std::abs(wrap_angle(a - b)); }

}  // namespace

TEST(Correlative, FieldEqualsBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.6, 0.9);
  Points2 pts(25, 2);
  for (Eigen::Index k = 0; k < pts.rows(); ++k) pts.row(k) << u(rng), u(rng) * 0.7;
  for (const double sigma : {0.03, 0.08}) {
    const double res = 0.05, margin = 0.3;
    const auto g = CorrelationGrid::from_points(pts, res, sigma, margin);
    // Cell edges on multiples of the resolution; the box grown by the margin is covered.
    EXPECT_NEAR(g.origin_x() / res, std::round(g.origin_x() / res), 1e-9);
    EXPECT_NEAR(g.origin_y() / res, std::round(g.origin_y() / res), 1e-9);
    EXPECT_LE(g.origin_x(), pts.col(0).minCoeff() - margin);
    EXPECT_GE(g.origin_x() + g.cols() * res, pts.col(0).maxCoeff() + margin);
    EXPECT_LE(g.origin_y(), pts.col(1).minCoeff() - margin);
    EXPECT_GE(g.origin_y() + g.rows() * res, pts.col(1).maxCoeff() + margin);
    const auto ref = brute_field(pts, g.rows(), g.cols(), res, g.origin_x(), g.origin_y(), sigma);
    int nonzero = 0;
    for (std::size_t c = 0; c < ref.size(); ++c) {
      ASSERT_NEAR(g.cells()[c], ref[c], 1) << "cell " << c;
      nonzero += ref[c] > 0;
    }
    EXPECT_GT(nonzero, 50);
    EXPECT_LT(nonzero, static_cast<int>(ref.size()));  // the cut-off at 3 sigma is there
    // value_at reads the cell holding (x, y); 0 outside.
    EXPECT_DOUBLE_EQ(g.value_at(g.origin_x() + 2.5 * res, g.origin_y() + 1.5 * res), ref[g.cols() + 2] / 65535.0);
    EXPECT_EQ(g.value_at(g.origin_x() - 0.01, g.origin_y() + 0.1), 0.0);
  }
}

TEST(Correlative, LevelsAreWindowMaxima) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Points2 pts(12, 2);
  for (Eigen::Index k = 0; k < pts.rows(); ++k) pts.row(k) << u(rng) * 0.9, u(rng) * 0.6;
  const auto g = CorrelationGrid::from_points(pts, 0.05, 0.04, 0.1);
  for (int h = 1; h <= 4; ++h) {
    const auto& L = g.level(h);
    const std::int64_t win = std::int64_t(1) << h;
    ASSERT_EQ(L.pad, win - 1);
    ASSERT_EQ(L.rows, g.rows() + win - 1);
    ASSERT_EQ(L.cols, g.cols() + win - 1);
    for (std::int64_t i = -L.pad; i < g.rows(); ++i)
      for (std::int64_t j = -L.pad; j < g.cols(); ++j) {
        double m = 0;
        for (std::int64_t di = 0; di < win; ++di)
          for (std::int64_t dj = 0; dj < win; ++dj) m = std::max(m, g.value(i + di, j + dj));
        ASSERT_EQ(L.cells[static_cast<std::size_t>((i + L.pad) * L.cols + j + L.pad)] / 65535.0, m)
            << "level " << h << " cell " << i << ", " << j;
      }
  }
  EXPECT_THROW(g.level(0), std::invalid_argument);
  EXPECT_THROW(g.level(CorrelationGrid::kMaxDepth + 1), std::invalid_argument);
}

// Branch and bound stops scoring a node as soon as its points left cannot lift it to
// min_score: with thresholds at, just above and below the best score, and scans of many
// chunks of points, it still finds exactly what the exhaustive search finds.
TEST(Correlative, MinScoreCutsEqualExhaustive) {
  const auto segs = big_room();
  const auto map = sample(segs, 0.02);
  const auto grid = CorrelationGrid::from_points(map, 0.05, 0.05, 0.2);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ux(-3.0, 3.0), uy(-2.5, 2.5), ut(-M_PI, M_PI), uo(-0.3, 0.3);
  const double factors[] = {0.3, 0.8, 0.97, 1.0, 1.002};
  int found = 0, not_found = 0;
  for (int seed = 0; seed < 20; ++seed) {
    const Pose2 truth(ux(rng), uy(rng), ut(rng));
    const Points2 scan = scan_of(segs, truth, 70 + seed * 13, 0.01 + 0.02 * (seed % 3), rng);
    const Pose2 centre(truth.x + uo(rng), truth.y + uo(rng), truth.theta + uo(rng));
    CorrelativeOptions o;
    o.linear_window = 0.05 * (2 + seed % 6);
    o.angular_window = 0.05 + 0.04 * (seed % 3);
    o.angular_step = 0.02;
    const double best = match_exhaustive(grid, scan, centre, o).score;
    for (const double f : factors) {
      o.min_score = std::min(1.0, f * best);
      const auto bb = match(grid, scan, centre, o);
      const auto ex = match_exhaustive(grid, scan, centre, o);
      ASSERT_EQ(bb.found, ex.found) << "seed " << seed << " min_score " << o.min_score;
      ASSERT_EQ(bb.score, ex.score) << "seed " << seed << " min_score " << o.min_score;
      if (ex.found) {
        EXPECT_EQ(rescore(grid, scan, centre, bb), bb.score) << "seed " << seed;
      } else {
        EXPECT_EQ(bb.pose.x, centre.x);
      }
      found += ex.found;
      not_found += !ex.found;
    }
  }
  EXPECT_GT(found, 40);
  EXPECT_GT(not_found, 10);
}

TEST(Correlative, BranchAndBoundEqualsExhaustive) {
  const auto segs = big_room();
  const auto map = sample(segs, 0.02);
  const auto grid = CorrelationGrid::from_points(map, 0.05, 0.05, 0.2);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(-3.0, 3.0), uy(-2.5, 2.5), ut(-M_PI, M_PI), uo(-0.5, 0.5);
  int checked = 0, unique_best = 0;
  for (int seed = 0; seed < 60; ++seed) {
    const Pose2 truth(ux(rng), uy(rng), ut(rng));
    const Points2 scan = scan_of(segs, truth, 30 + seed % 5 * 20, 0.01, rng);
    const Pose2 centre(truth.x + uo(rng), truth.y + uo(rng), truth.theta + uo(rng));
    CorrelativeOptions o;
    o.linear_window = 0.05 * (seed % 7);           // 0 to 6 cells
    o.angular_window = 0.02 + 0.03 * (seed % 4);  // 1 to several headings
    o.angular_step = 0.02;
    o.depth = seed % 5;  // 0: automatic, otherwise 1..4 (clamped to the window)
    o.min_score = seed % 6 == 5 ? 0.3 : 0.0;
    const auto bb = match(grid, scan, centre, o);
    const auto ex = match_exhaustive(grid, scan, centre, o);
    ASSERT_EQ(bb.found, ex.found) << "seed " << seed;
    ASSERT_EQ(bb.score, ex.score) << "seed " << seed;
    EXPECT_EQ(bb.headings, ex.headings);
    EXPECT_EQ(bb.linear_cells, ex.linear_cells);
    if (ex.found) {
      EXPECT_EQ(rescore(grid, scan, centre, bb), bb.score) << "seed " << seed;
      EXPECT_EQ(rescore(grid, scan, centre, ex), ex.score) << "seed " << seed;
      unique_best += bb.pose.x == ex.pose.x && bb.pose.y == ex.pose.y && bb.pose.theta == ex.pose.theta;
    } else {
      EXPECT_EQ(bb.pose.x, centre.x);
      EXPECT_EQ(bb.score, 0.0);
    }
    const std::size_t side = 2 * ex.linear_cells + 1;
    EXPECT_EQ(ex.candidates, side * side * ex.headings);
    ++checked;
  }
  EXPECT_EQ(checked, 60);
  EXPECT_GT(unique_best, 30);  // ties aside the poses are the same
}

TEST(Correlative, BranchAndBoundEqualsExhaustiveOnRandomFields) {
  // Unstructured maps and scans: the bounds, not the geometry, must carry the search.
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int seed = 0; seed < 40; ++seed) {
    Points2 map(40, 2), scan(15 + seed, 2);
    for (Eigen::Index k = 0; k < map.rows(); ++k) map.row(k) << u(rng), u(rng);
    for (Eigen::Index k = 0; k < scan.rows(); ++k) scan.row(k) << 1.2 * u(rng), 1.2 * u(rng);
    const auto grid = CorrelationGrid::from_points(map, 0.04, 0.03 + 0.02 * (seed % 3), 0.1);
    CorrelativeOptions o;
    o.linear_window = 0.04 * (3 + seed % 9);
    o.angular_window = seed % 4 == 0 ? M_PI : 0.3;
    o.angular_step = 0.1;
    o.depth = seed % 3 == 0 ? 0 : 1 + seed % 6;
    const Pose2 centre(0.3 * u(rng), 0.3 * u(rng), u(rng));
    const auto bb = match(grid, scan, centre, o);
    const auto ex = match_exhaustive(grid, scan, centre, o);
    ASSERT_TRUE(ex.found);
    ASSERT_EQ(bb.score, ex.score) << "seed " << seed;
    EXPECT_EQ(rescore(grid, scan, centre, bb), bb.score) << "seed " << seed;
    EXPECT_GT(bb.score, 0.0);
    if (o.angular_window >= M_PI) {
      EXPECT_EQ(bb.headings, static_cast<int>(std::ceil(2 * M_PI / 0.1)));
    }
  }
}

TEST(Correlative, FindsScanFarFromTheCentre) {
  const auto segs = big_room();
  const auto grid = CorrelationGrid::from_points(sample(segs, 0.02), 0.05, 0.05, 0.2);
  std::mt19937 rng(21);
  const double res = grid.resolution();
  for (const Pose2 truth : {Pose2(0.7, -1.2, 0.4), Pose2(-2.6, 1.9, -2.5), Pose2(2.2, -0.4, 1.9)}) {
    const Points2 scan = scan_of(segs, truth, 360, 0.01, rng);
    // The centre 1.5 m and 60 degrees away from the truth.
    const Pose2 centre(truth.x + 1.5 * std::cos(1.0), truth.y - 1.5 * std::sin(1.0), truth.theta + M_PI / 3);
    CorrelativeOptions o;
    o.linear_window = 1.7;
    o.angular_window = 1.2;
    const auto r = match(grid, scan, centre, o);
    ASSERT_TRUE(r.found);
    EXPECT_LE(std::abs(r.pose.x - truth.x), res) << truth.x << " " << truth.y;
    EXPECT_LE(std::abs(r.pose.y - truth.y), res);
    EXPECT_LE(angle_error(r.pose.theta, truth.theta), r.angular_step);
    EXPECT_GT(r.score, 0.5);
    // Far fewer nodes than candidates.
    const double all = double(2 * r.linear_cells + 1) * (2 * r.linear_cells + 1) * r.headings;
    EXPECT_LT(double(r.candidates), all / 20) << r.candidates << " of " << all;
  }
}

TEST(Correlative, FindsAFortyPointScanWithAnyHeading) {
  const auto segs = big_room();
  const auto grid = CorrelationGrid::from_points(sample(segs, 0.02), 0.05, 0.05, 0.2);
  std::mt19937 rng(23);
  const Pose2 truth(-0.8, -1.4, 2.2);
  const Points2 scan = scan_of(segs, truth, 40, 0.01, rng);
  ASSERT_EQ(scan.rows(), 40);
  CorrelativeOptions o;
  o.linear_window = 1.0;
  o.angular_window = M_PI;
  const Pose2 centre(truth.x + 0.8, truth.y - 0.6, 0.0);
  const auto r = match(grid, scan, centre, o);
  ASSERT_TRUE(r.found);
  EXPECT_LE(std::abs(r.pose.x - truth.x), grid.resolution());
  EXPECT_LE(std::abs(r.pose.y - truth.y), grid.resolution());
  EXPECT_LE(angle_error(r.pose.theta, truth.theta), r.angular_step);
  EXPECT_GT(r.score, 0.5);
}

TEST(Correlative, StraightWallLeavesOnlyTheAlongWallShift) {
  // One wall along y = 0 from x = -5 to 5; the sensor 1 m from it sees 3 m of it. Sliding
  // along x keeps the score: the result must lie on the line y = 1, heading 0.
  const std::vector<synth::Segment> wall = {{{-5.0, 0.0}, {5.0, 0.0}}};
  const auto grid = CorrelationGrid::from_points(sample(wall, 0.01), 0.05, 0.05, 0.2);
  Points2 scan(61, 2);
  for (int k = 0; k <= 60; ++k) scan.row(k) << -1.5 + 0.05 * k + 0.013, -1.0;  // sensor frame, heading 0
  const Pose2 truth(0.013, 1.0, 0.0);
  CorrelativeOptions o;
  o.linear_window = 0.6;
  o.angular_window = 0.3;  // the automatic step: about one cell at the scan's ends
  for (const Pose2 centre : {Pose2(0.3, 1.22, 0.1), Pose2(-0.4, 0.81, -0.17)}) {
    const auto r = match(grid, scan, centre, o);
    const auto ex = match_exhaustive(grid, scan, centre, o);
    ASSERT_TRUE(r.found);
    EXPECT_EQ(r.score, ex.score);
    // On the ambiguity line (within one cell across it and one heading step)...
    EXPECT_LE(std::abs(r.pose.y - truth.y), grid.resolution());
    EXPECT_LE(angle_error(r.pose.theta, truth.theta), r.angular_step);
    // ...and a shift along the wall scores the same.
    const Pose2 shifted(r.pose.x + 0.25, r.pose.y, r.pose.theta);
    EXPECT_NEAR(correlative_score(grid, scan, shifted), r.score, 1e-3);
  }
}

TEST(Correlative, ProbabilityImageAgreesWithPoints) {
  const double res = 0.05, sigma = 0.06;
  // Map points at cell centres: the image of those cells gives exactly the same field.
  const double ox = -1.0, oy = -0.5;
  const std::int64_t rows = 30, cols = 44;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> image(rows, cols);
  image.setConstant(0.5);  // unknown
  std::vector<Vec2> centres;
  for (std::int64_t j = 3; j < 40; ++j) {
    image(5, j) = 0.9;
    centres.emplace_back(ox + (j + 0.5) * res, oy + 5.5 * res);
  }
  for (std::int64_t i = 5; i < 27; ++i) {
    image(i, 20) = 0.7;
    centres.emplace_back(ox + 20.5 * res, oy + (i + 0.5) * res);
  }
  image(25, 30) = 0.6;  // below `occupied`: not a map point
  image(2, 2) = 0.0;    // free
  const auto from_image = CorrelationGrid::from_probability(image, res, ox, oy, sigma, 0.65);
  EXPECT_EQ(from_image.rows(), rows);
  EXPECT_EQ(from_image.cols(), cols);
  Points2 pts(static_cast<Eigen::Index>(centres.size()), 2);
  for (std::size_t k = 0; k < centres.size(); ++k) pts.row(static_cast<Eigen::Index>(k)) = centres[k].transpose();
  const auto ref = brute_field(pts, rows, cols, res, ox, oy, sigma);
  for (std::size_t c = 0; c < ref.size(); ++c) ASSERT_NEAR(from_image.cells()[c], ref[c], 1) << "cell " << c;
  EXPECT_EQ(from_image.value(25, 30), 0.0);

  // Points anywhere, rasterised into an image on the point-built grid's cells: the fields
  // differ by at most the field's slope times half a cell's diagonal (plus the step at 3 sigma).
  std::mt19937 rng(31);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Points2 free_pts(60, 2);
  for (Eigen::Index k = 0; k < free_pts.rows(); ++k) free_pts.row(k) << u(rng), 0.5 * u(rng);
  const auto g = CorrelationGrid::from_points(free_pts, res, sigma, 0.4);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> raster(g.rows(), g.cols());
  raster.setZero();
  for (Eigen::Index k = 0; k < free_pts.rows(); ++k)
    raster(static_cast<Eigen::Index>(std::floor((free_pts(k, 1) - g.origin_y()) / res)),
           static_cast<Eigen::Index>(std::floor((free_pts(k, 0) - g.origin_x()) / res))) = 1.0;
  const auto gi = CorrelationGrid::from_probability(raster, res, g.origin_x(), g.origin_y(), sigma, 0.65);
  ASSERT_EQ(gi.rows(), g.rows());
  ASSERT_EQ(gi.cols(), g.cols());
  const double slope = 1.0 / (sigma * std::sqrt(std::exp(1.0)));
  const double bound = slope * res / std::sqrt(2.0) + std::exp(-4.5) + 1.0 / 65535;
  double worst = 0.0, mean = 0.0;
  for (std::int64_t i = 0; i < g.rows(); ++i)
    for (std::int64_t j = 0; j < g.cols(); ++j) {
      const double d = std::abs(g.value(i, j) - gi.value(i, j));
      worst = std::max(worst, d);
      mean += d;
    }
  mean /= double(g.rows() * g.cols());
  EXPECT_LE(worst, bound);
  EXPECT_LT(mean, 0.05);
  // Matching the scan against either finds the same pose.
  CorrelativeOptions o;
  o.linear_window = 0.3;
  o.angular_window = 0.2;
  Points2 scan = free_pts.topRows(30);
  const Pose2 truth(0.1, -0.05, 0.08);
  scan = transform_points(truth.inverse(), scan);
  const auto ra = match(g, scan, Pose2(), o), rb = match(gi, scan, Pose2(), o);
  EXPECT_LE(std::abs(ra.pose.x - truth.x), res);
  EXPECT_LE(std::abs(rb.pose.x - truth.x), res);
  EXPECT_LE(std::abs(ra.pose.y - truth.y), res);
  EXPECT_LE(std::abs(rb.pose.y - truth.y), res);
}

TEST(Correlative, MinScoreAndDefaults) {
  const auto segs = big_room();
  const auto grid = CorrelationGrid::from_points(sample(segs, 0.02), 0.05, 0.05, 0.2);
  std::mt19937 rng(41);
  const Pose2 truth(0.4, 0.3, 0.2);
  const Points2 scan = scan_of(segs, truth, 180, 0.0, rng);
  CorrelativeOptions o;
  o.linear_window = 0.3;
  o.angular_window = 0.1;
  const auto r = match(grid, scan, truth, o);
  ASSERT_TRUE(r.found);
  // Automatic heading step from the largest range; windows reached exactly.
  double dmax = 0;
  for (Eigen::Index k = 0; k < scan.rows(); ++k) dmax = std::max(dmax, scan.row(k).norm());
  const double s0 = std::acos(1 - 0.05 * 0.05 / (2 * dmax * dmax));
  EXPECT_NEAR(correlative_angular_step(0.05, dmax), s0, 1e-15);
  EXPECT_LE(r.angular_step, s0 + 1e-15);
  EXPECT_NEAR(r.angular_step * (r.headings - 1) / 2, 0.1, 1e-12);
  EXPECT_EQ(r.linear_cells, 6);
  EXPECT_EQ(r.depth, 4);  // 2^4 >= 13 cells: one root per heading
  // A min_score above the best: not found by either search.
  o.min_score = std::min(1.0, r.score + 1e-3);
  const auto none = match(grid, scan, truth, o), none_ex = match_exhaustive(grid, scan, truth, o);
  EXPECT_FALSE(none.found);
  EXPECT_FALSE(none_ex.found);
  EXPECT_EQ(none.score, 0.0);
  EXPECT_EQ(none.pose.x, truth.x);
  o.min_score = r.score;  // exactly the best: found
  EXPECT_TRUE(match(grid, scan, truth, o).found);
  // A scan entirely off the map scores 0 and is found only with min_score 0.
  Points2 far = (scan.array() + 100.0).matrix();
  o.min_score = 0.0;
  const auto off = match(grid, far, truth, o);
  EXPECT_TRUE(off.found);
  EXPECT_EQ(off.score, 0.0);
  o.min_score = 1e-6;
  EXPECT_FALSE(match(grid, far, truth, o).found);
}

TEST(Correlative, ConcurrentMatchesOnOneGrid) {
  const auto segs = big_room();
  const auto grid = CorrelationGrid::from_points(sample(segs, 0.02), 0.05, 0.05, 0.2);  // levels not built yet
  std::mt19937 rng(43);
  std::vector<Points2> scans;
  std::vector<Pose2> truths = {Pose2(0.5, 0.5, 0.3), Pose2(-2, -1, -1), Pose2(2, -2, 2), Pose2(-3, 2, 0)};
  for (const auto& t : truths) scans.push_back(scan_of(segs, t, 120, 0.01, rng));
  CorrelativeOptions o;
  o.linear_window = 0.5;
  o.angular_window = 0.4;
  std::vector<CorrelativeResult> serial;
  // Reference on an identical grid of its own.
  const auto other = CorrelationGrid::from_points(sample(segs, 0.02), 0.05, 0.05, 0.2);
  for (std::size_t k = 0; k < truths.size(); ++k) serial.push_back(match(other, scans[k], truths[k], o));
  std::atomic<int> mismatches{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 3; ++rep)
        for (std::size_t k = 0; k < truths.size(); ++k) {
          const std::size_t q = (k + t) % truths.size();
          const auto r = match(grid, scans[q], truths[q], o);
          if (r.score != serial[q].score || r.pose.x != serial[q].pose.x || r.pose.theta != serial[q].pose.theta)
            ++mismatches;
        }
    });
  for (auto& th : threads) th.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST(Correlative, RejectsBadInput) {
  Points2 pts(3, 2);
  pts << 0, 0, 1, 0, 0, 1;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  auto message = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "no exception";
  };
  auto has = [](const std::string& s, const char* word) { return s.find(word) != std::string::npos; };
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(pts, 0.0, 0.05, 0.1); }), "resolution"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(pts, -0.05, 0.05, 0.1); }), "resolution"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(pts, nan, 0.05, 0.1); }), "resolution"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(pts, 0.05, 0.0, 0.1); }), "sigma"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(pts, 0.05, 0.05, -0.1); }), "margin"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(Points2(0, 2), 0.05, 0.05, 0.1); }), "points"));
  Points2 bad = pts;
  bad(1, 0) = nan;
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(bad, 0.05, 0.05, 0.1); }), "finite"));
  bad(1, 0) = inf;
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(bad, 0.05, 0.05, 0.1); }), "finite"));
  Points2 wide(2, 2);
  wide << 0, 0, 300, 300;  // 6000 x 6000 cells at 5 cm
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(wide, 0.05, 0.05, 0.1); }), "cap"));
  Points2 far(1, 2);
  far << 1e300, 0;
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_points(far, 0.05, 0.05, 0.1); }), "units"));

  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> img(4, 5);
  img.setConstant(0.5);
  EXPECT_NO_THROW(CorrelationGrid::from_probability(img, 0.05, 0, 0, 0.05, 0.65));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(img, 0.05, nan, 0, 0.05, 0.65); }), "origin"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(img, 0.05, 0, 0, 0.05, 0.0); }), "occupied"));
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(img, 0.0, 0, 0, 0.05, 0.65); }), "resolution"));
  img(1, 1) = 1.5;
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(img, 0.05, 0, 0, 0.05, 0.65); }), "[0, 1]"));
  img(1, 1) = nan;
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(img, 0.05, 0, 0, 0.05, 0.65); }), "finite"));
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> empty(0, 3);
  EXPECT_TRUE(has(message([&] { CorrelationGrid::from_probability(empty, 0.05, 0, 0, 0.05, 0.65); }), "empty"));

  const auto g = CorrelationGrid::from_points(pts, 0.05, 0.05, 0.1);
  CorrelativeOptions o;
  EXPECT_TRUE(has(message([&] { match(g, Points2(0, 2), Pose2(), o); }), "scan"));
  Points2 s = pts;
  s(0, 1) = nan;
  EXPECT_TRUE(has(message([&] { match(g, s, Pose2(), o); }), "scan"));
  EXPECT_TRUE(has(message([&] { match_exhaustive(g, s, Pose2(), o); }), "scan"));
  EXPECT_TRUE(has(message([&] { correlative_score(g, s, Pose2()); }), "scan"));
  EXPECT_TRUE(has(message([&] { match(g, pts, Pose2(0, nan, 0), o); }), "centre"));
  auto with = [&](auto set) {
    CorrelativeOptions q;
    set(q);
    return message([&] { match(g, pts, Pose2(), q); });
  };
  EXPECT_TRUE(has(with([](auto& q) { q.linear_window = -0.1; }), "linear_window"));
  EXPECT_TRUE(has(with([&](auto& q) { q.linear_window = inf; }), "linear_window"));
  EXPECT_TRUE(has(with([](auto& q) { q.linear_window = 1e3; }), "cap"));
  EXPECT_TRUE(has(with([](auto& q) { q.angular_window = -0.1; }), "angular_window"));
  EXPECT_TRUE(has(with([&](auto& q) { q.angular_window = nan; }), "angular_window"));
  EXPECT_TRUE(has(with([](auto& q) { q.angular_step = -0.01; }), "angular_step"));
  EXPECT_TRUE(has(with([](auto& q) {
                q.angular_step = 1e-9;
                q.angular_window = 3.0;
              }),
                  "headings"));
  EXPECT_TRUE(has(with([](auto& q) { q.depth = -1; }), "depth"));
  EXPECT_TRUE(has(with([](auto& q) { q.depth = CorrelationGrid::kMaxDepth + 1; }), "depth"));
  EXPECT_TRUE(has(with([](auto& q) { q.min_score = 1.5; }), "min_score"));
  EXPECT_TRUE(has(with([&](auto& q) { q.min_score = nan; }), "min_score"));
  EXPECT_TRUE(has(message([] { correlative_angular_step(0.0, 1.0); }), "resolution"));
  EXPECT_TRUE(has(message([] { correlative_angular_step(0.05, -1.0); }), "max_range"));
  // Zero windows: one candidate, the centre's cell.
  CorrelativeOptions zero;
  zero.linear_window = 0.0;
  zero.angular_window = 0.0;
  const auto r = match(g, pts, Pose2(), zero);
  EXPECT_EQ(r.headings, 1);
  EXPECT_EQ(r.linear_cells, 0);
  EXPECT_EQ(r.candidates, 1u);
  EXPECT_TRUE(r.found);
}
