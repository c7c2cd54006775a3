#include "common.hpp"

namespace lidarmap_py {
void define_firmware(py::module_& /*m*/) {}
}  // namespace lidarmap_py
