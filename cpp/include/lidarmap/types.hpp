#pragma once
// Basic types shared by the core. Units are SI: metres, radians, seconds.
#include <Eigen/Core>

namespace lidarmap {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;

/// A set of 2D points, one per row. Row-major so that a C-contiguous NumPy (N, 2)
/// float64 array maps onto it without a copy.
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
/// Read-only view of points that accepts any compatible Eigen expression or mapped buffer.
using PointsRef = Eigen::Ref<const Points2>;
/// Read-only view of a vector of doubles (ranges, angles, times).
using VectorRef = Eigen::Ref<const Eigen::VectorXd>;

}  // namespace lidarmap
