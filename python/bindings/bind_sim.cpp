#include "common.hpp"

namespace lidarmap_py {
void define_sim(py::module_& /*m*/) {}
}  // namespace lidarmap_py
