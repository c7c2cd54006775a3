#include "lidarmap/ekf.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <stdexcept>
#include <string>

#include "lidarmap/se2.hpp"

namespace lidarmap {

Vec3 unicycle_motion(const Vec3& x, double v, double omega, double dt) {
  return {x[0] + v * dt * std::cos(x[2]), x[1] + v * dt * std::sin(x[2]), wrap_angle(x[2] + omega * dt)};
}

Mat3 unicycle_jacobian(const Vec3& x, double v, double /*omega*/, double dt) {
  Mat3 F = Mat3::Identity();
  F(0, 2) = -v * std::sin(x[2]) * dt;
  F(1, 2) = v * std::cos(x[2]) * dt;
  return F;
}

Vec3 odometry_motion(const Vec3& x, const Vec3& d) {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  return {x[0] + c * d[0] - s * d[1], x[1] + s * d[0] + c * d[1], wrap_angle(x[2] + d[2])};
}

Mat3 odometry_jacobian(const Vec3& x, const Vec3& d) {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  Mat3 F = Mat3::Identity();
  F(0, 2) = -s * d[0] - c * d[1];
  F(1, 2) = c * d[0] - s * d[1];
  return F;
}

void check_covariance(const Eigen::MatrixXd& M, const char* name, bool allow_semidefinite) {
  const std::string n(name);
  if (M.rows() != M.cols()) throw std::invalid_argument(n + " must be square");
  if (!M.allFinite()) throw std::invalid_argument(n + " must be finite (no NaN or inf)");
  const double scale = std::max(1.0, M.cwiseAbs().maxCoeff());
  if (!((M - M.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale))
    throw std::invalid_argument(n + " must be symmetric");
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(M, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues().minCoeff();
  if (allow_semidefinite ? lo < 0.0 : !(lo > 0.0))
    throw std::invalid_argument(n + (allow_semidefinite ? " must be positive semidefinite" : " must be positive definite"));
}

Ekf::Ekf(const Vec3& x0, const Mat3& P0, const Mat3& Q, const Mat3& R) {
  if (!x0.allFinite()) throw std::invalid_argument("x0 must be finite");
  check_covariance(P0, "P0");
  check_covariance(Q, "Q", /*allow_semidefinite=*/true);
  check_covariance(R, "R");
  x_ = x0;
  x_[2] = wrap_angle(x_[2]);
  P_ = P0;
  Q_ = Q;
  R_ = R;
}

void Ekf::set_Q(const Mat3& Q) {
  check_covariance(Q, "Q", true);
  Q_ = Q;
}
void Ekf::set_R(const Mat3& R) {
  check_covariance(R, "R");
  R_ = R;
}
void Ekf::set_state(const Vec3& x, const Mat3& P) {
  if (!x.allFinite()) throw std::invalid_argument("x must be finite");
  check_covariance(P, "P");
  x_ = x;
  x_[2] = wrap_angle(x_[2]);
  P_ = P;
}

void Ekf::predict(double v, double omega, double dt) {
  if (!std::isfinite(v) || !std::isfinite(omega)) throw std::invalid_argument("v and omega must be finite");
  if (!(dt >= 0.0) || !std::isfinite(dt)) throw std::invalid_argument("dt must be a finite number of seconds >= 0");
  const Mat3 F = unicycle_jacobian(x_, v, omega, dt);  // at the prior mean (eq. 29.1)
  x_ = unicycle_motion(x_, v, omega, dt);              // eq. 6 / 19
  P_ = F * P_ * F.transpose() + Q_ * dt;               // eq. 20
  P_ = (0.5 * (P_ + P_.transpose())).eval();  // eval: P_ appears on both sides
}

void Ekf::predict_delta(const Vec3& delta, double dt) {
  if (!delta.allFinite()) throw std::invalid_argument("delta must be finite");
  if (!(dt >= 0.0) || !std::isfinite(dt)) throw std::invalid_argument("dt must be a finite number of seconds >= 0");
  const Mat3 F = odometry_jacobian(x_, delta);
  x_ = odometry_motion(x_, delta);
  P_ = F * P_ * F.transpose() + Q_ * dt;
  P_ = (0.5 * (P_ + P_.transpose())).eval();  // eval: P_ appears on both sides
}

void Ekf::update_linear(const Eigen::VectorXd& z, const Eigen::MatrixXd& H, const Eigen::MatrixXd& R,
                        const std::vector<bool>& angle_rows) {
  const Eigen::Index m = z.size();
  if (m == 0) throw std::invalid_argument("z must not be empty");
  if (H.rows() != m || H.cols() != 3) throw std::invalid_argument("H must have shape (len(z), 3)");
  if (R.rows() != m || R.cols() != m) throw std::invalid_argument("R must have shape (len(z), len(z))");
  if (!z.allFinite()) throw std::invalid_argument("z must be finite (no NaN or inf)");
  if (!H.allFinite()) throw std::invalid_argument("H must be finite");
  check_covariance(R, "R");

  Eigen::VectorXd y = z - H * x_;  // innovation (eq. 25)
  for (Eigen::Index i = 0; i < m; ++i)
    if (static_cast<std::size_t>(i) < angle_rows.size() && angle_rows[static_cast<std::size_t>(i)])
      y[i] = wrap_angle(y[i]);
  const Eigen::MatrixXd PHt = P_ * H.transpose();
  Eigen::MatrixXd S = H * PHt + R;  // eq. 24
  S = (0.5 * (S + S.transpose())).eval();
  Eigen::LDLT<Eigen::MatrixXd> ldlt(S);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all())
    throw std::runtime_error("innovation covariance S is not positive definite");
  // K = P H^T S^-1, from S K^T = H P (S symmetric): a solve, not an inverse (eq. 23).
  const Eigen::MatrixXd K = ldlt.solve(PHt.transpose()).transpose();
  x_ += K * y;
  x_[2] = wrap_angle(x_[2]);
  // Joseph form (I - K H) P (I - K H)^T + K R K^T: symmetric and PSD whatever the gain.
  const Mat3 IKH = Mat3::Identity() - K * H;
  P_ = IKH * P_ * IKH.transpose() + K * R * K.transpose();
  P_ = (0.5 * (P_ + P_.transpose())).eval();  // eval: P_ appears on both sides
  nis_ = y.dot(ldlt.solve(y));
  innovation_ = y;
  S_ = S;
}

void Ekf::update_pose(const Vec3& z, const Mat3& R) {
  update_linear(z, Eigen::MatrixXd::Identity(3, 3), R, {false, false, true});
}

void Ekf::update_heading(double theta, double variance) {
  if (!(variance > 0.0) || !std::isfinite(variance)) throw std::invalid_argument("variance must be positive (rad^2)");
  Eigen::VectorXd z(1);
  z << theta;
  Eigen::MatrixXd H(1, 3);
  H << 0, 0, 1;
  Eigen::MatrixXd R(1, 1);
  R << variance;
  update_linear(z, H, R, {true});
}

}  // namespace lidarmap
