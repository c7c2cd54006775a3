#pragma once
// lidarmap's framed binary protocol (PROTOCOL.md, part B): every field little-endian.
//
//   offset  size  field
//   0       2     sync 0xEB 0x90
//   2       1     version (kProtocolVersion)
//   3       1     message type (MessageType)
//   4       2     payload length N, at most kMaxPayload
//   6       4     sequence number of the sender, +1 per frame
//   10      8     sender's clock, microseconds
//   18      N     payload
//   18+N    4     CRC-32 (IEEE, as zlib) of bytes 0 .. 17+N
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

const uint8_t kSync0 = 0xEB;
const uint8_t kSync1 = 0x90;
const uint8_t kProtocolVersion = 1;
const size_t kFrameHeaderSize = 18;
const size_t kFrameCrcSize = 4;
const size_t kFrameOverhead = kFrameHeaderSize + kFrameCrcSize;
const size_t kMaxPayload = 1024;
const size_t kMaxFrameSize = kMaxPayload + kFrameOverhead;
const size_t kTagSize = 32;  // HMAC-SHA256 tag on motion commands when a key is set

enum MessageType {
  kMsgLidarSamples = 0x01,
  kMsgGyro = 0x02,
  kMsgEncoders = 0x03,
  kMsgStatus = 0x04,
  kMsgCommandDiscrete = 0x10,
  kMsgCommandVelocity = 0x11,
  kMsgCommandAck = 0x12,
  kMsgHeartbeat = 0x20,
  kMsgPing = 0x21,
  kMsgPong = 0x22
};

struct FrameHeader {
  uint8_t version;
  uint8_t type;
  uint16_t length;
  uint32_t seq;
  uint64_t time_us;
};

// A frame whose CRC matched, viewed in the decoder's buffer (valid during on_frame only).
struct FrameView {
  FrameHeader header;
  const uint8_t* payload;
  const uint8_t* bytes;  // the whole frame, header to CRC
  size_t size;           // header.length + kFrameOverhead
};

// Writes a complete frame; returns its size, or 0 when it does not fit in `cap` or the
// payload is longer than kMaxPayload.
size_t encode_frame(uint8_t* out, size_t cap, uint8_t type, uint32_t seq, uint64_t time_us, const uint8_t* payload,
                    size_t payload_len);

class FrameSink {
 public:
  virtual void on_frame(const FrameView& frame) = 0;

 protected:
  ~FrameSink() {}
};

struct FrameDecoderStats {
  uint32_t frames;           // frames delivered
  uint32_t crc_errors;       // complete frames whose CRC did not match
  uint32_t oversized;        // length fields larger than kMaxPayload or the buffer
  uint32_t bad_version;      // CRC-valid frames of another protocol version (skipped whole)
  uint32_t dropped_bytes;    // bytes discarded: garbage, and bytes of rejected frames
};

// Incremental decoder over a caller-supplied buffer (no heap): frames longer than the
// buffer are rejected as oversized, so a UNO that only takes commands can use 64 bytes.
// After a bad CRC or an impossible header the search restarts at the byte after the
// false sync, so a frame hidden behind garbage is still found.
class FrameDecoder {
 public:
  FrameDecoder(uint8_t* buffer, size_t capacity);
  void feed(const uint8_t* data, size_t n, FrameSink& sink);
  void reset() { len_ = 0; }
  const FrameDecoderStats& stats() const { return stats_; }
  size_t pending_bytes() const { return len_; }
  size_t capacity() const { return cap_; }

 private:
  enum Prefix { kNeedMore, kBad, kComplete };
  Prefix check_prefix();
  void drain(FrameSink& sink);
  void discard_to_next_sync(size_t from);

  uint8_t* buf_;
  size_t cap_;
  size_t len_;
  FrameDecoderStats stats_;
};

// A FrameDecoder that owns a buffer of N bytes.
template <size_t N>
class FrameDecoderWithBuffer : public FrameDecoder {
 public:
  FrameDecoderWithBuffer() : FrameDecoder(storage_, N) {}

 private:
  uint8_t storage_[N];
};

// ---------------------------------------------------------------- message payloads
// Every payload has a fixed layout (PROTOCOL.md gives it byte by byte). encode_* write a
// payload into `out` and return its length (0 if it does not fit); decode_* return false
// on a payload of the wrong length or with values out of their range.

// One LiDAR sample as it travels: angle in 1/65536 turn, distance in 1/4 mm (as the X4).
struct WireSample {
  uint16_t angle;     // 0..65535 = [0, 360) degrees
  uint16_t distance;  // 1/4 mm, 0 = no return
  uint8_t quality;    // 0..255, 0 = invalid (the X4 reports no intensity: 0 or 255)
  uint8_t flags;      // bit 0: first sample of a revolution (X4 zero packet)
};
const uint8_t kSampleRevolutionStart = 0x01;
const size_t kLidarBatchHeaderSize = 4;  // u16 count, u16 sample interval us
const size_t kWireSampleSize = 6;
const size_t kMaxSamplesPerBatch = (kMaxPayload - kLidarBatchHeaderSize) / kWireSampleSize;

uint16_t angle_to_wire(double radians);          // wrapped into [0, 2 pi)
double angle_from_wire(uint16_t angle);          // radians in [0, 2 pi)
uint16_t distance_to_wire(double metres);        // rounded to 1/4 mm, saturates at 65535
double distance_from_wire(uint16_t distance);    // metres

size_t encode_lidar_samples(uint8_t* out, size_t cap, const WireSample* samples, size_t count,
                            uint16_t sample_interval_us);
// Validates a LiDAR payload; sample i is then read with lidar_sample(payload, i).
bool decode_lidar_header(const uint8_t* payload, size_t len, uint16_t* count, uint16_t* sample_interval_us);
WireSample lidar_sample(const uint8_t* payload, size_t i);

struct GyroMsg {
  float rate;  // rad/s about z, bias removed
  float yaw;   // rad, integrated, in [0, 2 pi)
};
size_t encode_gyro(uint8_t* out, size_t cap, const GyroMsg& m);
bool decode_gyro(const uint8_t* p, size_t len, GyroMsg* m);

struct EncodersMsg {
  int32_t left_ticks;   // cumulative, signed by the commanded direction
  int32_t right_ticks;
  float left_rpm;       // eq. 10, signed
  float right_rpm;
};
size_t encode_encoders(uint8_t* out, size_t cap, const EncodersMsg& m);
bool decode_encoders(const uint8_t* p, size_t len, EncodersMsg* m);

const uint8_t kStatusWatchdogTripped = 0x01;
const uint8_t kStatusKeyRequired = 0x02;
const uint8_t kStatusLidarOk = 0x04;
const uint8_t kStatusGyroOk = 0x08;
const uint8_t kStatusGyroCalibrating = 0x10;
const uint8_t kStatusObserver = 0x20;  // to this client: another client drives the robot
struct StatusMsg {
  uint8_t command;              // active discrete command 0..4, 0xFF for a (v, w) command
  uint8_t flags;                // kStatus* bits
  uint16_t scan_rate_centihz;   // LiDAR revolutions per 100 s, 0 if unknown
  uint32_t rx_frames;
  uint32_t rx_crc_errors;
  uint32_t rx_dropped_bytes;
  uint32_t auth_failures;
};
size_t encode_status(uint8_t* out, size_t cap, const StatusMsg& m);
bool decode_status(const uint8_t* p, size_t len, StatusMsg* m);

// Motion commands. `tag` is null (no key) or 32 bytes of HMAC-SHA256 (see auth.hpp).
const uint8_t kCommandStop = 0, kCommandForward = 1, kCommandBackward = 2, kCommandLeft = 3, kCommandRight = 4;
const uint8_t kMaxDiscreteCommand = 4;
struct DiscreteCommandMsg {
  uint8_t command;
  const uint8_t* tag;
};
struct VelocityCommandMsg {
  float v;      // m/s, forward positive
  float omega;  // rad/s, counter-clockwise positive
  const uint8_t* tag;
};
struct HeartbeatMsg {
  const uint8_t* tag;
};
size_t encode_discrete_command(uint8_t* out, size_t cap, uint8_t command, const uint8_t* tag);
bool decode_discrete_command(const uint8_t* p, size_t len, DiscreteCommandMsg* m);
size_t encode_velocity_command(uint8_t* out, size_t cap, float v, float omega, const uint8_t* tag);
bool decode_velocity_command(const uint8_t* p, size_t len, VelocityCommandMsg* m);
size_t encode_heartbeat(uint8_t* out, size_t cap, const uint8_t* tag);
bool decode_heartbeat(const uint8_t* p, size_t len, HeartbeatMsg* m);
// The authenticated body of a command payload: its bytes before the tag.
size_t command_body_size(uint8_t type);

enum AckResult {
  kAckAccepted = 0,
  kAckMissingTag = 1,
  kAckBadTag = 2,
  kAckReplay = 3,
  kAckInvalid = 4,
  kAckNotDriver = 5  // the sender is an observer: another client drives the robot
};
struct CommandAckMsg {
  uint32_t acked_seq;
  uint8_t acked_type;
  uint8_t result;  // AckResult
};
size_t encode_command_ack(uint8_t* out, size_t cap, const CommandAckMsg& m);
bool decode_command_ack(const uint8_t* p, size_t len, CommandAckMsg* m);

struct PingMsg {
  uint64_t host_send_us;
};
struct PongMsg {
  uint64_t host_send_us;      // echoed from the ping
  uint64_t robot_receive_us;  // robot clock when the ping arrived; the frame's clock is its send time
};
size_t encode_ping(uint8_t* out, size_t cap, const PingMsg& m);
bool decode_ping(const uint8_t* p, size_t len, PingMsg* m);
size_t encode_pong(uint8_t* out, size_t cap, const PongMsg& m);
bool decode_pong(const uint8_t* p, size_t len, PongMsg* m);

}  // namespace lidarmap_fw
