#include "lidarmap/icp.hpp"

#include <memory>

#include "common.hpp"

namespace lidarmap_py {
using namespace lidarmap;

namespace {
IcpOptions make_options(double max_distance, int max_iterations, double tolerance, double step_tolerance,
                        const std::string& method,
                        const std::string& kernel, double kernel_scale, double trim_fraction, int coarse_stride) {
  IcpOptions o;
  o.max_distance = max_distance;
  o.max_iterations = max_iterations;
  o.tolerance = tolerance;
  o.step_tolerance = step_tolerance;
  o.method = parse_icp_method(method);
  o.kernel = parse_robust_kernel(kernel);
  o.kernel_scale = kernel_scale;
  o.trim_fraction = trim_fraction;
  o.coarse_stride = coarse_stride;
  return o;
}

py::dict to_dict(const IcpResult& r) {
  py::dict d;
  d["matrix"] = r.transformation;
  d["converged"] = r.converged;
  d["iterations"] = r.iterations;
  d["fitness"] = r.fitness;
  d["rmse"] = r.rmse;
  d["correspondences"] = r.correspondences;
  d["covariance"] = r.covariance;
  return d;
}
}  // namespace

void define_icp(py::module_& m) {
  py::class_<IcpMatcher, std::shared_ptr<IcpMatcher>>(m, "IcpMatcher",
                                                        "kd-tree (and normals) over one target scan.")
      .def(py::init([](PointsIn target, int normal_neighbors) {
             require_finite(target, "target");
             py::gil_scoped_release release;
             return std::make_shared<IcpMatcher>(target, normal_neighbors);
           }),
           py::arg("target").noconvert(), py::arg("normal_neighbors") = 10)
      .def(
          "align",
          [](const IcpMatcher& self, PointsIn source, const Mat3& init, double max_distance, int max_iterations,
             double tolerance, double step_tolerance, const std::string& method, const std::string& kernel, double kernel_scale,
             double trim_fraction, int coarse_stride) {
            require_finite(source, "source");
            const IcpOptions o =
                make_options(max_distance, max_iterations, tolerance, step_tolerance, method, kernel, kernel_scale,
                             trim_fraction, coarse_stride);
            IcpResult r;
            {
              py::gil_scoped_release release;
              r = self.align(source, init, o);
            }
            return to_dict(r);
          },
          py::arg("source").noconvert(), py::arg("init"), py::arg("max_distance"), py::arg("max_iterations"),
          py::arg("tolerance"), py::arg("step_tolerance"), py::arg("method"), py::arg("kernel"), py::arg("kernel_scale"),
          py::arg("trim_fraction"), py::arg("coarse_stride") = 8)
      .def_property_readonly("target", [](const IcpMatcher& self) { return Points2(self.target()); })
      .def_property_readonly("normals", [](const IcpMatcher& self) {
        Points2 n;
        {
          py::gil_scoped_release release;
          n = self.normals();
        }
        return n;
      });
}

}  // namespace lidarmap_py
