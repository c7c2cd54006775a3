#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>

#include "lidarmap/ekf.hpp"
#include "lidarmap/se2.hpp"

using namespace lidarmap;

TEST(Ekf, JacobianMatchesFiniteDifferences) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int k = 0; k < 50; ++k) {
    const Vec3 x(u(rng), u(rng), u(rng));
    const double v = u(rng) * 0.2, w = u(rng), dt = 0.05 + std::abs(u(rng)) * 0.3;
    const Mat3 F = unicycle_jacobian(x, v, w, dt);
    Mat3 Fn;
    const double h = 1e-6;
    for (int j = 0; j < 3; ++j) {
      Vec3 a = x, b = x;
      a[j] += h;
      b[j] -= h;
      Vec3 d = unicycle_motion(a, v, w, dt) - unicycle_motion(b, v, w, dt);
      d[2] = wrap_angle(d[2]);
      Fn.col(j) = d / (2 * h);
    }
    EXPECT_TRUE(F.isApprox(Fn, 1e-7)) << "F=\n" << F << "\nFn=\n" << Fn;
  }
}

TEST(Ekf, PredictFollowsEquation6AndScalesQWithDt) {
  const Mat3 Q = Vec3(1e-4, 2e-4, 3e-4).asDiagonal();
  Ekf f(Vec3(1, 2, 0.5), Mat3::Identity() * 1e-6, Q, Mat3::Identity() * 1e-2);
  f.predict(0.4, 0.2, 0.5);
  EXPECT_NEAR(f.x()[0], 1 + 0.4 * 0.5 * std::cos(0.5), 1e-15);
  EXPECT_NEAR(f.x()[1], 2 + 0.4 * 0.5 * std::sin(0.5), 1e-15);
  EXPECT_NEAR(f.x()[2], 0.6, 1e-15);
  // Ten predictions of 0.1 s with v = 0 accumulate Q * 1 s.
  Ekf g(Vec3::Zero(), Mat3::Identity() * 1e-6, Q, Mat3::Identity());
  for (int i = 0; i < 10; ++i) g.predict(0.0, 0.0, 0.1);
  EXPECT_TRUE(g.P().isApprox(Mat3::Identity() * 1e-6 + Q, 1e-12));
}

TEST(Ekf, HeadingInnovationIsWrapped) {
  // Filter near +179 deg, gyro reports -179 deg (or 181 deg in [0, 360)): a 2 deg innovation.
  const double a = 179.0 * M_PI / 180.0;
  for (double z : {-179.0 * M_PI / 180.0, 181.0 * M_PI / 180.0}) {
    Ekf f(Vec3(0, 0, a), Mat3::Identity() * 0.01, Mat3::Zero(), Mat3::Identity() * 0.01);
    f.update_heading(z, 0.01);
    EXPECT_NEAR(f.innovation()[0], 2.0 * M_PI / 180.0, 1e-12);
    EXPECT_NEAR(std::abs(f.x()[2]), M_PI, 0.5 * M_PI / 180.0 + 1e-9);
  }
}

TEST(Ekf, StaysSymmetricPositiveDefinite) {
  std::mt19937 rng(9);
  std::normal_distribution<double> g(0, 1);
  Ekf f(Vec3::Zero(), Mat3::Identity() * 1e-8, Vec3(1e-6, 1e-6, 1e-3).asDiagonal(),
        Vec3(4e-4, 4e-4, 1e-3).asDiagonal());
  for (int k = 0; k < 2000; ++k) {
    f.predict(0.44, 0.5 * g(rng), 0.125);
    // Very precise observations push a naive (I - KH) P update towards indefiniteness.
    f.update_pose(f.x() + Vec3(g(rng), g(rng), g(rng)) * 1e-3, Mat3::Identity() * 1e-12);
    f.update_heading(f.x()[2] + 1e-3 * g(rng), 1e-9);
    ASSERT_LT((f.P() - f.P().transpose()).cwiseAbs().maxCoeff(), 1e-18);
    Eigen::SelfAdjointEigenSolver<Mat3> es(f.P());
    ASSERT_GT(es.eigenvalues().minCoeff(), 0.0) << "step " << k;
  }
}

// The symmetrisation P = (P + P^T) / 2 must read the old P only: written in place it
// reads half-updated coefficients and leaves P a rounding error away from symmetric.
TEST(Ekf, CovarianceIsExactlySymmetricAfterEveryStep) {
  std::mt19937 rng(4);
  std::normal_distribution<double> g(0, 1);
  Ekf f(Vec3::Zero(), Mat3::Identity() * 1e-2, Vec3(1e-3, 2e-3, 3e-3).asDiagonal(),
        Vec3(4e-4, 5e-4, 1e-3).asDiagonal());
  for (int k = 0; k < 200; ++k) {
    f.predict(0.3 + 0.1 * g(rng), 0.7 * g(rng), 0.1);
    ASSERT_TRUE(f.P() == f.P().transpose()) << "predict, step " << k;
    f.predict_delta(Vec3(0.02 * g(rng), 0.01 * g(rng), 0.05 * g(rng)), 0.1);
    ASSERT_TRUE(f.P() == f.P().transpose()) << "predict_delta, step " << k;
    f.update_pose(f.x() + 1e-2 * Vec3(g(rng), g(rng), g(rng)), Vec3(1e-3, 2e-3, 5e-4).asDiagonal());
    ASSERT_TRUE(f.P() == f.P().transpose()) << "update_pose, step " << k;
  }
}

TEST(Ekf, UpdateMatchesKalmanFormulaAndNis) {
  const Mat3 P0 = Vec3(0.04, 0.09, 0.01).asDiagonal();
  const Mat3 R = Vec3(0.01, 0.01, 0.04).asDiagonal();
  Ekf f(Vec3::Zero(), P0, Mat3::Zero(), R);
  const Vec3 z(0.1, -0.2, 0.05);
  f.update_pose(z, R);
  for (int i = 0; i < 3; ++i) {
    const double k = P0(i, i) / (P0(i, i) + R(i, i));
    EXPECT_NEAR(f.x()[i], k * z[i], 1e-15);
    EXPECT_NEAR(f.P()(i, i), (1 - k) * P0(i, i), 1e-15);
  }
  double nis = 0;
  for (int i = 0; i < 3; ++i) nis += z[i] * z[i] / (P0(i, i) + R(i, i));
  EXPECT_NEAR(f.nis(), nis, 1e-12);
}

TEST(Ekf, BadInputThrows) {
  const Mat3 I = Mat3::Identity();
  EXPECT_THROW(Ekf(Vec3::Zero(), -I, I, I), std::invalid_argument);
  EXPECT_THROW(Ekf(Vec3::Zero(), I, I, Mat3::Zero()), std::invalid_argument);
  Mat3 asym = I;
  asym(0, 1) = 0.5;
  EXPECT_THROW(Ekf(Vec3::Zero(), asym, I, I), std::invalid_argument);
  Ekf f(Vec3::Zero(), I, I, I);
  EXPECT_THROW(f.predict(1, 0, -0.1), std::invalid_argument);
  EXPECT_THROW(f.predict(NAN, 0, 0.1), std::invalid_argument);
  EXPECT_THROW(f.update_heading(0.0, 0.0), std::invalid_argument);
  EXPECT_THROW(f.update_pose(Vec3(NAN, 0, 0)), std::invalid_argument);
}

TEST(Ekf, OdometryJacobianMatchesFiniteDifferencesAndComposes) {
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> u(-2, 2);
  for (int k = 0; k < 50; ++k) {
    const Vec3 x(u(rng), u(rng), u(rng)), d(0.1 * u(rng), 0.05 * u(rng), 0.3 * u(rng));
    const Mat3 F = odometry_jacobian(x, d);
    Mat3 Fn;
    const double h = 1e-6;
    for (int j = 0; j < 3; ++j) {
      Vec3 a = x, b = x;
      a[j] += h;
      b[j] -= h;
      Vec3 dd = odometry_motion(a, d) - odometry_motion(b, d);
      dd[2] = wrap_angle(dd[2]);
      Fn.col(j) = dd / (2 * h);
    }
    EXPECT_TRUE(F.isApprox(Fn, 1e-7));
    const Pose2 c = Pose2(x).compose(Pose2(d));
    const Vec3 m = odometry_motion(x, d);
    EXPECT_NEAR(m[0], c.x, 1e-12);
    EXPECT_NEAR(m[1], c.y, 1e-12);
    EXPECT_NEAR(m[2], c.theta, 1e-12);
  }
}
