// The occupancy grid against a slow, plain transcription of the thesis's Algorithm 1 and its
// Bresenham package, cell for cell; Bresenham against brute-force properties.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <stdexcept>
#include <utility>
#include <vector>

#include "lidarmap/grid.hpp"

using namespace lidarmap;

namespace {

using Line = std::vector<std::pair<long, long>>;

// The PyPI package bresenham 0.2.1, line for line.
Line reference_bresenham(long x0, long y0, long x1, long y1) {
  long dx = x1 - x0, dy = y1 - y0;
  const long xsign = dx > 0 ? 1 : -1, ysign = dy > 0 ? 1 : -1;
  dx = std::labs(dx);
  dy = std::labs(dy);
  long xx, xy, yx, yy;
  if (dx > dy) {
    xx = xsign, xy = 0, yx = 0, yy = ysign;
  } else {
    std::swap(dx, dy);
    xx = 0, xy = ysign, yx = xsign, yy = 0;
  }
  long D = 2 * dy - dx, y = 0;
  Line out;
  for (long x = 0; x < dx + 1; ++x) {
    out.emplace_back(x0 + x * xx + y * yx, y0 + x * xy + y * yy);
    if (D >= 0) {
      y += 1;
      D -= 2 * dx;
    }
    D += 2 * dy;
  }
  return out;
}

Line to_line(const std::vector<Cell>& cells) {
  Line out;
  for (const Cell& c : cells) out.emplace_back(c.i, c.j);
  return out;
}

// The thesis's map update written plainly: a square grid of n x n cells centred on the
// origin, eq. 32 with floor, the Bresenham line from the sensor's cell to each hit's cell
// walked in full, cells outside skipped, free beams clearing their last cell too. With n = 0
// the grid is unbounded (a sparse map of the cells of eq. 32 with S = 2 half).
struct ReferenceGrid {
  long n;
  double half, c;
  double clamp = 10.0;
  std::vector<double> l;
  std::map<std::pair<long, long>, double> unbounded;

  ReferenceGrid(long n_, double c_) : n(n_), half(0.5 * (n_ * c_)), c(c_), l(n_ * n_, 0.0) {}
  static ReferenceGrid unbounded_grid(double half, double c) {
    ReferenceGrid g(0, c);
    g.half = half;
    return g;
  }

  long index(double v) const { return static_cast<long>(std::floor((v + half) / c)); }

  void update(long i, long j, double inc) {
    if (n > 0 && (i < 0 || j < 0 || i >= n || j >= n)) return;
    double& v = n > 0 ? l[i * n + j] : unbounded[{i, j}];
    v = std::max(-clamp, std::min(clamp, v + inc));
  }

  void ray(const Pose2& pose, double xr, double yr, bool hit) {
    const double xw = xr * std::cos(pose.theta) - yr * std::sin(pose.theta) + pose.x;
    const double yw = xr * std::sin(pose.theta) + yr * std::cos(pose.theta) + pose.y;
    const long i_hit = index(yw), j_hit = index(xw);
    const long i_s = index(pose.y), j_s = index(pose.x);
    const Line line = reference_bresenham(i_s, j_s, i_hit, j_hit);
    for (std::size_t k = 0; k + 1 < line.size(); ++k) update(line[k].first, line[k].second, std::log(0.4 / 0.6));
    update(i_hit, j_hit, hit ? std::log(0.6 / 0.4) : std::log(0.4 / 0.6));
  }

  void insert(const Pose2& pose, const Points2& pts) {
    for (Eigen::Index k = 0; k < pts.rows(); ++k) ray(pose, pts(k, 0), pts(k, 1), true);
  }
};

Points2 random_scan(std::mt19937& rng, int n, double r_min, double r_max) {
  std::uniform_real_distribution<double> ur(r_min, r_max), ua(-M_PI, M_PI);
  Points2 pts(n, 2);
  for (int k = 0; k < n; ++k) {
    const double r = ur(rng), a = ua(rng);
    pts(k, 0) = r * std::cos(a);
    pts(k, 1) = r * std::sin(a);
  }
  return pts;
}

// Points on a circle of radius r around the map origin, in the map frame.
Points2 room_scan(std::mt19937& rng, int n, double r) {
  std::uniform_real_distribution<double> ua(-M_PI, M_PI);
  Points2 pts(n, 2);
  for (int k = 0; k < n; ++k) {
    const double a = ua(rng);
    pts(k, 0) = r * std::cos(a);
    pts(k, 1) = r * std::sin(a);
  }
  return pts;
}

void expect_same_cells(const OccupancyGrid& g, const ReferenceGrid& ref) {
  ASSERT_EQ(g.rows(), ref.n);
  ASSERT_EQ(g.cols(), ref.n);
  long differ = 0;
  for (long i = 0; i < ref.n; ++i)
    for (long j = 0; j < ref.n; ++j)
      if (g.log_odds()(i, j) != ref.l[i * ref.n + j]) ++differ;
  EXPECT_EQ(differ, 0);
}

}  // namespace

TEST(Bresenham, MatchesPackageOnKnownLines) {
  // Outputs of the PyPI package bresenham 0.2.1, including half-way ties (rounded up).
  EXPECT_EQ(to_line(bresenham_line({0, 0}, {5, 2})), (Line{{0, 0}, {1, 0}, {2, 1}, {3, 1}, {4, 2}, {5, 2}}));
  EXPECT_EQ(to_line(bresenham_line({0, 0}, {2, 5})), (Line{{0, 0}, {0, 1}, {1, 2}, {1, 3}, {2, 4}, {2, 5}}));
  EXPECT_EQ(to_line(bresenham_line({3, 3}, {-1, 1})), (Line{{3, 3}, {2, 2}, {1, 2}, {0, 1}, {-1, 1}}));
  EXPECT_EQ(to_line(bresenham_line({0, 0}, {-4, 2})), (Line{{0, 0}, {-1, 1}, {-2, 1}, {-3, 2}, {-4, 2}}));
  EXPECT_EQ(to_line(bresenham_line({2, -1}, {2, -1})), (Line{{2, -1}}));
  EXPECT_EQ(to_line(bresenham_line({0, 0}, {4, 4})), (Line{{0, 0}, {1, 1}, {2, 2}, {3, 3}, {4, 4}}));
  EXPECT_EQ(to_line(bresenham_line({0, 0}, {1, -3})), (Line{{0, 0}, {0, -1}, {1, -2}, {1, -3}}));
  EXPECT_EQ(to_line(bresenham_line({5, 0}, {0, 2})), (Line{{5, 0}, {4, 0}, {3, 1}, {2, 1}, {1, 2}, {0, 2}}));
}

TEST(Bresenham, MatchesPackageLoopOnRandomLines) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<long> u(-80, 80);
  for (int t = 0; t < 3000; ++t) {
    const long a = u(rng), b = u(rng), c = u(rng), d = u(rng);
    ASSERT_EQ(to_line(bresenham_line({a, b}, {c, d})), reference_bresenham(a, b, c, d)) << a << " " << b << " " << c << " " << d;
  }
}

TEST(Bresenham, BruteForceProperties) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<long> u(-300, 300);
  for (int t = 0; t < 2000; ++t) {
    const Cell a{u(rng), u(rng)}, b{u(rng), u(rng)};
    const auto line = bresenham_line(a, b);
    const long di = b.i - a.i, dj = b.j - a.j;
    const long n = std::max(std::labs(di), std::labs(dj));
    ASSERT_EQ(static_cast<long>(line.size()), n + 1);
    EXPECT_EQ(line.front(), a);
    EXPECT_EQ(line.back(), b);
    const bool major_i = std::labs(di) > std::labs(dj);
    for (std::size_t k = 0; k < line.size(); ++k) {
      if (k > 0) {  // 8-connected, one step along the major axis each time
        const long si = line[k].i - line[k - 1].i, sj = line[k].j - line[k - 1].j;
        EXPECT_LE(std::labs(si), 1);
        EXPECT_LE(std::labs(sj), 1);
        EXPECT_EQ(major_i ? std::labs(si) : std::labs(sj), n > 0 ? 1 : 0);
      }
      if (n > 0) {  // every cell within half a cell of the ideal line
        const double s = static_cast<double>(k) / static_cast<double>(n);
        const double ideal = major_i ? a.j + s * dj : a.i + s * di;
        const double got = major_i ? line[k].j : line[k].i;
        EXPECT_LE(std::abs(got - ideal), 0.5 + 1e-12);
      }
    }
  }
}

TEST(Bresenham, ClippedWalkEqualsFullLineFiltered) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<long> u(-60, 100);
  const long rows = 37, cols = 23;
  for (int t = 0; t < 5000; ++t) {
    const Cell a{u(rng), u(rng)}, b{u(rng), u(rng)};
    Line expect;
    for (const Cell& c : bresenham_line(a, b))
      if (c.i >= 0 && c.j >= 0 && c.i < rows && c.j < cols) expect.emplace_back(c.i, c.j);
    Line got;
    bool last_seen = false;
    for_each_cell_clipped(a, b, rows, cols, [&](std::int64_t i, std::int64_t j, bool last) {
      got.emplace_back(i, j);
      if (last) {
        EXPECT_EQ(Cell({i, j}), b);
        last_seen = true;
      }
    });
    ASSERT_EQ(got, expect) << a.i << " " << a.j << " " << b.i << " " << b.j;
    EXPECT_EQ(last_seen, b.i >= 0 && b.j >= 0 && b.i < rows && b.j < cols);
  }
}

TEST(Bresenham, ClippedWalkOfAFarLineVisitsOnlyTheCellsInside) {
  // A line of 2e8 cells through a 10 x 10 grid: the walk costs the 10 cells inside.
  long count = 0;
  for_each_cell_clipped({-100000000, 5}, {100000000, 5}, 10, 10, [&](std::int64_t i, std::int64_t j, bool last) {
    EXPECT_EQ(i, count);
    EXPECT_EQ(j, 5);
    EXPECT_FALSE(last);
    ++count;
  });
  EXPECT_EQ(count, 10);
}

TEST(OccupancyGrid, GeometryIsEquation32) {
  const OccupancyGrid g(4.0, 0.04);
  EXPECT_EQ(g.rows(), 100);
  EXPECT_EQ(g.cols(), 100);
  EXPECT_EQ(g.origin_x(), -2.0);
  EXPECT_EQ(g.origin_y(), -2.0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.999, 1.999);
  for (int k = 0; k < 1000; ++k) {
    const double x = u(rng), y = u(rng);
    const auto c = g.cell(x, y);
    ASSERT_TRUE(c.has_value());
    EXPECT_EQ(c->i, static_cast<long>(std::floor((y + 2.0) / 0.04)));
    EXPECT_EQ(c->j, static_cast<long>(std::floor((x + 2.0) / 0.04)));
  }
  EXPECT_EQ(g.cell(0.0, 0.0)->i, 50);
  EXPECT_EQ(g.cell(-2.0, -2.0)->j, 0);
  EXPECT_FALSE(g.cell(2.0, 0.0).has_value());  // the right edge belongs to the next cell
  EXPECT_FALSE(g.cell(0.0, -2.0001).has_value());
  EXPECT_FALSE(g.cell(std::nan(""), 0.0).has_value());
  EXPECT_EQ(OccupancyGrid(4.0, 0.01).rows(), 400);
  EXPECT_EQ(OccupancyGrid(1.0, 0.3 / 3.0).rows(), 10);  // 9.999999999999998 rounds to 10
}

TEST(OccupancyGrid, MatchesReferenceAlgorithm1CellForCell) {
  std::mt19937 rng(2025);
  for (const double c : {0.04, 0.01}) {
    const long n = std::lround(4.0 / c);
    OccupancyGrid g(4.0, c);
    ReferenceGrid ref(n, c);
    // Poses inside, near the edges and outside the grid; ranges up to 3 m so that many rays
    // leave it, and some enter it from outside.
    std::uniform_real_distribution<double> up(-2.3, 2.3), ut(-M_PI, M_PI);
    for (int scan = 0; scan < 12; ++scan) {
      const Pose2 pose(up(rng), up(rng), ut(rng));
      // Odd scans see a room (a circle of radius 1.6 m), so that cells are hit repeatedly.
      const Points2 pts = scan % 2 ? transform_points(pose.inverse(), room_scan(rng, 300, 1.6))
                                   : random_scan(rng, 300, 0.05, 3.0);
      g.insert(pose, pts);
      ref.insert(pose, pts);
    }
    expect_same_cells(g, ref);
    // The comparison covered both kinds of update, and cells updated many times.
    EXPECT_GT(std::count_if(ref.l.begin(), ref.l.end(), [](double v) { return v > 0; }), 40);
    EXPECT_GT(*std::max_element(ref.l.begin(), ref.l.end()), 1.0);
    EXPECT_GT(std::count_if(ref.l.begin(), ref.l.end(), [](double v) { return v < 0; }), 1000);
    EXPECT_LT(*std::min_element(ref.l.begin(), ref.l.end()), -3.0);
  }
}

TEST(OccupancyGrid, ClampsAtEveryAddition) {
  GridOptions o;
  o.clamp = 1.0;
  OccupancyGrid g(1.0, 0.1, o);
  ReferenceGrid ref(10, 0.1);
  ref.clamp = 1.0;
  Points2 pts(2, 2);
  pts << 0.31, 0.02, -0.12, 0.27;
  for (int k = 0; k < 20; ++k) {
    g.insert(Pose2(0.0, 0.0, 0.0), pts);
    ref.insert(Pose2(0.0, 0.0, 0.0), pts);
  }
  expect_same_cells(g, ref);
  const auto hit = g.cell(0.31, 0.02);
  EXPECT_EQ(g.log_odds()(hit->i, hit->j), 1.0);
  const auto free_cell = g.cell(0.15, 0.01);
  EXPECT_EQ(g.log_odds()(free_cell->i, free_cell->j), -1.0);
  EXPECT_LE(g.log_odds().maxCoeff(), 1.0);
  EXPECT_GE(g.log_odds().minCoeff(), -1.0);
  // A hit cell that a later ray crosses: after clamping at +1, one miss gives 1 - 0.405.
  Points2 through(1, 2);
  through << 0.45, 0.02;  // passes through the cell of (0.31, 0.02)
  g.insert(Pose2(0.0, 0.0, 0.0), through);
  EXPECT_DOUBLE_EQ(g.log_odds()(hit->i, hit->j), 1.0 + std::log(0.4 / 0.6));
}

TEST(OccupancyGrid, RaysLeavingOrOutsideTheGridNeverWriteOutOfBounds) {
  OccupancyGrid g(1.0, 0.1);
  ReferenceGrid ref(10, 0.1);
  Points2 pts(4, 2);
  pts << 1e4, 3.0, -2.0, -1e3, 0.1, 0.1, 40.0, -40.0;
  for (const Pose2& pose : {Pose2(0, 0, 0.3), Pose2(5.0, -7.0, 1.0), Pose2(-0.6, 0.2, -2.0)}) {
    g.insert(pose, pts);
    ref.insert(pose, pts);
  }
  expect_same_cells(g, ref);
  Points2 far(1, 2);
  far << 1e300, 0.0;
  const LogOddsMatrix before = g.log_odds();
  EXPECT_THROW(g.insert(Pose2(0, 0, 0), far), std::invalid_argument);
  Points2 nan_pt(2, 2);
  nan_pt << 0.1, 0.1, std::nan(""), 0.0;
  EXPECT_THROW(g.insert(Pose2(0, 0, 0), nan_pt), std::invalid_argument);
  EXPECT_TRUE(g.log_odds() == before);  // refused scans leave the grid untouched
  EXPECT_THROW(g.insert(Pose2(0, 0, std::nan("")), pts), std::invalid_argument);
}

TEST(OccupancyGrid, GrowableEqualsAnUnboundedReferenceAndKeepsEarlierCells) {
  GridOptions o;
  o.growable = true;
  o.max_size = 8.0;
  OccupancyGrid g(1.0, 0.04, o);
  ReferenceGrid ref = ReferenceGrid::unbounded_grid(0.5, 0.04);  // unbounded, cells of eq. 32 with S = 1 m
  std::mt19937 rng(9);
  // A first scan inside the initial grid, then one far from it: the grid grows and the first
  // scan's cells reappear unchanged, shifted by whole cells.
  const Points2 first_scan = random_scan(rng, 200, 0.1, 0.45);
  g.insert(Pose2(0.0, 0.0, 0.1), first_scan);
  ref.insert(Pose2(0.0, 0.0, 0.1), first_scan);
  ASSERT_EQ(g.rows(), 25);
  EXPECT_TRUE(g.tiled());
  EXPECT_THROW(g.log_odds(), std::logic_error);  // tiled: no dense buffer, only copies
  const LogOddsMatrix first = g.dense();
  const double x0 = g.origin_x(), y0 = g.origin_y();
  const Points2 far_scan = random_scan(rng, 200, 0.1, 0.5);
  g.insert(Pose2(2.5, 2.5, -1.0), far_scan);
  ref.insert(Pose2(2.5, 2.5, -1.0), far_scan);
  EXPECT_GT(g.rows(), 25);
  EXPECT_GT(g.cols(), 25);
  const double si = (y0 - g.origin_y()) / 0.04, sj = (x0 - g.origin_x()) / 0.04;
  EXPECT_NEAR(si, std::round(si), 1e-9);  // the origin moved by whole cells
  EXPECT_NEAR(sj, std::round(sj), 1e-9);
  EXPECT_TRUE(g.dense().block(std::lround(si), std::lround(sj), 25, 25) == first);

  const Pose2 poses[] = {{0.8, 0.3, 1.0}, {-1.5, -0.7, -2.0}, {2.0, -1.9, 0.5}};
  for (const Pose2& pose : poses) {
    const Points2 pts = random_scan(rng, 200, 0.1, 1.0);
    g.insert(pose, pts);
    ref.insert(pose, pts);
  }
  EXPECT_LE(std::max(g.rows(), g.cols()), 200);  // max_size / resolution
  // Every cell the reference touched is in the grown grid with the same value, and the grid
  // holds nothing else.
  const long i0 = std::lround((g.origin_y() + 0.5) / 0.04), j0 = std::lround((g.origin_x() + 0.5) / 0.04);
  long ref_nonzero = 0;
  const LogOddsMatrix all = g.dense();
  for (const auto& [ij, v] : ref.unbounded) {
    const long i = ij.first - i0, j = ij.second - j0;
    ASSERT_TRUE(i >= 0 && j >= 0 && i < g.rows() && j < g.cols()) << i << " " << j;
    EXPECT_EQ(all(i, j), v);
    ref_nonzero += v != 0.0;
  }
  EXPECT_EQ((all.array() != 0.0).count(), ref_nonzero);
  // Growth beyond max_size is refused before anything changes.
  const std::int64_t tiles = g.tile_count();
  const std::int64_t rows = g.rows(), cols = g.cols();
  Points2 far(1, 2);
  far << 9.0, 0.0;
  EXPECT_THROW(g.insert(Pose2(0, 0, 0), far), std::length_error);
  EXPECT_TRUE(g.dense() == all);
  EXPECT_EQ(g.tile_count(), tiles);
  EXPECT_EQ(g.rows(), rows);
  EXPECT_EQ(g.cols(), cols);
}

TEST(OccupancyGrid, GrowthKeepsEarlierCellsAndCopiesStayAsTheyWere) {
  GridOptions o;
  o.growable = true;
  OccupancyGrid g(1.0, 0.1, o);
  EXPECT_EQ(g.buffer(), nullptr);  // tiled: no dense buffer to share
  EXPECT_EQ(g.tile_count(), 0);    // nothing allocated before the first write
  Points2 p(1, 2);
  p << 0.2, 0.0;
  g.insert(Pose2(0, 0, 0), p);
  EXPECT_EQ(g.tile_count(), 1);
  const LogOddsMatrix snapshot = g.dense();
  const LogOddsMatrix copy = snapshot;
  p << 3.0, 0.0;
  g.insert(Pose2(0, 0, 0), p);
  EXPECT_GT(g.cols(), snapshot.cols());
  EXPECT_TRUE(snapshot == copy);  // a copy taken before the growth keeps the map as it was
  const auto c = g.cell(0.2, 0.0);
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(g.dense()(c->i, c->j), std::log(0.6 / 0.4) + std::log(0.4 / 0.6));
}

TEST(OccupancyGrid, InsertRangesFreeOnlyBeamsAndHits) {
  const double inf = std::numeric_limits<double>::infinity();
  for (const double c : {0.04, 0.01}) {
    const long n = std::lround(4.0 / c);
    OccupancyGrid g(4.0, c);
    ReferenceGrid ref(n, c);
    const Pose2 pose(0.3, -0.2, 0.7);
    std::mt19937 rng(17);
    std::uniform_real_distribution<double> ua(-M_PI, M_PI), ur(0.05, 1.4);
    const int N = 400;
    Eigen::VectorXd ranges(N), angles(N);
    const double specials[] = {0.0, std::nan(""), inf, 1.2, 7.0};  // no returns and >= max_range
    for (int k = 0; k < N; ++k) {
      angles[k] = ua(rng);
      ranges[k] = (k % 3 == 0) ? specials[(k / 3) % 5] : ur(rng);
    }
    const double max_range = 1.2;
    g.insert_ranges(pose, ranges, angles, max_range);
    for (int k = 0; k < N; ++k) {
      const double r = ranges[k];
      const bool hit = std::isfinite(r) && r > 0 && r < max_range;
      const double rr = hit ? r : max_range;
      ref.ray(pose, rr * std::cos(angles[k]), rr * std::sin(angles[k]), hit);
    }
    expect_same_cells(g, ref);
  }
  // Free-only beams: no hit anywhere, the beam's cells out to max_range cleared, the last included.
  OccupancyGrid g(4.0, 0.04);
  Eigen::VectorXd ranges(3), angles(3);
  ranges << 0.0, std::nan(""), inf;
  angles << 0.0, M_PI / 2, -M_PI / 2;
  g.insert_ranges(Pose2(0.02, 0.02, 0.0), ranges, angles, 1.0);
  EXPECT_EQ(g.log_odds().maxCoeff(), 0.0);
  const auto end = g.cell(1.02, 0.02);
  EXPECT_EQ(g.log_odds()(end->i, end->j), std::log(0.4 / 0.6));
  const auto beyond = g.cell(1.07, 0.02);
  EXPECT_EQ(g.log_odds()(beyond->i, beyond->j), 0.0);
  EXPECT_EQ((g.log_odds().array() < 0).count(), 3 * 26 - 2);  // three beams of 26 cells share the sensor cell
  ranges << -0.5, 1.0, 1.0;
  EXPECT_THROW(g.insert_ranges(Pose2(), ranges, angles, 1.0), std::invalid_argument);
  EXPECT_THROW(g.insert_ranges(Pose2(), Eigen::VectorXd::Ones(2), angles, 1.0), std::invalid_argument);
  EXPECT_THROW(g.insert_ranges(Pose2(), angles.cwiseAbs(), angles, 0.0), std::invalid_argument);
}

TEST(OccupancyGrid, DecayMovesTowardsZeroWithoutCrossing) {
  OccupancyGrid g(0.3, 0.1);
  g.log_odds() << 1.0, -1.0, 0.01, -0.01, 0.0, 5.0, -5.0, 0.02, -0.02;
  g.decay(0.02);
  LogOddsMatrix expect(3, 3);
  expect << 0.98, -0.98, 0.0, 0.0, 0.0, 4.98, -4.98, 0.0, 0.0;
  EXPECT_TRUE(g.log_odds().isApprox(expect, 1e-15));
  EXPECT_THROW(g.decay(-0.1), std::invalid_argument);
  EXPECT_THROW(g.decay(std::nan("")), std::invalid_argument);
}

TEST(OccupancyGrid, ProbabilityIsEquation16) {
  OccupancyGrid g(0.2, 0.1);
  g.log_odds() << 0.0, 10.0, -10.0, std::log(0.6 / 0.4);
  const LogOddsMatrix p = g.probability();
  EXPECT_DOUBLE_EQ(p(0, 0), 0.5);
  EXPECT_NEAR(p(0, 1), 1.0 / (1.0 + std::exp(-10.0)), 1e-15);
  EXPECT_NEAR(p(1, 0), std::exp(-10.0) / (1.0 + std::exp(-10.0)), 1e-15);
  EXPECT_NEAR(p(1, 1), 0.6, 1e-15);
}

TEST(OccupancyGrid, RefusesBadGeometryAndOptions) {
  EXPECT_THROW(OccupancyGrid(0.0, 0.04), std::invalid_argument);
  EXPECT_THROW(OccupancyGrid(-4.0, 0.04), std::invalid_argument);
  EXPECT_THROW(OccupancyGrid(4.0, 0.0), std::invalid_argument);
  EXPECT_THROW(OccupancyGrid(4.0, -0.04), std::invalid_argument);
  EXPECT_THROW(OccupancyGrid(4.0, std::nan("")), std::invalid_argument);
  EXPECT_THROW(OccupancyGrid(4.0, 0.03), std::invalid_argument);  // 133.3 cells
  EXPECT_THROW(OccupancyGrid(1000.0, 0.001), std::invalid_argument);  // 1e12 cells
  GridOptions o;
  for (double p : {0.5, 1.0, 0.3, std::nan("")}) {
    o = {};
    o.p_occ = p;
    EXPECT_THROW(OccupancyGrid(4.0, 0.04, o), std::invalid_argument) << p;
  }
  for (double p : {0.0, 0.5, 0.7, -0.1}) {
    o = {};
    o.p_free = p;
    EXPECT_THROW(OccupancyGrid(4.0, 0.04, o), std::invalid_argument) << p;
  }
  o = {};
  o.clamp = 0.0;
  EXPECT_THROW(OccupancyGrid(4.0, 0.04, o), std::invalid_argument);
  o = {};
  o.growable = true;
  o.max_size = 2.0;
  EXPECT_THROW(OccupancyGrid(4.0, 0.04, o), std::invalid_argument);
  GridGeometry geo;
  geo.rows = 0;
  EXPECT_THROW(OccupancyGrid{geo}, std::invalid_argument);
}

namespace {

// Scans with rays up to `reach` m in every direction, in the sensor frame.
Points2 ring_scan(std::mt19937& rng, int n, double reach) { return random_scan(rng, n, 0.3 * reach, reach); }

// The tile (64 x 64 cells, counted from the anchor's cell 0) holding global cell (i, j).
std::pair<long, long> tile_of(long i, long j) {
  const long s = OccupancyGrid::kTileSide;
  return {static_cast<long>(detail::floor_div(i, s)), static_cast<long>(detail::floor_div(j, s))};
}

}  // namespace

TEST(TiledGrid, EqualsTheDenseGridCellForCell) {
  // The same scans, world coordinates of both signs and rays crossing many tile borders
  // (3.2 m tiles at 5 cm), into a fixed 16 m grid and into a growable grid with the same
  // anchor that starts as one cell.
  const double c = 0.05;
  GridGeometry geo{320, 320, c, -8.0, -8.0};
  OccupancyGrid dense(geo);
  GridOptions o;
  o.growable = true;
  OccupancyGrid tiled(GridGeometry{1, 1, c, -8.0, -8.0}, o);
  std::mt19937 rng(31);
  std::uniform_real_distribution<double> up(-4.5, 4.5), ut(-M_PI, M_PI);
  for (int scan = 0; scan < 30; ++scan) {
    const Pose2 pose(up(rng), up(rng), ut(rng));
    const Points2 pts = ring_scan(rng, 400, 3.4);  // every ray stays inside the 16 m grid
    dense.insert(pose, pts);
    tiled.insert(pose, pts);
    if (scan == 10) {
      dense.decay(0.05);
      tiled.decay(0.05);
    }
  }
  Eigen::VectorXd ranges(200), angles(200);
  for (int k = 0; k < 200; ++k) {
    angles[k] = ut(rng);
    ranges[k] = k % 4 ? 2.0 + 0.5 * std::sin(angles[k]) : std::nan("");  // some beams without return
  }
  dense.insert_ranges(Pose2(-1.0, 0.5, 0.3), ranges, angles, 3.0);
  tiled.insert_ranges(Pose2(-1.0, 0.5, 0.3), ranges, angles, 3.0);
  // The tiled view starts where its lowest cell lies, a whole number of cells from the anchor.
  const long i0 = std::lround((tiled.origin_y() + 8.0) / c), j0 = std::lround((tiled.origin_x() + 8.0) / c);
  ASSERT_GE(i0, 0);
  ASSERT_GE(j0, 0);
  ASSERT_LE(i0 + tiled.rows(), 320);
  ASSERT_LE(j0 + tiled.cols(), 320);
  const LogOddsMatrix expect = dense.log_odds().block(i0, j0, tiled.rows(), tiled.cols());
  EXPECT_TRUE(tiled.dense() == expect);
  EXPECT_TRUE(tiled.window(-i0, -j0, 320, 320) == dense.log_odds());  // outside the view: 0
  EXPECT_TRUE(tiled.probability() == dense.probability().block(i0, j0, tiled.rows(), tiled.cols()));
  EXPECT_GT((expect.array() > 0).count(), 500);
  EXPECT_GT((expect.array() < 0).count(), 10000);
  // The view holds the initial cell (the anchor's, at the corner) and every cell touched:
  // its far rows and columns hold updates.
  EXPECT_EQ(tiled.origin_x(), -8.0);
  EXPECT_EQ(tiled.origin_y(), -8.0);
  EXPECT_TRUE((expect.row(expect.rows() - 1).array() != 0).any());
  EXPECT_TRUE((expect.col(expect.cols() - 1).array() != 0).any());
  // observed_box against a brute-force scan of the cells.
  Cell lo{expect.rows(), expect.cols()}, hi{-1, -1};
  for (Eigen::Index i = 0; i < expect.rows(); ++i)
    for (Eigen::Index j = 0; j < expect.cols(); ++j)
      if (expect(i, j) != 0.0) {
        lo = {std::min<std::int64_t>(lo.i, i), std::min<std::int64_t>(lo.j, j)};
        hi = {std::max<std::int64_t>(hi.i, i), std::max<std::int64_t>(hi.j, j)};
      }
  const auto box = tiled.observed_box();
  ASSERT_TRUE(box.has_value());
  EXPECT_EQ(box->first, lo);
  EXPECT_EQ(box->second, hi);
  EXPECT_EQ(hi, (Cell{tiled.rows() - 1, tiled.cols() - 1}));
  EXPECT_GT(lo.i, 0);
  EXPECT_GT(lo.j, 0);
}

TEST(TiledGrid, NegativeTileIndicesEqualAnUnboundedReference) {
  // Scans far below and left of the anchor: negative global cells and tiles.
  GridOptions o;
  o.growable = true;
  OccupancyGrid g(1.0, 0.05, o);
  ReferenceGrid ref = ReferenceGrid::unbounded_grid(0.5, 0.05);
  std::mt19937 rng(37);
  std::set<std::pair<long, long>> tiles;
  for (const Pose2& pose : {Pose2(-20.3, -7.9, 0.4), Pose2(-3.1, 0.2, -1.0), Pose2(5.0, -12.0, 2.0)}) {
    const Points2 pts = ring_scan(rng, 300, 6.0);
    g.insert(pose, pts);
    ref.insert(pose, pts);
    const long si = ref.index(pose.y), sj = ref.index(pose.x);
    for (Eigen::Index k = 0; k < pts.rows(); ++k) {  // the tiles of every cell of every ray
      const double xw = pts(k, 0) * std::cos(pose.theta) - pts(k, 1) * std::sin(pose.theta) + pose.x;
      const double yw = pts(k, 0) * std::sin(pose.theta) + pts(k, 1) * std::cos(pose.theta) + pose.y;
      for (const auto& [i, j] : reference_bresenham(si, sj, ref.index(yw), ref.index(xw))) tiles.insert(tile_of(i, j));
    }
  }
  EXPECT_EQ(g.tile_count(), static_cast<std::int64_t>(tiles.size()));
  EXPECT_GE(g.memory_bytes(), tiles.size() * OccupancyGrid::kTileBytes);
  EXPECT_LT(g.memory_bytes(), tiles.size() * (OccupancyGrid::kTileBytes + 256) + 4096);
  EXPECT_LE(OccupancyGrid::kTileBytes, 64 * 64 * sizeof(double) * 102 / 100);  // 8 bytes a cell, a little padding
  const long i0 = std::lround((g.origin_y() + 0.5) / 0.05), j0 = std::lround((g.origin_x() + 0.5) / 0.05);
  EXPECT_LT(i0, -100);  // the view reaches far into negative cells
  EXPECT_LT(j0, -100);
  const LogOddsMatrix all = g.dense();
  long nonzero = 0;
  for (const auto& [ij, v] : ref.unbounded) {
    const long i = ij.first - i0, j = ij.second - j0;
    ASSERT_TRUE(i >= 0 && j >= 0 && i < g.rows() && j < g.cols());
    EXPECT_EQ(all(i, j), v);
    nonzero += v != 0.0;
  }
  EXPECT_EQ((all.array() != 0.0).count(), nonzero);
}

TEST(TiledGrid, AKilometreSquareAt5cmHoldsOnlyTheTilesTouched) {
  // A diagonal path of 1.41 km and a leg back along x, scans of 8 m every 20 m: the view is
  // 1 km x 1 km (20000 x 20000 cells, 3.2 GB dense), the tiles a thin band along the path.
  GridOptions o;
  o.growable = true;
  const double c = 0.05;
  OccupancyGrid g(4.0, c, o);
  const double half = 2.0;
  auto index = [&](double v) { return static_cast<long>(std::floor((v + half) / c)); };
  std::mt19937 rng(41);
  std::set<std::pair<long, long>> tiles;
  std::vector<Pose2> poses;
  for (double s = 0.0; s <= 1000.0; s += 20.0) poses.emplace_back(s, s, 0.01 * s);
  for (double s = 980.0; s >= 0.0; s -= 20.0) poses.emplace_back(s, 1000.0, 0.02 * s);
  for (const Pose2& pose : poses) {
    const Points2 pts = ring_scan(rng, 90, 8.0);
    g.insert(pose, pts);
    const long si = index(pose.y), sj = index(pose.x);
    for (Eigen::Index k = 0; k < pts.rows(); ++k) {
      const double xw = pts(k, 0) * std::cos(pose.theta) - pts(k, 1) * std::sin(pose.theta) + pose.x;
      const double yw = pts(k, 0) * std::sin(pose.theta) + pts(k, 1) * std::cos(pose.theta) + pose.y;
      for (const auto& [i, j] : reference_bresenham(si, sj, index(yw), index(xw))) tiles.insert(tile_of(i, j));
    }
  }
  EXPECT_GE(g.rows(), 20000);
  EXPECT_GE(g.cols(), 20000);
  EXPECT_EQ(g.tile_count(), static_cast<std::int64_t>(tiles.size()));
  const std::size_t tile_bytes = OccupancyGrid::kTileBytes;
  EXPECT_GE(g.memory_bytes(), tiles.size() * tile_bytes);
  EXPECT_LT(g.memory_bytes(), tiles.size() * (tile_bytes + 256) + 4096);
  EXPECT_LT(g.memory_bytes(), std::size_t(200) << 20);  // far below the 3.2 GB of a dense buffer
  EXPECT_THROW(g.dense(), std::length_error);           // 4e8 cells: refused, with a clear error
  // A window reads any part; the last scan's sensor cell was updated.
  const auto cell = g.cell(0.0, 1000.0);
  ASSERT_TRUE(cell.has_value());
  const LogOddsMatrix w = g.window(cell->i - 2, cell->j - 2, 5, 5);
  EXPECT_LT(w(2, 2), 0.0);
}

TEST(TiledGrid, NoSizeLimitByDefaultButMaxSizeStillCaps) {
  GridOptions o;
  o.growable = true;
  EXPECT_TRUE(std::isinf(o.max_size));
  OccupancyGrid g(4.0, 0.05, o);
  Points2 p(1, 2);
  p << 250.0, 250.0;
  g.insert(Pose2(0.0, 0.0, 0.0), p);  // 252 m x 252 m: beyond the old 200 m default
  EXPECT_GE(g.cols() * 0.05, 250.0);
  EXPECT_GE(g.rows() * 0.05, 250.0);
  o.max_size = 100.0;
  OccupancyGrid capped(4.0, 0.05, o);
  EXPECT_THROW(capped.insert(Pose2(0.0, 0.0, 0.0), p), std::length_error);
  EXPECT_EQ(capped.tile_count(), 0);
  // Far points are refused whatever the cap.
  p << 2e7, 0.0;
  EXPECT_THROW(g.insert(Pose2(0.0, 0.0, 0.0), p), std::invalid_argument);
  o.max_size = 0.0;
  EXPECT_THROW(OccupancyGrid(4.0, 0.05, o), std::invalid_argument);
  o.max_size = std::nan("");
  EXPECT_THROW(OccupancyGrid(4.0, 0.05, o), std::invalid_argument);
}

TEST(TiledGrid, WindowsAndSetWindowAgainstADenseGrid) {
  GridOptions o;
  o.growable = true;
  OccupancyGrid t(GridGeometry{150, 170, 0.1, -3.0, -4.0}, o);
  OccupancyGrid d(GridGeometry{150, 170, 0.1, -3.0, -4.0});
  std::mt19937 rng(43);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  LogOddsMatrix values = LogOddsMatrix::Zero(90, 100);
  for (int k = 0; k < 200; ++k) values(rng() % 90, rng() % 100) = u(rng);
  t.set_window(30, 50, values);
  d.set_window(30, 50, values);
  EXPECT_TRUE(t.dense() == d.log_odds());
  EXPECT_LE(t.tile_count(), 6);  // only tiles that received a value != 0
  EXPECT_EQ(t.observed_box(), d.observed_box());
  for (int k = 0; k < 50; ++k) {  // random windows, partly outside the grid
    const std::int64_t i0 = static_cast<std::int64_t>(rng() % 220) - 40, j0 = static_cast<std::int64_t>(rng() % 240) - 40;
    const std::int64_t r = rng() % 80, cc = rng() % 80;
    const LogOddsMatrix w = t.window(i0, j0, r, cc);
    ASSERT_EQ(w.rows(), r);
    for (std::int64_t i = 0; i < r; ++i)
      for (std::int64_t j = 0; j < cc; ++j) {
        const bool inside = i0 + i >= 0 && j0 + j >= 0 && i0 + i < 150 && j0 + j < 170;
        ASSERT_EQ(w(i, j), inside ? d.log_odds()(i0 + i, j0 + j) : 0.0);
      }
    EXPECT_TRUE(d.window(i0, j0, r, cc) == w);
  }
  EXPECT_THROW(t.set_window(100, 100, values), std::invalid_argument);  // beyond the grid
  LogOddsMatrix bad = LogOddsMatrix::Zero(2, 2);
  bad(1, 1) = std::nan("");
  EXPECT_THROW(t.set_window(0, 0, bad), std::invalid_argument);
  EXPECT_THROW(t.window(0, 0, -1, 3), std::invalid_argument);
  OccupancyGrid empty(GridGeometry{10, 10, 0.1, 0.0, 0.0}, o);
  EXPECT_FALSE(empty.observed_box().has_value());
  empty.set_window(0, 0, LogOddsMatrix::Zero(10, 10));
  EXPECT_EQ(empty.tile_count(), 0);  // zeros allocate nothing
}

namespace {

// The obstacle band and hits-win model written plainly on a dense n x n grid centred on the
// origin: every hit ray's last `band` cells before its hit and the hit get l_occ, then every
// ray's other cells l_free, skipping the scan's hit cells when hits win; cells outside skipped.
std::vector<double> reference_band(long n, double c, const Pose2& pose, const Points2& pts, const GridOptions& o,
                                   std::vector<double> l) {
  const double half = 0.5 * (n * c), l_occ = std::log(o.p_occ / o.p_free), l_free = std::log(o.p_free / o.p_occ);
  auto index = [&](double v) { return static_cast<long>(std::floor((v + half) / c)); };
  auto add = [&](long i, long j, double d) {
    if (i < 0 || j < 0 || i >= n || j >= n) return;
    double& v = l[static_cast<std::size_t>(i * n + j)];
    v = std::max(-o.clamp, std::min(o.clamp, v + d));
  };
  const long si = index(pose.y), sj = index(pose.x);
  const double cs = std::cos(pose.theta), sn = std::sin(pose.theta);
  std::vector<std::pair<Line, long>> rays;
  for (Eigen::Index k = 0; k < pts.rows(); ++k) {
    const double xw = pts(k, 0) * cs - pts(k, 1) * sn + pose.x, yw = pts(k, 0) * sn + pts(k, 1) * cs + pose.y;
    const long ei = index(yw), ej = index(xw);
    const Line line = reference_bresenham(si, sj, ei, ej);
    const long dx = static_cast<long>(line.size()) - 1;
    long band = 0;
    if (dx > 0) {
      const double step = c * std::hypot(double(ei - si), double(ej - sj)) / double(dx);
      const double alpha = o.band + o.band_per_m * std::hypot(pts(k, 0), pts(k, 1));
      band = std::min(dx, static_cast<long>(std::floor(0.5 * alpha / step + 1e-9)));
    }
    rays.emplace_back(line, band);
  }
  std::set<std::pair<long, long>> hit;
  for (const auto& [line, band] : rays)
    for (std::size_t x = line.size() - 1 - static_cast<std::size_t>(band); x < line.size(); ++x) {
      add(line[x].first, line[x].second, l_occ);
      hit.insert(line[x]);
    }
  for (const auto& [line, band] : rays)
    for (std::size_t x = 0; x + 1 + static_cast<std::size_t>(band) < line.size(); ++x)
      if (!(o.hits_win && hit.count(line[x]))) add(line[x].first, line[x].second, l_free);
  return l;
}

}  // namespace

TEST(GridBand, EqualsAPlainTranscriptionOnFixedAndTiledGridsRaysLeavingIncluded) {
  std::mt19937 rng(11);
  for (const bool win : {false, true}) {
    for (const auto& [band, per_m] : std::vector<std::pair<double, double>>{{0.0, 0.0}, {0.06, 0.0}, {0.04, 0.035}}) {
      GridOptions o;
      o.p_occ = 0.7;
      o.p_free = 0.45;
      o.clamp = 3.0;
      o.band = band;
      o.band_per_m = per_m;
      o.hits_win = win;
      if (o.thesis_model()) continue;
      OccupancyGrid fixed(1.6, 0.02, o);  // 80 x 80 cells: rays of up to 1.2 m leave it
      GridOptions og = o;
      og.growable = true;
      OccupancyGrid tiled(1.6, 0.02, og);
      std::vector<double> ref(80 * 80, 0.0);
      for (const Pose2& pose : {Pose2(0.0, 0.0, 0.0), Pose2(0.41, -0.3, 0.8), Pose2(-0.7, 0.75, -2.0)}) {
        const Points2 pts = random_scan(rng, 60, 0.05, 1.2);
        fixed.insert(pose, pts);
        tiled.insert(pose, pts);
        ref = reference_band(80, 0.02, pose, pts, o, ref);
      }
      const auto c = tiled.cell(-0.8 + 0.01, -0.8 + 0.01);
      ASSERT_TRUE(c.has_value());
      const LogOddsMatrix t = tiled.window(c->i, c->j, 80, 80);
      for (long i = 0; i < 80; ++i)
        for (long j = 0; j < 80; ++j) {
          ASSERT_EQ(fixed.log_odds()(i, j), ref[static_cast<std::size_t>(i * 80 + j)])
              << i << "," << j << " win " << win;
          ASSERT_EQ(t(i, j), fixed.log_odds()(i, j)) << i << "," << j;
        }
    }
  }
}

TEST(GridBand, RefusesNegativeOrInfiniteBands) {
  GridOptions o;
  o.band = -0.01;
  EXPECT_THROW(OccupancyGrid(1.0, 0.02, o), std::invalid_argument);
  o = {};
  o.band_per_m = std::numeric_limits<double>::infinity();
  EXPECT_THROW(OccupancyGrid(1.0, 0.02, o), std::invalid_argument);
}
