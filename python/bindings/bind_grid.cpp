#include "common.hpp"

namespace lidarmap_py {
void define_grid(py::module_& /*m*/) {}
}  // namespace lidarmap_py
