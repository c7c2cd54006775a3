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

#include "lidarmap_fw/messages.hpp"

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

// The message types, kMsg##Kind (messages.hpp).
enum MessageType {
#define LIDARMAP_FW_TYPE(NAME, Kind, code, ...) kMsg##Kind = code,
  LIDARMAP_FW_MESSAGES(LIDARMAP_FW_TYPE)
#undef LIDARMAP_FW_TYPE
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
// Every payload has the layout messages.hpp lists (PROTOCOL.md gives it byte by byte), and
// everything below is generated from that list. Per message: a struct Name##Msg of its
// fields (and `tag` for commands); encode_##snake writes the payload into `out` and returns
// its length (0 if it does not fit or a field is out of its range); decode_##snake returns
// false on a payload of the wrong length or with a value out of its range.

// The C type of each wire type, and its size.
namespace wire_type {
typedef uint8_t u8;
typedef uint16_t u16;
typedef uint32_t u32;
typedef uint64_t u64;
typedef int32_t i32;
typedef float f32;
}  // namespace wire_type
namespace wire_size {
const size_t u8 = 1, u16 = 2, u32 = 4, u64 = 8, i32 = 4, f32 = 4;
}  // namespace wire_size

#define LIDARMAP_FW_MEMBER(wire, name, ...) wire_type::wire name;
#define LIDARMAP_FW_ADD_SIZE(wire, ...) +wire_size::wire
#define LIDARMAP_FW_MSG_TAG_fixed
#define LIDARMAP_FW_MSG_TAG_batch
#define LIDARMAP_FW_MSG_TAG_command const uint8_t* tag;  // null (no key), or kTagSize bytes of HMAC-SHA256 (auth.hpp)
#define LIDARMAP_FW_MSG_STRUCT(NAME, Kind, code, Name, snake, layout, FIELDS) \
  struct Name##Msg {                                                            \
    FIELDS(LIDARMAP_FW_MEMBER)                                                  \
    LIDARMAP_FW_MSG_TAG_##layout                                                \
  };                                                                            \
  const size_t k##Name##FieldsSize = 0 FIELDS(LIDARMAP_FW_ADD_SIZE);
LIDARMAP_FW_MESSAGES(LIDARMAP_FW_MSG_STRUCT)
#undef LIDARMAP_FW_MSG_STRUCT

// One LiDAR sample as it travels (LIDARMAP_FW_SAMPLE_FIELDS).
struct WireSample {
  LIDARMAP_FW_SAMPLE_FIELDS(LIDARMAP_FW_MEMBER)
};
const size_t kLidarBatchHeaderSize = kLidarSamplesFieldsSize;  // u16 count, u16 sample interval us
const size_t kWireSampleSize = 0 LIDARMAP_FW_SAMPLE_FIELDS(LIDARMAP_FW_ADD_SIZE);
const size_t kMaxSamplesPerBatch = (kMaxPayload - kLidarBatchHeaderSize) / kWireSampleSize;
#undef LIDARMAP_FW_MSG_TAG_command
#undef LIDARMAP_FW_MSG_TAG_batch
#undef LIDARMAP_FW_MSG_TAG_fixed
#undef LIDARMAP_FW_ADD_SIZE
#undef LIDARMAP_FW_MEMBER

#define LIDARMAP_FW_CONSTANT(NAME, Name, value) kAck##Name = value,
enum AckResult { LIDARMAP_FW_ACK_RESULTS(LIDARMAP_FW_CONSTANT) };
#undef LIDARMAP_FW_CONSTANT
#define LIDARMAP_FW_CONSTANT(prefix, NAME, Name, value) const uint8_t k##prefix##Name = value;
#define LIDARMAP_FW_COMMAND_CONSTANT(NAME, Name, value) LIDARMAP_FW_CONSTANT(Command, NAME, Name, value)
#define LIDARMAP_FW_STATUS_CONSTANT(NAME, Name, value) LIDARMAP_FW_CONSTANT(Status, NAME, Name, value)
#define LIDARMAP_FW_SAMPLE_CONSTANT(NAME, Name, value) LIDARMAP_FW_CONSTANT(Sample, NAME, Name, value)
LIDARMAP_FW_DISCRETE_COMMANDS(LIDARMAP_FW_COMMAND_CONSTANT)
LIDARMAP_FW_STATUS_FLAGS(LIDARMAP_FW_STATUS_CONSTANT)
LIDARMAP_FW_SAMPLE_FLAGS(LIDARMAP_FW_SAMPLE_CONSTANT)
#undef LIDARMAP_FW_COMMAND_CONSTANT
#undef LIDARMAP_FW_STATUS_CONSTANT
#undef LIDARMAP_FW_SAMPLE_CONSTANT
#undef LIDARMAP_FW_CONSTANT
// The lists are numbered 0, 1, ... in order (static_asserts in protocol.cpp).
#define LIDARMAP_FW_COUNT(...) +1
const uint8_t kAckResultCount = 0 LIDARMAP_FW_ACK_RESULTS(LIDARMAP_FW_COUNT);
const uint8_t kMaxDiscreteCommand = 0 LIDARMAP_FW_DISCRETE_COMMANDS(LIDARMAP_FW_COUNT) - 1;
#undef LIDARMAP_FW_COUNT

// encode_##snake and decode_##snake; a batch's encoder takes its m.count samples as well.
#define LIDARMAP_FW_ENCODE_EXTRA_fixed
#define LIDARMAP_FW_ENCODE_EXTRA_command
#define LIDARMAP_FW_ENCODE_EXTRA_batch , const WireSample* samples
#define LIDARMAP_FW_MSG_CODEC(NAME, Kind, code, Name, snake, layout, FIELDS)                                \
  size_t encode_##snake(uint8_t* out, size_t cap, const Name##Msg& m LIDARMAP_FW_ENCODE_EXTRA_##layout); \
  bool decode_##snake(const uint8_t* p, size_t len, Name##Msg* m);
LIDARMAP_FW_MESSAGES(LIDARMAP_FW_MSG_CODEC)
#undef LIDARMAP_FW_MSG_CODEC
#undef LIDARMAP_FW_ENCODE_EXTRA_batch
#undef LIDARMAP_FW_ENCODE_EXTRA_command
#undef LIDARMAP_FW_ENCODE_EXTRA_fixed

// Whether a type is a command (layout command: a body, then a tag when a key is set), and
// the authenticated body of its payload: its bytes before the tag (0 for other types).
bool is_command(uint8_t type);
size_t command_body_size(uint8_t type);

// LiDAR samples: angle in 1/65536 turn, distance in 1/4 mm (as the X4).
uint16_t angle_to_wire(double radians);          // wrapped into [0, 2 pi)
double angle_from_wire(uint16_t angle);          // radians in [0, 2 pi)
uint16_t distance_to_wire(double metres);        // rounded to 1/4 mm, saturates at 65535
double distance_from_wire(uint16_t distance);    // metres

// Sample i of a payload decode_lidar_samples accepted.
WireSample lidar_sample(const uint8_t* payload, size_t i);

// The same codec with the fields as arguments.
inline size_t encode_lidar_samples(uint8_t* out, size_t cap, const WireSample* samples, size_t count,
                                   uint16_t sample_interval_us) {
  if (count > kMaxSamplesPerBatch) return 0;
  const LidarSamplesMsg m = {static_cast<uint16_t>(count), sample_interval_us};
  return encode_lidar_samples(out, cap, m, samples);
}
inline bool decode_lidar_header(const uint8_t* payload, size_t len, uint16_t* count, uint16_t* sample_interval_us) {
  LidarSamplesMsg m;
  if (!decode_lidar_samples(payload, len, &m)) return false;
  *count = m.count;
  *sample_interval_us = m.sample_interval_us;
  return true;
}
inline size_t encode_discrete_command(uint8_t* out, size_t cap, uint8_t command, const uint8_t* tag) {
  const DiscreteCommandMsg m = {command, tag};
  return encode_discrete_command(out, cap, m);
}
inline size_t encode_velocity_command(uint8_t* out, size_t cap, float v, float omega, const uint8_t* tag) {
  const VelocityCommandMsg m = {v, omega, tag};
  return encode_velocity_command(out, cap, m);
}
inline size_t encode_heartbeat(uint8_t* out, size_t cap, const uint8_t* tag) {
  const HeartbeatMsg m = {tag};
  return encode_heartbeat(out, cap, m);
}

}  // namespace lidarmap_fw
