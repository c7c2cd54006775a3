#pragma once
// Angle constants and wrapping shared by the firmware modules.
namespace lidarmap_fw {

const double kPi = 3.14159265358979323846;
const double kTwoPi = 2.0 * kPi;
const double kDegreesPerRadian = 180.0 / kPi;

// deg wrapped into [0, 360).
double wrap_degrees_360(double deg);

}  // namespace lidarmap_fw
