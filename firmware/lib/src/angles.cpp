#include "lidarmap_fw/angles.hpp"

#include <math.h>

namespace lidarmap_fw {

double wrap_degrees_360(double deg) {
  double w = fmod(deg, 360.0);
  if (w < 0.0) w += 360.0;
  return w >= 360.0 ? 0.0 : w;  // -1e-17 + 360 rounds to 360
}

}  // namespace lidarmap_fw
