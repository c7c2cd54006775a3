#pragma once
// SE(2): planar rigid motions, the pose (x, y, theta) and its 3x3 homogeneous matrix.
// Thesis eq. 2/3: a point p_R in the robot frame maps to p_I = R(theta) p_R + t in the world.
#include "lidarmap/types.hpp"

namespace lidarmap {

/// Wrap an angle to (-pi, pi].
double wrap_angle(double angle);

struct Pose2 {
  double x = 0.0;      ///< m
  double y = 0.0;      ///< m
  double theta = 0.0;  ///< rad

  Pose2() = default;
  Pose2(double x_, double y_, double theta_) : x(x_), y(y_), theta(theta_) {}
  explicit Pose2(const Vec3& v) : x(v[0]), y(v[1]), theta(v[2]) {}

  Vec3 vector() const { return {x, y, theta}; }
  Vec2 translation() const { return {x, y}; }
  Mat2 rotation() const;
  /// Homogeneous matrix [[R, t], [0, 0, 1]].
  Mat3 matrix() const;
  /// Pose of a homogeneous matrix; theta = atan2(T10, T00) as the thesis reads it (eq. 27).
  static Pose2 from_matrix(const Mat3& T);

  /// this * other: first other, then this (other is expressed in this pose's frame).
  Pose2 compose(const Pose2& other) const;
  Pose2 inverse() const;
  /// Map one point from this pose's frame into the parent frame.
  Vec2 apply(const Vec2& p) const;
};

/// Points from the frame of `pose` into its parent frame (eq. 2/3), one per row.
Points2 transform_points(const Pose2& pose, const PointsRef& points);
/// Same with a homogeneous 3x3 matrix.
Points2 transform_points(const Mat3& T, const PointsRef& points);

}  // namespace lidarmap
