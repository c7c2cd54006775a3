#include "lidarmap/se2.hpp"

#include <cmath>

namespace lidarmap {

double wrap_angle(double a) {
  if (!std::isfinite(a)) return a;
  constexpr double kTwoPi = 2.0 * M_PI;
  double r = std::fmod(a, kTwoPi);  // (-2pi, 2pi)
  if (r > M_PI) r -= kTwoPi;
  if (r <= -M_PI) r += kTwoPi;
  return r;
}

Mat2 Pose2::rotation() const {
  const double c = std::cos(theta), s = std::sin(theta);
  Mat2 R;
  R << c, -s, s, c;
  return R;
}

Mat3 Pose2::matrix() const {
  Mat3 T = Mat3::Identity();
  T.topLeftCorner<2, 2>() = rotation();
  T(0, 2) = x;
  T(1, 2) = y;
  return T;
}

Pose2 Pose2::from_matrix(const Mat3& T) { return {T(0, 2), T(1, 2), std::atan2(T(1, 0), T(0, 0))}; }

Pose2 Pose2::compose(const Pose2& o) const {
  const double c = std::cos(theta), s = std::sin(theta);
  return {x + c * o.x - s * o.y, y + s * o.x + c * o.y, wrap_angle(theta + o.theta)};
}

Pose2 Pose2::inverse() const {
  const double c = std::cos(theta), s = std::sin(theta);
  return {-(c * x + s * y), -(-s * x + c * y), wrap_angle(-theta)};
}

Vec2 Pose2::apply(const Vec2& p) const { return rotation() * p + translation(); }

Points2 transform_points(const Mat3& T, const PointsRef& points) {
  const Mat2 R = T.topLeftCorner<2, 2>();
  const Eigen::RowVector2d t(T(0, 2), T(1, 2));
  Points2 out = points * R.transpose();
  out.rowwise() += t;
  return out;
}

Points2 transform_points(const Pose2& pose, const PointsRef& points) {
  return transform_points(pose.matrix(), points);
}

}  // namespace lidarmap
