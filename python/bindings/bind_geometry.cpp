#include "lidarmap/scan.hpp"
#include "lidarmap/se2.hpp"

#include <pybind11/stl.h>

#include "common.hpp"

namespace lidarmap_py {
using namespace lidarmap;

void define_geometry(py::module_& m) {
  m.def("wrap_angle", &wrap_angle, py::arg("angle"), "Wrap an angle (rad) to (-pi, pi].");
  m.def(
      "transform_points",
      [](const Mat3& T, PointsIn points) { return transform_points(T, points); }, py::arg("T"),
      py::arg("points").noconvert(), "Apply a 3x3 homogeneous transform to (N, 2) points (eq. 2/3).");
  m.def(
      "polar_to_cartesian",
      [](VectorIn ranges, VectorIn angles, double min_range, double max_range) {
        std::vector<std::size_t> kept;
        Points2 pts;
        {
          py::gil_scoped_release release;
          pts = polar_to_cartesian(ranges, angles, min_range, max_range, &kept);
        }
        return py::make_tuple(pts, py::array_t<std::size_t>(static_cast<py::ssize_t>(kept.size()), kept.data()));
      },
      py::arg("ranges").noconvert(), py::arg("angles").noconvert(), py::arg("min_range"), py::arg("max_range"),
      "Polar readings to (N, 2) points (eq. 26), dropping zero, non-finite and out-of-range readings; "
      "returns (points, kept_indices).");
  m.def(
      "revolution_starts",
      [](VectorIn angles, double min_drop) {
        auto s = revolution_starts(angles, min_drop);
        return py::array_t<std::size_t>(static_cast<py::ssize_t>(s.size()), s.data());
      },
      py::arg("angles").noconvert(), py::arg("min_drop"), "Indices where a new revolution starts.");
  m.def(
      "voxel_downsample",
      [](PointsIn points, double size) {
        py::gil_scoped_release release;
        return voxel_downsample(points, size);
      },
      py::arg("points").noconvert(), py::arg("size"),
      "The first point of each square voxel of side size (m), in input order.");
}

}  // namespace lidarmap_py
