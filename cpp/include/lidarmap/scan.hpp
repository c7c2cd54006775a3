#pragma once
// Scan assembly: polar readings to Cartesian points (eq. 26) and the split of a sample
// stream into revolutions.
#include <cstddef>
#include <vector>

#include "lidarmap/types.hpp"

namespace lidarmap {

/// Polar readings (range in m, bearing in rad, sensor frame) to points x = r cos(phi),
/// y = r sin(phi) (eq. 26). Readings that are zero, non-finite, below min_range or above
/// max_range are dropped. If `kept` is given it receives the indices of the kept readings.
Points2 polar_to_cartesian(const VectorRef& ranges, const VectorRef& angles, double min_range,
                           double max_range, std::vector<std::size_t>* kept = nullptr);

/// Indices at which a new revolution starts in a stream of bearings (rad, monotonic within
/// a revolution, increasing or decreasing: the X4 turns clockwise): where the bearing,
/// taken modulo 2*pi, jumps by more than `min_drop` rad from one sample to the next.
/// Index 0 is not reported.
std::vector<std::size_t> revolution_starts(const VectorRef& angles, double min_drop = M_PI);

/// One point per square voxel of side `size` m (voxel (floor(x / size), floor(y / size))):
/// the first point of each voxel, in input order, as a local map keeps it. Throws
/// std::invalid_argument for a non-positive size or non-finite points.
Points2 voxel_downsample(const PointsRef& points, double size);

}  // namespace lidarmap
