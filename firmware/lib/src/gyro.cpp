#include "lidarmap_fw/gyro.hpp"

namespace lidarmap_fw {

void GyroIntegrator::update(int16_t raw, uint32_t now_us) {
  rate_dps_ = gyro_raw_to_dps(raw) - bias_dps_;
  if (started_) {
    const uint32_t dt_us = now_us - last_us_;
    yaw_deg_ = wrap_degrees_360(yaw_deg_ + rate_dps_ * (dt_us * 1e-6));
  }
  last_us_ = now_us;
  started_ = true;
}

}  // namespace lidarmap_fw
