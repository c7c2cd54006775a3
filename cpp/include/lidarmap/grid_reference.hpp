#pragma once
// The plain loop the occupancy grid's insert is measured against: the thesis's Algorithm 1
// written as the textbook integer Bresenham walk over a dense buffer, every cell checked
// against the buffer's bounds, nothing clipped, precomputed or tiled. It updates the same
// cells, in the same order, with the same values as OccupancyGrid::insert on a fixed grid
// (tests check it), so that bench/bench_grid.py can time both on the same rays.
#include "lidarmap/grid.hpp"

namespace lidarmap {

/// For each hit (sensor frame, m; the sensor at `pose`), the cells of the line from the
/// sensor's cell to the hit's cell get `l_free`, the hit's cell `l_occ`, each addition clamped
/// to [-clamp, clamp]; cells outside `buffer` are skipped. Cell (i, j) covers x in
/// [origin_x + j r, origin_x + (j + 1) r) and y likewise with i. Inputs must be finite (not
/// checked: this is the measuring stick, not an API).
void insert_plain(LogOddsMatrix& buffer, double origin_x, double origin_y, double resolution, const Pose2& pose,
                  const PointsRef& points, double l_occ, double l_free, double clamp);

}  // namespace lidarmap
