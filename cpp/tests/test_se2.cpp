#include <gtest/gtest.h>

#include <cmath>
#include <vector>
#include <random>

#include "lidarmap/scan.hpp"
#include "lidarmap/se2.hpp"

using namespace lidarmap;

TEST(Se2, WrapAngleRange) {
  EXPECT_DOUBLE_EQ(wrap_angle(M_PI), M_PI);
  EXPECT_DOUBLE_EQ(wrap_angle(-M_PI), M_PI);
  EXPECT_NEAR(wrap_angle(3 * M_PI / 2), -M_PI / 2, 1e-15);
  EXPECT_NEAR(wrap_angle(-7.0), -7.0 + 2 * M_PI, 1e-15);
  EXPECT_NEAR(wrap_angle(100.0), 100.0 - 32 * M_PI, 1e-12);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-50, 50);
  for (int i = 0; i < 1000; ++i) {
    const double a = u(rng), w = wrap_angle(a);
    EXPECT_GT(w, -M_PI);
    EXPECT_LE(w, M_PI);
    EXPECT_NEAR(std::remainder(a - w, 2 * M_PI), 0.0, 1e-12);
  }
}

TEST(Se2, MatrixRoundTripAndCompose) {
  const Pose2 a(1.0, -2.0, 0.7), b(-0.3, 0.5, -2.9);
  const Pose2 r = Pose2::from_matrix(a.matrix());
  EXPECT_NEAR(r.x, a.x, 1e-15);
  EXPECT_NEAR(r.y, a.y, 1e-15);
  EXPECT_NEAR(r.theta, a.theta, 1e-15);
  const Mat3 ab = a.matrix() * b.matrix();
  const Pose2 c = a.compose(b);
  EXPECT_TRUE(c.matrix().isApprox(ab, 1e-12));
  const Pose2 e = a.compose(a.inverse());
  EXPECT_NEAR(e.x, 0, 1e-15);
  EXPECT_NEAR(e.y, 0, 1e-15);
  EXPECT_NEAR(e.theta, 0, 1e-15);
}

TEST(Se2, TransformPointsMatchesEquation2) {
  const Pose2 p(0.5, 0.25, M_PI / 6);
  Points2 pts(2, 2);
  pts << 1, 0, 0.2, -0.4;
  const Points2 out = transform_points(p, pts);
  for (int i = 0; i < 2; ++i) {
    const double xr = pts(i, 0), yr = pts(i, 1);
    EXPECT_NEAR(out(i, 0), std::cos(p.theta) * xr - std::sin(p.theta) * yr + p.x, 1e-15);
    EXPECT_NEAR(out(i, 1), std::sin(p.theta) * xr + std::cos(p.theta) * yr + p.y, 1e-15);
  }
}

TEST(Scan, PolarToCartesianDropsInvalid) {
  Eigen::VectorXd r(6), a(6);
  r << 1.0, 0.0, NAN, 0.05, 2.0, INFINITY;
  a << 0.0, 0.1, 0.2, 0.3, M_PI / 2, 0.5;
  std::vector<std::size_t> kept;
  const Points2 p = polar_to_cartesian(r, a, 0.12, 10.0, &kept);
  ASSERT_EQ(p.rows(), 2);
  EXPECT_EQ(kept, (std::vector<std::size_t>{0, 4}));
  EXPECT_NEAR(p(0, 0), 1.0, 1e-15);
  EXPECT_NEAR(p(1, 0), 0.0, 1e-15);
  EXPECT_NEAR(p(1, 1), 2.0, 1e-15);
}

TEST(Scan, RevolutionStarts) {
  Eigen::VectorXd a(8);
  a << 6.0, 6.2, 0.1, 3.0, 6.1, 0.05, 1.0, 2.0;
  const auto s = revolution_starts(a);
  EXPECT_EQ(s, (std::vector<std::size_t>{2, 5}));
  // A clockwise sensor: bearings decrease and wrap upwards.
  Eigen::VectorXd b(7);
  b << 0.3, 0.1, 6.2, 4.0, 2.0, 0.05, 6.1;
  EXPECT_EQ(revolution_starts(b), (std::vector<std::size_t>{2, 6}));
}

// Against a brute-force reference: a point is kept iff no earlier point shares its voxel.
TEST(Scan, VoxelDownsampleKeepsTheFirstPointOfEachVoxel) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  Points2 p(2000, 2);
  for (Eigen::Index i = 0; i < p.rows(); ++i) p.row(i) << u(rng), u(rng);
  p.row(7) << 0.0, -0.0;  // voxel boundaries and negative coordinates
  p.row(8) << -1e-12, 0.0;
  const double size = 0.25;
  const Points2 got = voxel_downsample(p, size);
  std::vector<Eigen::Index> want;
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    bool first = true;
    for (Eigen::Index j = 0; j < i && first; ++j)
      first = !(std::floor(p(j, 0) / size) == std::floor(p(i, 0) / size) &&
                std::floor(p(j, 1) / size) == std::floor(p(i, 1) / size));
    if (first) want.push_back(i);
  }
  ASSERT_EQ(got.rows(), static_cast<Eigen::Index>(want.size()));
  for (std::size_t k = 0; k < want.size(); ++k) EXPECT_EQ(got.row(static_cast<Eigen::Index>(k)), p.row(want[k]));
  EXPECT_EQ(voxel_downsample(Points2(0, 2), size).rows(), 0);
  EXPECT_THROW(voxel_downsample(p, 0.0), std::invalid_argument);
  p(3, 1) = std::nan("");
  EXPECT_THROW(voxel_downsample(p, size), std::invalid_argument);
}
