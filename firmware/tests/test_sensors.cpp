// Gyro decoding, calibration and integration; encoder RPM against eqs. 10-12.
#include <gtest/gtest.h>

#include <cmath>

#include "lidarmap_fw/encoder.hpp"
#include "lidarmap_fw/gyro.hpp"

using namespace lidarmap_fw;

TEST(Gyro, RegisterBytesToRate) {
  EXPECT_EQ(gyro_z_raw(0x00, 0x83), 131);
  EXPECT_EQ(gyro_z_raw(0xFF, 0xFF), -1);
  EXPECT_EQ(gyro_z_raw(0x80, 0x00), -32768);
  EXPECT_EQ(gyro_z_raw(0x7F, 0xFF), 32767);
  EXPECT_DOUBLE_EQ(gyro_raw_to_dps(655), 10.0);  // 65.5 LSB per deg/s
  EXPECT_NEAR(gyro_raw_to_dps(32767), 500.26, 0.01);
}

TEST(Gyro, CalibrationIsTheMeanOf5000Samples) {
  GyroCalibrator c;
  long sum = 0;
  for (int i = 0; i < 5000; ++i) {
    const int16_t raw = static_cast<int16_t>(-20 + (i % 7));  // mean -17
    sum += raw;
    EXPECT_FALSE(c.done());
    c.add(raw);
  }
  EXPECT_TRUE(c.done());
  c.add(30000);  // ignored once done
  EXPECT_EQ(c.count(), 5000);
  EXPECT_NEAR(c.bias_dps(), (sum / 5000.0) / 65.5, 1e-12);
  EXPECT_EQ(GyroCalibrator(10).bias_dps(), 0.0);
}

TEST(Gyro, IntegrationRemovesBiasAndWraps) {
  GyroIntegrator g;
  g.set_bias(gyro_raw_to_dps(-10));
  // 65.5 * 90 + bias raw = 90 deg/s measured, for 1 s in 1 ms steps
  const int16_t raw = static_cast<int16_t>(5895 - 10);
  uint32_t t = 4294000000u;  // crosses the 32-bit wrap of micros()
  g.update(raw, t);
  EXPECT_EQ(g.yaw_deg(), 0.0);  // the first sample only starts the clock
  for (int i = 0; i < 1000; ++i) {
    t += 1000;
    g.update(raw, t);
  }
  EXPECT_NEAR(g.rate_dps(), 90.0, 1e-9);
  EXPECT_NEAR(g.yaw_deg(), 90.0, 1e-6);
  for (int i = 0; i < 3000; ++i) {  // 3 more seconds: 360 -> wraps to 0
    t += 1000;
    g.update(raw, t);
  }
  EXPECT_NEAR(std::fmod(g.yaw_deg() + 180.0, 360.0) - 180.0, 0.0, 1e-6);
  EXPECT_GE(g.yaw_deg(), 0.0);
  EXPECT_LT(g.yaw_deg(), 360.0);
  // turning the other way goes below 0 and wraps up
  g.reset_yaw(10.0);
  const int16_t back = static_cast<int16_t>(-1310 - 10);  // -20 deg/s
  for (int i = 0; i < 1000; ++i) {
    t += 1000;
    g.update(back, t);
  }
  EXPECT_NEAR(g.yaw_deg(), 350.0, 1e-6);
  EXPECT_EQ(wrap_degrees_360(-1e-18), 0.0);
  EXPECT_EQ(wrap_degrees_360(720.0), 0.0);
}

TEST(Encoder, Equations10To12) {
  // 40 pulses/s on a 20-slot disc = 2 turns/s = 120 RPM (eq. 10)
  EXPECT_DOUBLE_EQ(rpm_from_pulse_frequency(40.0, 20.0), 120.0);
  EXPECT_NEAR(wheel_angular_speed(120.0), 4.0 * 3.14159265358979, 1e-12);          // eq. 11
  EXPECT_NEAR(wheel_linear_speed(wheel_angular_speed(120.0), 0.035), 0.43982, 1e-5);  // eq. 12
}

TEST(Encoder, RpmOfASteadyWheel) {
  WheelEncoder e;  // 20 pulses per turn
  e.set_direction(1);
  uint32_t t = 0;
  // 120 RPM: one pulse every 25 ms
  for (int i = 0; i < 40; ++i) {
    t += 25000;
    e.on_pulse(t);
  }
  EXPECT_NEAR(e.update_rpm(t + 10000), 120.0, 1e-9);  // first window: 39 intervals over 975 ms
  for (int i = 0; i < 7; ++i) {  // a report period that is not a multiple of the pulse period
    t += 25000;
    e.on_pulse(t);
  }
  EXPECT_NEAR(e.update_rpm(t + 3000), 120.0, 1e-9);
  EXPECT_EQ(e.ticks(), 47);
  // still: no pulse for 500 ms -> 0
  EXPECT_NEAR(e.update_rpm(t + 400000), 120.0, 1e-9);
  EXPECT_EQ(e.update_rpm(t + 500000), 0.0);
}

TEST(Encoder, GlitchesAreRejected) {
  EncoderParams p = default_encoder_params();
  p.min_interval_us = 2000;
  WheelEncoder e(p);
  e.set_direction(-1);
  uint32_t t = 1000000;
  for (int i = 0; i < 21; ++i) {
    EXPECT_TRUE(e.on_pulse(t));
    EXPECT_FALSE(e.on_pulse(t + 300));   // contact bounce
    EXPECT_FALSE(e.on_pulse(t + 1999));
    t += 50000;  // 60 RPM
  }
  EXPECT_EQ(e.glitches(), 42u);
  EXPECT_EQ(e.ticks(), -21);  // signed by the commanded direction
  EXPECT_NEAR(e.update_rpm(t), -60.0, 1e-9);
}

TEST(Encoder, CoastingPulsesKeepTheLastDirection) {
  WheelEncoder e;
  e.set_direction(-1);
  e.on_pulse(10000);
  e.set_direction(0);  // motor stopped, wheel still turning
  e.on_pulse(40000);
  EXPECT_EQ(e.ticks(), -2);
}
