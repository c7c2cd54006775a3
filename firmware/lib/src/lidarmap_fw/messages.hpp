#pragma once
// The one description of the framed protocol's messages (PROTOCOL.md, part B, "Messages"):
// each message's type code and payload layout, and each field's wire type, unit and the
// values it may take. Everything else is generated from these lists: the message structs,
// the MessageType, AckResult and status-flag constants and every encode_*/decode_* function
// (protocol.hpp, protocol.cpp); on the host, the decoding into Python dicts, the encoder and
// the table lidarmap.link.wire builds its checks from and its typed views are tested against
// (python/bindings/bind_firmware.cpp exports it as PROTOCOL_MESSAGES). Plain C++11
// preprocessor lists ("X-macros"): nothing here costs the UNO a byte until it is used.
#include <float.h>
#include <stddef.h>
#include <stdint.h>

#include "lidarmap_fw/angles.hpp"

namespace lidarmap_fw {
// The wire types' ranges (avr-libc's <stdint.h> gives C++ no UINT8_MAX and the like).
const uint8_t kU8Max = 0xFF;
const uint16_t kU16Max = 0xFFFF;
const uint32_t kU32Max = 0xFFFFFFFFul;
const uint64_t kU64Max = 0xFFFFFFFFFFFFFFFFull;
const int32_t kI32Min = -2147483647L - 1;
const int32_t kI32Max = 2147483647L;
const float kF32Max = FLT_MAX;
}  // namespace lidarmap_fw

// The lists expand inside namespace lidarmap_fw.

// LIDARMAP_FW_MESSAGES(M) calls, per message in type order,
//   M(NAME, Kind, code, Name, snake, layout, FIELDS)
//   NAME    the message's name in PROTOCOL.md and in Python's MESSAGE_TYPES
//   Kind    the type constant kMsg##Kind
//   code    the type byte of the frame header
//   Name    the payload struct Name##Msg (Python's view class has the same name)
//   snake   encode_##snake and decode_##snake
//   layout  fixed:   the payload is exactly FIELDS
//           command: FIELDS (the authenticated body), then, when a key is set, a kTagSize tag
//           batch:   FIELDS, the first of them the count n, then n records of
//                    LIDARMAP_FW_SAMPLE_FIELDS
//   FIELDS  the list of the payload's fields, in wire order
#define LIDARMAP_FW_MESSAGES(M)                                                                              \
  M(LIDAR_SAMPLES, LidarSamples, 0x01, LidarSamples, lidar_samples, batch, LIDARMAP_FW_LIDAR_SAMPLES_FIELDS) \
  M(GYRO, Gyro, 0x02, Gyro, gyro, fixed, LIDARMAP_FW_GYRO_FIELDS)                                            \
  M(ENCODERS, Encoders, 0x03, Encoders, encoders, fixed, LIDARMAP_FW_ENCODERS_FIELDS)                        \
  M(STATUS, Status, 0x04, Status, status, fixed, LIDARMAP_FW_STATUS_FIELDS)                                  \
  M(COMMAND_DISCRETE, CommandDiscrete, 0x10, DiscreteCommand, discrete_command, command,                     \
    LIDARMAP_FW_DISCRETE_COMMAND_FIELDS)                                                                     \
  M(COMMAND_VELOCITY, CommandVelocity, 0x11, VelocityCommand, velocity_command, command,                     \
    LIDARMAP_FW_VELOCITY_COMMAND_FIELDS)                                                                     \
  M(COMMAND_ACK, CommandAck, 0x12, CommandAck, command_ack, fixed, LIDARMAP_FW_COMMAND_ACK_FIELDS)           \
  M(HEARTBEAT, Heartbeat, 0x20, Heartbeat, heartbeat, command, LIDARMAP_FW_NO_FIELDS)                        \
  M(PING, Ping, 0x21, Ping, ping, fixed, LIDARMAP_FW_PING_FIELDS)                                            \
  M(PONG, Pong, 0x22, Pong, pong, fixed, LIDARMAP_FW_PONG_FIELDS)

// A field list calls, per field in wire order,
//   F(wire, name, view, scale, unit, lo, hi)
//   wire    u8, u16, u32, u64, i32 or f32 (little-endian; f32 is IEEE-754 binary32)
//   name    the struct member
//   view    the field's name in SI units on the host (Python's view class)
//   scale   wire counts per unit of the view: the view is the wire value / scale (1: the same)
//   unit    the view's unit, or the list its values are named by (AckResult, MessageType, ...)
//   lo, hi  the wire values allowed, both included: encoders refuse and decoders reject others
//           (for f32, -kF32Max .. kF32Max: any finite number)
#define LIDARMAP_FW_NO_FIELDS(F)

#define LIDARMAP_FW_LIDAR_SAMPLES_FIELDS(F)                  \
  F(u16, count, count, 1, "samples", 0, kMaxSamplesPerBatch) \
  F(u16, sample_interval_us, sample_interval_us, 1, "us", 0, kU16Max)

// One LiDAR sample as it travels: angle in 1/65536 turn, distance in 1/4 mm (as the X4).
#define LIDARMAP_FW_SAMPLE_FIELDS(F)                                                        \
  F(u16, angle, angles, 65536.0 / kTwoPi, "rad", 0, kU16Max)                                \
  F(u16, distance, ranges, 4000, "m", 0, kU16Max)  /* 0 = no return */                      \
  F(u8, quality, quality, 1, "quality", 0, kU8Max) /* 0 = invalid; the X4 sends 0 or 255 */ \
  F(u8, flags, revolution_start, 1, "SampleFlag", 0, kU8Max)

#define LIDARMAP_FW_GYRO_FIELDS(F)                                              \
  F(f32, rate, rate, 1, "rad/s", -kF32Max, kF32Max) /* about z, bias removed */ \
  F(f32, yaw, yaw, 1, "rad", -kF32Max, kF32Max)     /* integrated, in [0, 2 pi) */

#define LIDARMAP_FW_ENCODERS_FIELDS(F)                                                                             \
  F(i32, left_ticks, left_ticks, 1, "ticks", kI32Min, kI32Max) /* cumulative, signed by the commanded direction */ \
  F(i32, right_ticks, right_ticks, 1, "ticks", kI32Min, kI32Max)                                                   \
  F(f32, left_rpm, left_rpm, 1, "RPM", -kF32Max, kF32Max) /* eq. 10, signed */                                     \
  F(f32, right_rpm, right_rpm, 1, "RPM", -kF32Max, kF32Max)

#define LIDARMAP_FW_STATUS_FIELDS(F)                                                           \
  F(u8, command, command, 1, "DiscreteCommand", 0, kU8Max) /* active: 0..4, 0xFF for (v, w) */ \
  F(u8, flags, flags, 1, "StatusFlag", 0, kU8Max)                                              \
  F(u16, scan_rate_centihz, scan_rate, 100, "Hz", 0, kU16Max) /* LiDAR, 0 = unknown */         \
  F(u32, rx_frames, rx_frames, 1, "frames", 0, kU32Max)                                        \
  F(u32, rx_crc_errors, rx_crc_errors, 1, "frames", 0, kU32Max)                                \
  F(u32, rx_dropped_bytes, rx_dropped_bytes, 1, "bytes", 0, kU32Max)                           \
  F(u32, auth_failures, auth_failures, 1, "commands", 0, kU32Max)

#define LIDARMAP_FW_DISCRETE_COMMAND_FIELDS(F) F(u8, command, command, 1, "DiscreteCommand", 0, kMaxDiscreteCommand)

#define LIDARMAP_FW_VELOCITY_COMMAND_FIELDS(F)                               \
  F(f32, v, v, 1, "m/s", -kF32Max, kF32Max)           /* forward positive */ \
  F(f32, omega, omega, 1, "rad/s", -kF32Max, kF32Max) /* counter-clockwise positive */

#define LIDARMAP_FW_COMMAND_ACK_FIELDS(F)                    \
  F(u32, acked_seq, acked_seq, 1, "seq", 0, kU32Max)         \
  F(u8, acked_type, acked_type, 1, "MessageType", 0, kU8Max) \
  F(u8, result, result, 1, "AckResult", 0, kAckResultCount - 1)

#define LIDARMAP_FW_PING_FIELDS(F) F(u64, host_send_us, host_send_us, 1, "us", 0, kU64Max)

#define LIDARMAP_FW_PONG_FIELDS(F)                                                           \
  F(u64, host_send_us, host_send_us, 1, "us", 0, kU64Max)         /* echoed from the ping */ \
  F(u64, robot_receive_us, robot_receive_us, 1, "us", 0, kU64Max) /* robot clock at its arrival */

// The named values some fields take, V(NAME, Name, value) each, in wire order.
// AckResult: COMMAND_ACK.result, as the constants kAck##Name.
#define LIDARMAP_FW_ACK_RESULTS(V) \
  V(accepted, Accepted, 0)         \
  V(missing_tag, MissingTag, 1)    \
  V(bad_tag, BadTag, 2)            \
  V(replay, Replay, 3)             \
  V(invalid, Invalid, 4)           \
  V(not_driver, NotDriver, 5) /* the sender is an observer: another client drives */

// DiscreteCommand: the thesis's commands (COMMAND_DISCRETE.command), kCommand##Name.
#define LIDARMAP_FW_DISCRETE_COMMANDS(V) \
  V(stop, Stop, 0)                       \
  V(forward, Forward, 1)                 \
  V(backward, Backward, 2)               \
  V(left, Left, 3)                       \
  V(right, Right, 4)

// StatusFlag: the bits of STATUS.flags, kStatus##Name.
#define LIDARMAP_FW_STATUS_FLAGS(V)                                                \
  V(WATCHDOG_TRIPPED, WatchdogTripped, 0x01) /* the watchdog stopped the motors */ \
  V(KEY_REQUIRED, KeyRequired, 0x02)                                               \
  V(LIDAR_OK, LidarOk, 0x04)                                                       \
  V(GYRO_OK, GyroOk, 0x08)                                                         \
  V(GYRO_CALIBRATING, GyroCalibrating, 0x10)                                       \
  V(OBSERVER, Observer, 0x20) /* to this client: another client drives the robot */

// SampleFlag: the bits of a LiDAR sample's flags, kSample##Name.
#define LIDARMAP_FW_SAMPLE_FLAGS(V) V(REVOLUTION_START, RevolutionStart, 0x01) /* the X4 zero packet */
