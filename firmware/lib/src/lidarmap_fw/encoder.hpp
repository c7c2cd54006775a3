#pragma once
// LM393 slot-sensor wheel encoders (thesis 2.3.3): RPM = pulse frequency / pulses per turn * 60
// (eq. 10), omega_wheel = RPM * 2 pi / 60 (eq. 11), v_wheel = omega_wheel * r (eq. 12).
// The sensor has one channel, so the sign of the ticks is the commanded direction.
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

double rpm_from_pulse_frequency(double pulses_per_second, double pulses_per_revolution);  // eq. 10
double wheel_angular_speed(double rpm);                                                  // eq. 11, rad/s
double wheel_linear_speed(double omega_rad_s, double wheel_radius_m);                    // eq. 12, m/s

struct EncoderParams {
  uint16_t pulses_per_revolution;  // slots of the disc (the common LM393 disc: 20)
  uint32_t min_interval_us;        // pulses closer than this after the last accepted one are glitches
  uint32_t stale_us;               // no pulse for this long: the wheel stands still
};
EncoderParams default_encoder_params();

// Counts pulses from an interrupt and estimates the RPM from the accepted pulses' times: the
// frequency over a report period is (pulses in it) / (time from the last pulse before it to
// the last pulse in it), which is exact for a steady wheel whatever the report period.
class WheelEncoder {
 public:
  explicit WheelEncoder(const EncoderParams& params = default_encoder_params());
  // -1, 0 or +1: the side's commanded direction; each accepted pulse adds it to ticks().
  void set_direction(int8_t direction) { direction_ = direction < 0 ? -1 : (direction > 0 ? 1 : 0); }
  // Returns false when the pulse is rejected as a glitch.
  bool on_pulse(uint32_t now_us);
  // Signed RPM since the previous call (eq. 10); 0 once the wheel has been still stale_us.
  double update_rpm(uint32_t now_us);
  int32_t ticks() const { return ticks_; }
  uint32_t pulses() const { return pulses_; }
  uint32_t glitches() const { return glitches_; }
  double rpm() const { return rpm_; }

 private:
  EncoderParams params_;
  int8_t direction_;
  int8_t last_sign_;       // the direction of the last accepted pulse (a stopped side keeps turning a bit)
  int32_t ticks_;
  uint32_t pulses_;
  uint32_t glitches_;
  uint32_t last_pulse_us_;
  bool have_pulse_;
  uint32_t window_pulses_;
  uint32_t window_ref_us_;  // last accepted pulse before the window
  bool have_ref_;
  uint32_t window_first_us_;
  double rpm_;
};

}  // namespace lidarmap_fw
