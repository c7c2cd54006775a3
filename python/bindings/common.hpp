#pragma once
// Shared helpers of the bindings: argument checks that name the argument.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "lidarmap/types.hpp"

namespace lidarmap_py {
namespace py = pybind11;

// Points arrive as C-contiguous float64 (N, 2): the Python wrappers convert anything
// else explicitly, so the bindings map them without a copy (py::arg().noconvert()).
using PointsIn = Eigen::Ref<const lidarmap::Points2>;
using VectorIn = Eigen::Ref<const Eigen::VectorXd>;

void define_geometry(py::module_& m);
void define_icp(py::module_& m);
void define_ekf(py::module_& m);
void define_grid(py::module_& m);
void define_sim(py::module_& m);
void define_firmware(py::module_& m);
void define_posegraph(py::module_& m);

}  // namespace lidarmap_py
