#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "lidarmap/icp.hpp"
#include "synthetic.hpp"

using namespace lidarmap;

namespace {
// Source = the target's own points seen from a moved pose: exact correspondences exist.
struct Pair {
  Points2 source, target;
  Pose2 truth;  // maps source into target
};

Pair exact_pair(const Pose2& truth, std::mt19937& rng) {
  Pair p;
  p.truth = truth;
  p.target = synth::scan(Pose2(0.1, -0.05, 0.2), 720, 0.0, rng);
  p.source = transform_points(truth.inverse(), p.target);
  return p;
}

// Source scanned independently from the moved pose: different samples, optional noise.
Pair rescanned_pair(const Pose2& truth, double noise, std::mt19937& rng) {
  Pair p;
  const Pose2 a(0.1, -0.05, 0.2);
  p.truth = truth;
  p.target = synth::scan(a, 600, noise, rng);
  p.source = synth::scan(a.compose(truth), 600, noise, rng, 0.003);
  return p;
}
}  // namespace

TEST(Icp, PointToPointRecoversExactMotion) {
  std::mt19937 rng(11);
  for (const Pose2 truth : {Pose2(0.02, -0.01, 0.03), Pose2(-0.015, 0.025, -0.05), Pose2(0.0, 0.0, 0.0)}) {
    const Pair p = exact_pair(truth, rng);
    IcpOptions o;
    o.tolerance = 1e-12;
    const IcpResult r = icp(p.source, p.target, Mat3::Identity(), o);
    const Pose2 e = Pose2::from_matrix(r.transformation);
    EXPECT_TRUE(r.converged);
    EXPECT_NEAR(e.x, truth.x, 1e-6);
    EXPECT_NEAR(e.y, truth.y, 1e-6);
    EXPECT_NEAR(e.theta, truth.theta, 1e-6);
    EXPECT_DOUBLE_EQ(r.fitness, 1.0);
    EXPECT_LT(r.rmse, 1e-6);
  }
}

TEST(Icp, PointToLineRecoversExactMotionInFewIterations) {
  std::mt19937 rng(12);
  const Pose2 truth(0.025, 0.015, -0.06);
  const Pair p = exact_pair(truth, rng);
  IcpOptions o;
  o.method = IcpMethod::PointToLine;
  o.tolerance = 1e-12;
  const IcpResult r = icp(p.source, p.target, Mat3::Identity(), o);
  const Pose2 e = Pose2::from_matrix(r.transformation);
  EXPECT_TRUE(r.converged);
  EXPECT_NEAR(e.x, truth.x, 1e-6);
  EXPECT_NEAR(e.y, truth.y, 1e-6);
  EXPECT_NEAR(e.theta, truth.theta, 1e-6);
  EXPECT_LE(r.iterations, 15);
}

TEST(Icp, NoisyRescannedPairsWithinMillimetres) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> ut(-0.03, 0.03), ua(-0.08, 0.08);
  for (const IcpMethod m : {IcpMethod::PointToPoint, IcpMethod::PointToLine}) {
    double worst_t = 0, worst_a = 0;
    for (int k = 0; k < 20; ++k) {
      const Pose2 truth(ut(rng), ut(rng), ua(rng));
      const Pair p = rescanned_pair(truth, 0.01, rng);
      IcpOptions o;
      o.method = m;
      o.max_distance = 0.1;
      const IcpResult r = icp(p.source, p.target, Mat3::Identity(), o);
      const Pose2 e = Pose2::from_matrix(r.transformation);
      worst_t = std::max(worst_t, std::hypot(e.x - truth.x, e.y - truth.y));
      worst_a = std::max(worst_a, std::abs(wrap_angle(e.theta - truth.theta)));
    }
    EXPECT_LT(worst_t, 0.006) << "method " << static_cast<int>(m);
    EXPECT_LT(worst_a, 0.006) << "method " << static_cast<int>(m);
  }
}

TEST(Icp, InitialGuessIsUsedAndResultComposes) {
  std::mt19937 rng(14);
  // A motion too large for identity start with a 4 cm gate, recovered from a near guess.
  const Pose2 truth(0.3, -0.2, 0.6);
  const Pair p = exact_pair(truth, rng);
  IcpOptions o;
  o.tolerance = 1e-12;
  const Pose2 guess(0.29, -0.21, 0.59);
  const IcpResult r = icp(p.source, p.target, guess.matrix(), o);
  const Pose2 e = Pose2::from_matrix(r.transformation);
  EXPECT_NEAR(e.x, truth.x, 1e-6);
  EXPECT_NEAR(e.y, truth.y, 1e-6);
  EXPECT_NEAR(e.theta, truth.theta, 1e-6);
}

TEST(Icp, RobustKernelAndTrimmingResistOutliers) {
  std::mt19937 rng(15);
  const Pose2 truth(0.02, 0.01, 0.04);
  Pair p = exact_pair(truth, rng);
  // Replace a fifth of the source by clutter near the walls.
  std::uniform_real_distribution<double> off(-0.03, 0.03);
  for (int i = 0; i < p.source.rows(); i += 5) p.source.row(i) += Eigen::RowVector2d(off(rng), off(rng));
  IcpOptions plain;
  plain.method = IcpMethod::PointToLine;
  IcpOptions robust = plain;
  robust.kernel = RobustKernel::Cauchy;
  robust.kernel_scale = 0.005;
  IcpOptions trimmed = plain;
  trimmed.trim_fraction = 0.7;
  auto err = [&](const IcpOptions& o) {
    const Pose2 e = Pose2::from_matrix(icp(p.source, p.target, Mat3::Identity(), o).transformation);
    return std::hypot(e.x - truth.x, e.y - truth.y) + std::abs(e.theta - truth.theta);
  };
  EXPECT_LT(err(robust), 0.5 * err(plain));
  EXPECT_LT(err(trimmed), 0.5 * err(plain));
  EXPECT_LT(err(robust), 2e-3);
}

TEST(Icp, EmptyInputsDoNotConverge) {
  const Points2 none(0, 2);
  Points2 some(3, 2);
  some << 0, 0, 1, 0, 0, 1;
  const IcpOptions o;
  const IcpResult a = icp(none, some, Mat3::Identity(), o);
  EXPECT_FALSE(a.converged);
  EXPECT_EQ(a.fitness, 0.0);
  const IcpResult b = icp(some, none, Mat3::Identity(), o);
  EXPECT_FALSE(b.converged);
  // Far apart: no correspondence within the gate.
  Points2 far = some;
  far.col(0).array() += 5.0;
  const IcpResult c = icp(far, some, Mat3::Identity(), o);
  EXPECT_FALSE(c.converged);
  EXPECT_EQ(c.correspondences, 0u);
}

TEST(Icp, BadOptionsThrow) {
  Points2 some(3, 2);
  some << 0, 0, 1, 0, 0, 1;
  IcpOptions o;
  o.max_distance = 0;
  EXPECT_THROW(icp(some, some, Mat3::Identity(), o), std::invalid_argument);
  o = IcpOptions();
  o.trim_fraction = 0;
  EXPECT_THROW(icp(some, some, Mat3::Identity(), o), std::invalid_argument);
  EXPECT_THROW(parse_icp_method("plane"), std::invalid_argument);
}

TEST(Icp, CovarianceTracksNoiseAndDegeneracy) {
  std::mt19937 rng(16);
  // Empirical spread of the estimate over noisy pairs vs the reported covariance.
  const Pose2 truth(0.01, 0.0, 0.02);
  std::vector<Vec3> errs;
  Mat3 mean_cov = Mat3::Zero();
  const int n = 40;
  for (int k = 0; k < n; ++k) {
    const Pair p = rescanned_pair(truth, 0.01, rng);
    IcpOptions o;
    o.method = IcpMethod::PointToLine;
    o.max_distance = 0.1;
    const IcpResult r = icp(p.source, p.target, Mat3::Identity(), o);
    const Pose2 e = Pose2::from_matrix(r.transformation);
    errs.push_back(Vec3(e.x - truth.x, e.y - truth.y, e.theta - truth.theta));
    mean_cov += r.covariance / n;
  }
  Vec3 var = Vec3::Zero();
  for (const auto& e : errs) var += e.cwiseProduct(e) / n;
  for (int i = 0; i < 3; ++i) {
    // Same order of magnitude: within a factor of 5 either way.
    EXPECT_LT(var[i], 5 * mean_cov(i, i)) << i;
    EXPECT_GT(var[i], mean_cov(i, i) / 5) << i;
  }
  // A single straight wall: motion along it is unobservable and must not look certain.
  Points2 wall(200, 2);
  for (int i = 0; i < 200; ++i) wall.row(i) << -1.0 + i * 0.01, 0.5;
  IcpOptions o;
  o.method = IcpMethod::PointToLine;
  const IcpResult r = icp(wall, wall, Mat3::Identity(), o);
  EXPECT_GT(r.covariance(0, 0), 1.0);
  EXPECT_LT(r.covariance(1, 1), 1e-3);
}

TEST(Icp, ReusedAnswersEqualFreshSearches) {
  // The grid search reuses an answer while a point stays within its certified margin;
  // a matcher whose gate exceeds its grid searches the kd-tree afresh every pass. The
  // two must make the same correspondences, hence the same steps and the same answer.
  std::mt19937 rng(17);
  for (const IcpMethod method : {IcpMethod::PointToPoint, IcpMethod::PointToLine}) {
    for (int t = 0; t < 5; ++t) {
      const Pair p = rescanned_pair(Pose2(0.01 * t - 0.02, 0.015, 0.02 * t - 0.04), 0.01, rng);
      IcpOptions o;
      o.method = method;
      o.coarse_stride = 0;
      const IcpMatcher grid_matcher(p.target);
      const IcpResult a = grid_matcher.align(p.source, Mat3::Identity(), o);
      const IcpMatcher tree_matcher(p.target);
      IcpOptions narrow = o;
      narrow.max_distance = 1e-3;  // builds the grid for a 1 mm gate
      tree_matcher.align(p.source, Mat3::Identity(), narrow);
      const IcpResult b = tree_matcher.align(p.source, Mat3::Identity(), o);  // 40 mm: kd-tree
      EXPECT_EQ(a.iterations, b.iterations);
      EXPECT_EQ(a.correspondences, b.correspondences);
      EXPECT_LT((a.transformation - b.transformation).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_DOUBLE_EQ(a.rmse, b.rmse);
    }
  }
}

TEST(Icp, CoarseStartReachesTheSameAnswer) {
  std::mt19937 rng(18);
  for (int t = 0; t < 8; ++t) {
    const Pose2 truth(0.02 * std::sin(t), 0.02 * std::cos(t), 0.06 * std::sin(2.0 * t));
    const Pair p = rescanned_pair(truth, 0.01, rng);
    IcpOptions o;
    o.method = IcpMethod::PointToLine;
    o.coarse_stride = 0;
    const IcpResult full = icp(p.source, p.target, Mat3::Identity(), o);
    o.coarse_stride = 8;  // 600 points: the first steps use 75
    const IcpResult coarse = icp(p.source, p.target, Mat3::Identity(), o);
    ASSERT_TRUE(full.converged && coarse.converged);
    const Pose2 a = Pose2::from_matrix(full.transformation), b = Pose2::from_matrix(coarse.transformation);
    EXPECT_LT(std::hypot(a.x - b.x, a.y - b.y), 1e-4) << t;  // 0.1 mm, against errors of about 1 mm
    EXPECT_LT(std::abs(a.theta - b.theta), 1e-4) << t;
    EXPECT_NEAR(full.fitness, coarse.fitness, 0.01);
  }
  IcpOptions bad;
  bad.coarse_stride = -1;
  Points2 some(3, 2);
  some << 0, 0, 1, 0, 0, 1;
  EXPECT_THROW(icp(some, some, Mat3::Identity(), bad), std::invalid_argument);
}

TEST(Icp, LocalLinesOfAnOrderedScanDoNotReachAcrossAGap) {
  // Two parallel walls 30 mm apart, each sampled in order (a scan sees the near wall, then
  // the far one through a gap). Within the lines' radius of each other, a radius
  // neighbourhood mixes both walls; a scan-order run keeps to its own wall.
  const int n = 200;
  Points2 ordered(2 * n, 2);
  for (int i = 0; i < n; ++i) {
    ordered.row(i) << -1.0 + 0.01 * i, 0.0;
    ordered.row(n + i) << 1.0 - 0.01 * i, 0.03;
  }
  const IcpMatcher m(ordered);
  int mixed = 0;
  for (int i = 20; i < n - 20; ++i) {
    EXPECT_NEAR(std::abs(m.normals()(i, 1)), 1.0, 1e-9) << i;  // horizontal wall: normal along y
    EXPECT_NEAR(m.line_points()(i, 1), 0.0, 1e-9) << i;         // on its own wall
  }
  // A sweep that leaves the near wall for a far one and comes back (an occluder's far side
  // seen between): the runs never cross the jumps, so no near-wall line leans towards the
  // far wall, even at the points where the sweep returns.
  Points2 sweep(3 * 100, 2);
  for (int i = 0; i < 100; ++i) {
    sweep.row(i) << -1.0 + 0.01 * i, 0.0;        // near wall, left part
    sweep.row(100 + i) << -0.5 + 0.01 * i, 0.02;  // far wall, 20 mm behind, within the radius
    sweep.row(200 + i) << 0.0 + 0.01 * i, 0.0;    // near wall again
  }
  const IcpMatcher w(sweep);
  for (const int i : {95, 99, 200, 204, 295}) EXPECT_NEAR(w.line_points()(i, 1), 0.0, 1e-9) << i;
  // The same points shuffled: radius neighbourhoods, whose centroids fall between walls.
  std::mt19937 rng(19);
  std::vector<int> perm(2 * n);
  for (int i = 0; i < 2 * n; ++i) perm[i] = i;
  std::shuffle(perm.begin(), perm.end(), rng);
  Points2 shuffled(2 * n, 2);
  for (int i = 0; i < 2 * n; ++i) shuffled.row(i) = ordered.row(perm[i]);
  const IcpMatcher s(shuffled);
  for (int i = 0; i < 2 * n; ++i)
    if (perm[i] >= 20 && perm[i] < n - 20 && std::abs(s.line_points()(i, 1)) > 1e-3) ++mixed;
  EXPECT_GT(mixed, n / 2);
}
