#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "lidarmap/kdtree.hpp"

using namespace lidarmap;

namespace {
Points2 random_points(int n, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  Points2 p(n, 2);
  for (int i = 0; i < n; ++i) p.row(i) << u(rng), u(rng);
  return p;
}
}  // namespace

TEST(KdTree, NearestMatchesBruteForce) {
  std::mt19937 rng(7);
  const Points2 pts = random_points(500, rng);
  const KdTree2 tree(pts);
  std::uniform_real_distribution<double> u(-2.5, 2.5);
  for (int q = 0; q < 2000; ++q) {
    const Vec2 x(u(rng), u(rng));
    double best = 1e300;
    for (int i = 0; i < pts.rows(); ++i) best = std::min(best, (pts.row(i).transpose() - x).squaredNorm());
    std::uint32_t idx;
    double d2;
    ASSERT_TRUE(tree.nearest(x, &idx, &d2));
    EXPECT_DOUBLE_EQ(d2, best);
    EXPECT_DOUBLE_EQ((pts.row(idx).transpose() - x).squaredNorm(), best);
    // With a gate: found exactly when the true nearest is inside it.
    const double gate = 0.01;
    const bool found = tree.nearest(x, &idx, &d2, gate);
    EXPECT_EQ(found, best < gate);
  }
}

TEST(KdTree, KnnAndRadiusMatchBruteForce) {
  std::mt19937 rng(3);
  const Points2 pts = random_points(300, rng);
  const KdTree2 tree(pts);
  const Vec2 x(0.3, -0.2);
  std::vector<std::pair<double, std::uint32_t>> all;
  for (int i = 0; i < pts.rows(); ++i)
    all.push_back({(pts.row(i).transpose() - x).squaredNorm(), static_cast<std::uint32_t>(i)});
  std::sort(all.begin(), all.end());
  std::uint32_t idx[8];
  double d2[8];
  ASSERT_EQ(tree.knn(x, 8, idx, d2), 8u);
  for (int k = 0; k < 8; ++k) {
    EXPECT_EQ(idx[k], all[k].second);
    EXPECT_DOUBLE_EQ(d2[k], all[k].first);
  }
  auto in = tree.radius(x, 0.25);
  std::sort(in.begin(), in.end());
  std::vector<std::uint32_t> expect;
  for (const auto& a : all)
    if (a.first < 0.25) expect.push_back(a.second);
  std::sort(expect.begin(), expect.end());
  EXPECT_EQ(in, expect);
}

TEST(KdTree, EmptyAndMoved) {
  const Points2 none(0, 2);
  const KdTree2 empty(none);
  std::uint32_t idx = 99;
  double d2 = -1;
  EXPECT_FALSE(empty.nearest(Vec2(0, 0), &idx, &d2));
  EXPECT_EQ(idx, 99u);
  EXPECT_EQ(empty.knn(Vec2(0, 0), 3, &idx, &d2), 0u);

  Points2 p(2, 2);
  p << 0, 0, 1, 1;
  KdTree2 a(p);
  KdTree2 b(std::move(a));
  ASSERT_TRUE(b.nearest(Vec2(0.9, 0.9), &idx, &d2));
  EXPECT_EQ(idx, 1u);
}

#include "lidarmap/nearest_grid.hpp"

TEST(NearestGrid, GatedNearestMatchesBruteForce) {
  std::mt19937 rng(21);
  for (const double cell : {0.04, 0.1, 0.5}) {
    const Points2 pts = random_points(800, rng);
    const NearestGrid grid(pts, cell);
    EXPECT_DOUBLE_EQ(grid.radius(), cell);
    std::uniform_real_distribution<double> u(-2.3, 2.3);
    for (int q = 0; q < 3000; ++q) {
      const Vec2 x(u(rng), u(rng));
      const double gate2 = cell * cell;
      double best = gate2;
      bool any = false;
      for (int i = 0; i < pts.rows(); ++i) {
        const double d2 = (pts.row(i).transpose() - x).squaredNorm();
        if (d2 < best) {
          best = d2;
          any = true;
        }
      }
      std::uint32_t idx;
      double d2;
      ASSERT_EQ(grid.nearest(x, &idx, &d2, gate2), any);
      if (any) {
        EXPECT_DOUBLE_EQ(d2, best);
        EXPECT_DOUBLE_EQ((pts.row(idx).transpose() - x).squaredNorm(), best);
      }
      // Radius query: exactly the points within the radius.
      std::vector<std::uint32_t> got, want;
      grid.for_each_within(x, gate2, [&](double, double, std::uint32_t i) { got.push_back(i); });
      for (int i = 0; i < pts.rows(); ++i)
        if ((pts.row(i).transpose() - x).squaredNorm() <= gate2) want.push_back(static_cast<std::uint32_t>(i));
      std::sort(got.begin(), got.end());
      ASSERT_EQ(got, want);
    }
  }
}

TEST(NearestGrid, KnnMatchesBruteForceAtAnyDistance) {
  std::mt19937 rng(5);
  for (const double cell : {0.02, 0.1, 1.0}) {
    const Points2 pts = random_points(500, rng);
    const NearestGrid grid(pts, cell);
    std::uniform_real_distribution<double> u(-4.0, 4.0);  // also far outside the points
    for (int t = 0; t < 400; ++t) {
      const Vec2 x = t % 4 == 0 ? Vec2(pts.row(t).transpose()) : Vec2(u(rng), u(rng));
      for (const std::size_t k : {1u, 7u, 40u}) {
        std::vector<double> want;
        for (int i = 0; i < pts.rows(); ++i) want.push_back((pts.row(i).transpose() - x).squaredNorm());
        std::sort(want.begin(), want.end());
        std::vector<std::uint32_t> idx(k);
        std::vector<double> d2(k);
        ASSERT_EQ(grid.knn(x, k, idx.data(), d2.data()), k);
        for (std::size_t j = 0; j < k; ++j) {
          EXPECT_DOUBLE_EQ(d2[j], want[j]);
          EXPECT_DOUBLE_EQ((pts.row(idx[j]).transpose() - x).squaredNorm(), d2[j]);
        }
      }
    }
  }
  // The k-th distance alone, by its own shortcut.
  {
    const Points2 pts = random_points(400, rng);
    const NearestGrid grid(pts, 0.05);
    std::vector<double> scratch;
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    for (int t = 0; t < 300; ++t) {
      const Vec2 x(u(rng), u(rng));
      std::vector<double> want;
      for (int i = 0; i < pts.rows(); ++i) want.push_back((pts.row(i).transpose() - x).squaredNorm());
      std::sort(want.begin(), want.end());
      for (const std::size_t k : {1u, 10u, 60u}) EXPECT_DOUBLE_EQ(grid.kth_nearest2(x, k, scratch), want[k - 1]);
    }
  }
  // A search allowed too few rings says so (0, or -1 for the k-th distance) rather than
  // answering wrong; allowed enough, it answers as before.
  {
    Points2 far(12, 2);
    for (int i = 0; i < 12; ++i) far.row(i) << 0.1 * i, (i % 2 ? 5.0 : 0.0);  // two rows 5 m apart
    const NearestGrid grid(far, 0.1);
    std::uint32_t idx[8];
    double d2[8];
    EXPECT_EQ(grid.knn(Vec2(0.0, 0.0), 8, idx, d2, 2), 0u);  // the 8th is on the far row
    EXPECT_EQ(grid.knn(Vec2(0.0, 0.0), 8, idx, d2, 100), 8u);
    std::vector<double> scratch;
    EXPECT_EQ(grid.kth_nearest2(Vec2(0.0, 0.0), 8, scratch, 2), -1.0);
    EXPECT_DOUBLE_EQ(grid.kth_nearest2(Vec2(0.0, 0.0), 8, scratch), d2[7]);
  }
  // Fewer points than asked for: all of them.
  Points2 three(3, 2);
  three << 0, 0, 1, 0, 0, 1;
  const NearestGrid small(three, 0.1);
  std::uint32_t idx[5];
  double d2[5];
  EXPECT_EQ(small.knn(Vec2(0.2, 0.1), 5, idx, d2), 3u);
  EXPECT_EQ(idx[0], 0u);
}

TEST(NearestGrid, HugeExtentGrowsCellsAndStaysExact) {
  Points2 pts(3, 2);
  pts << -500, -500, 500, 500, 0.0, 0.01;
  const NearestGrid grid(pts, 0.01, 1000);
  EXPECT_GE(grid.radius(), 0.01);
  std::uint32_t idx;
  double d2;
  ASSERT_TRUE(grid.nearest(Vec2(0.0, 0.0), &idx, &d2, 2e-4));
  EXPECT_EQ(idx, 2u);
  EXPECT_FALSE(grid.nearest(Vec2(3.0, 3.0), &idx, &d2, 1e-4));
}
