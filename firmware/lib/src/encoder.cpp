#include "lidarmap_fw/encoder.hpp"

#include "lidarmap_fw/angles.hpp"

namespace lidarmap_fw {

double rpm_from_pulse_frequency(double pulses_per_second, double pulses_per_revolution) {
  return pulses_per_second / pulses_per_revolution * 60.0;
}

double wheel_angular_speed(double rpm) { return rpm * kTwoPi / 60.0; }

double wheel_linear_speed(double omega_rad_s, double wheel_radius_m) { return omega_rad_s * wheel_radius_m; }

EncoderParams default_encoder_params() {
  EncoderParams p;
  p.pulses_per_revolution = 20;
  p.min_interval_us = 2000;  // 20 slots at 1500 RPM; the thesis's wheels turn at 120 RPM
  p.stale_us = 500000;
  return p;
}

WheelEncoder::WheelEncoder(const EncoderParams& params)
    : params_(params),
      direction_(0),
      last_sign_(1),
      ticks_(0),
      pulses_(0),
      glitches_(0),
      last_pulse_us_(0),
      have_pulse_(false),
      window_pulses_(0),
      window_ref_us_(0),
      have_ref_(false),
      window_first_us_(0),
      rpm_(0.0) {}

bool WheelEncoder::on_pulse(uint32_t now_us) {
  if (have_pulse_ && now_us - last_pulse_us_ < params_.min_interval_us) {
    ++glitches_;
    return false;
  }
  if (direction_ != 0) last_sign_ = direction_;
  ticks_ += last_sign_;
  ++pulses_;
  if (window_pulses_ == 0) window_first_us_ = now_us;
  ++window_pulses_;
  last_pulse_us_ = now_us;
  have_pulse_ = true;
  return true;
}

double WheelEncoder::update_rpm(uint32_t now_us) {
  if (window_pulses_ > 0) {
    // intervals in the window and their total time
    uint32_t intervals = window_pulses_;
    uint32_t span_us = last_pulse_us_ - window_ref_us_;
    if (!have_ref_) {
      intervals = window_pulses_ - 1;
      span_us = last_pulse_us_ - window_first_us_;
    }
    if (intervals > 0 && span_us > 0) {
      rpm_ = last_sign_ * rpm_from_pulse_frequency(intervals * 1e6 / span_us, params_.pulses_per_revolution);
    }
    window_ref_us_ = last_pulse_us_;
    have_ref_ = true;
    window_pulses_ = 0;
  } else if (!have_pulse_ || now_us - last_pulse_us_ >= params_.stale_us) {
    rpm_ = 0.0;
    have_ref_ = false;  // the next pulse after a stop does not measure an interval
  }
  return rpm_;
}

}  // namespace lidarmap_fw
