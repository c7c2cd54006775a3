#include "lidarmap/raycast.hpp"

#include <memory>

#include "common.hpp"

namespace lidarmap_py {
using namespace lidarmap;

namespace {
using SegmentsIn = Eigen::Ref<const Segments>;
using IndexVector = Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1>;
}  // namespace

void define_sim(py::module_& m) {
  py::class_<RayCaster, std::shared_ptr<RayCaster>>(
      m, "RayCaster",
      "Segments (N, 4: x0, y0, x1, y1 in m) indexed in a uniform grid for ray casting.")
      .def(py::init([](SegmentsIn segments, double cell_size) {
             py::gil_scoped_release release;
             return std::make_shared<RayCaster>(segments, cell_size);
           }),
           py::arg("segments").noconvert(), py::arg("cell_size") = 0.0,
           "Index the segments; cell_size in m (0: chosen from the extent and the count).")
      .def(
          "cast",
          [](const RayCaster& self, PointsIn origins, VectorIn angles, double max_range) {
            Eigen::VectorXd ranges(origins.rows());
            IndexVector index(origins.rows());
            {
              py::gil_scoped_release release;
              self.cast_many(origins, angles, max_range, ranges, index);
            }
            return py::make_tuple(ranges, index);
          },
          py::arg("origins").noconvert(), py::arg("angles").noconvert(), py::arg("max_range"),
          "One ray per row of origins (m) at the matching angle (rad, world frame); returns "
          "(ranges in m, +inf for no hit within max_range; segment index, -1 for no hit).")
      .def_property_readonly("segments", [](const RayCaster& self) { return Segments(self.segments()); })
      .def_property_readonly("cell_size", &RayCaster::cell_size, "Grid cell side, m.")
      .def_property_readonly("shape", [](const RayCaster& self) { return py::make_tuple(self.rows(), self.columns()); },
                             "Grid shape (rows, columns).");
  m.def(
      "cast_brute_force",
      [](SegmentsIn segments, PointsIn origins, VectorIn angles, double max_range) {
        if (angles.size() != origins.rows()) throw std::invalid_argument("origins and angles must have the same length");
        Eigen::VectorXd ranges(origins.rows());
        IndexVector index(origins.rows());
        {
          py::gil_scoped_release release;
          for (Eigen::Index i = 0; i < origins.rows(); ++i) {
            const RayHit h = cast_brute_force(segments, origins.row(i).transpose(), angles[i], max_range);
            ranges[i] = h.range;
            index[i] = h.segment;
          }
        }
        return py::make_tuple(ranges, index);
      },
      py::arg("segments").noconvert(), py::arg("origins").noconvert(), py::arg("angles").noconvert(),
      py::arg("max_range"), "Reference caster testing every segment; same result as RayCaster.cast.");
}

}  // namespace lidarmap_py
