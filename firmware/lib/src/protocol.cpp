#include "lidarmap_fw/protocol.hpp"

#include <math.h>
#include <string.h>

#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/bytes.hpp"
#include "lidarmap_fw/crc32.hpp"

namespace lidarmap_fw {
// ---------------------------------------------------------------- frames
size_t encode_frame(uint8_t* out, size_t cap, uint8_t type, uint32_t seq, uint64_t time_us, const uint8_t* payload,
                    size_t payload_len) {
  if (payload_len > kMaxPayload || cap < payload_len + kFrameOverhead) return 0;
  out[0] = kSync0;
  out[1] = kSync1;
  out[2] = kProtocolVersion;
  out[3] = type;
  store_u16(out + 4, static_cast<uint16_t>(payload_len));
  store_u32(out + 6, seq);
  store_u64(out + 10, time_us);
  if (payload_len > 0) memmove(out + kFrameHeaderSize, payload, payload_len);
  const size_t body = kFrameHeaderSize + payload_len;
  store_u32(out + body, crc32(out, body));
  return body + kFrameCrcSize;
}

FrameDecoder::FrameDecoder(uint8_t* buffer, size_t capacity) : buf_(buffer), cap_(capacity), len_(0) {
  memset(&stats_, 0, sizeof stats_);
}

FrameDecoder::Prefix FrameDecoder::check_prefix() {
  if (buf_[0] != kSync0) return kBad;
  if (len_ < 2) return kNeedMore;
  if (buf_[1] != kSync1) return kBad;
  if (len_ < 6) return kNeedMore;
  const size_t length = load_u16(buf_ + 4);
  if (length > kMaxPayload || length + kFrameOverhead > cap_) {
    ++stats_.oversized;
    return kBad;
  }
  return len_ < length + kFrameOverhead ? kNeedMore : kComplete;
}

void FrameDecoder::discard_to_next_sync(size_t from) {
  size_t next = from;
  while (next < len_ && buf_[next] != kSync0) ++next;
  stats_.dropped_bytes += static_cast<uint32_t>(next);
  len_ -= next;
  memmove(buf_, buf_ + next, len_);
}

void FrameDecoder::drain(FrameSink& sink) {
  while (len_ > 0) {
    const Prefix p = check_prefix();
    if (p == kNeedMore) return;
    if (p == kBad) {
      discard_to_next_sync(1);
      continue;
    }
    const size_t length = load_u16(buf_ + 4);
    const size_t body = kFrameHeaderSize + length;
    if (crc32(buf_, body) != load_u32(buf_ + body)) {
      ++stats_.crc_errors;
      discard_to_next_sync(1);
      continue;
    }
    const size_t size = body + kFrameCrcSize;
    if (buf_[2] != kProtocolVersion) {
      ++stats_.bad_version;
      stats_.dropped_bytes += static_cast<uint32_t>(size);
    } else {
      FrameView f;
      f.header.version = buf_[2];
      f.header.type = buf_[3];
      f.header.length = static_cast<uint16_t>(length);
      f.header.seq = load_u32(buf_ + 6);
      f.header.time_us = load_u64(buf_ + 10);
      f.payload = buf_ + kFrameHeaderSize;
      f.bytes = buf_;
      f.size = size;
      ++stats_.frames;
      sink.on_frame(f);
    }
    len_ -= size;
    memmove(buf_, buf_ + size, len_);
  }
}

void FrameDecoder::feed(const uint8_t* data, size_t n, FrameSink& sink) {
  if (cap_ < kFrameOverhead) return;
  for (size_t i = 0; i < n; ++i) {
    buf_[len_++] = data[i];
    drain(sink);
  }
}

// ---------------------------------------------------------------- LiDAR samples
uint16_t angle_to_wire(double radians) {
  double turns = fmod(radians / kTwoPi, 1.0);
  if (turns < 0.0) turns += 1.0;
  const double raw = floor(turns * 65536.0 + 0.5);
  return raw >= 65536.0 ? 0 : static_cast<uint16_t>(raw);
}

double angle_from_wire(uint16_t angle) { return angle * (kTwoPi / 65536.0); }

uint16_t distance_to_wire(double metres) {
  if (!(metres > 0.0)) return 0;
  const double q = floor(metres * 4000.0 + 0.5);
  return q >= 65535.0 ? 65535 : static_cast<uint16_t>(q);
}

double distance_from_wire(uint16_t distance) { return distance / 4000.0; }

// ---------------------------------------------------------------- messages
// Generated from messages.hpp: per message (and per LiDAR sample) put() writes its fields,
// get() reads them and valid() checks each against its range; then one encoder and one
// decoder per layout.
namespace {
template <typename T>
bool in_range(T v, T lo, T hi) {  // false for NaN
  return lo <= v && v <= hi;
}

#define LIDARMAP_FW_PUT(wire, name, ...) w.wire(m.name);
#define LIDARMAP_FW_GET(wire, name, ...) m.name = r.wire();
#define LIDARMAP_FW_VALID(wire, name, view, scale, unit, lo, hi) \
  &&in_range<wire_type::wire>(m.name, static_cast<wire_type::wire>(lo), static_cast<wire_type::wire>(hi))
// (void) for HEARTBEAT, which has no fields.
#define LIDARMAP_FW_FIELD_CODEC(Name, FIELDS)                                    \
  void put(Writer& w, const Name& m) {                                           \
    (void)w, (void)m;                                                            \
    FIELDS(LIDARMAP_FW_PUT)                                                      \
  }                                                                              \
  void get(Reader& r, Name& m) {                                                 \
    (void)r, (void)m;                                                            \
    FIELDS(LIDARMAP_FW_GET)                                                      \
  }                                                                              \
  bool valid(const Name& m) {                                                    \
    (void)m;                                                                     \
    return true FIELDS(LIDARMAP_FW_VALID);                                       \
  }
#define LIDARMAP_FW_MSG_FIELD_CODEC(NAME, Kind, code, Name, snake, layout, FIELDS) \
  LIDARMAP_FW_FIELD_CODEC(Name##Msg, FIELDS)
LIDARMAP_FW_MESSAGES(LIDARMAP_FW_MSG_FIELD_CODEC)
LIDARMAP_FW_FIELD_CODEC(WireSample, LIDARMAP_FW_SAMPLE_FIELDS)
#undef LIDARMAP_FW_MSG_FIELD_CODEC
#undef LIDARMAP_FW_FIELD_CODEC
#undef LIDARMAP_FW_VALID
#undef LIDARMAP_FW_GET
#undef LIDARMAP_FW_PUT

// AckResult and the discrete commands are numbered 0, 1, ... in list order (their counts
// give the largest value).
#define LIDARMAP_FW_ORDER(NAME, Name, value) kOrder##Name,
#define LIDARMAP_FW_CHECK_ORDER(prefix, Name, value) \
  static_assert(static_cast<int>(k##prefix##Name) == static_cast<int>(kOrder##Name), "listed values must be 0, 1, ... in order");
#define LIDARMAP_FW_CHECK_ACK(NAME, Name, value) LIDARMAP_FW_CHECK_ORDER(Ack, Name, value)
#define LIDARMAP_FW_CHECK_COMMAND(NAME, Name, value) LIDARMAP_FW_CHECK_ORDER(Command, Name, value)
enum AckOrder { LIDARMAP_FW_ACK_RESULTS(LIDARMAP_FW_ORDER) };
LIDARMAP_FW_ACK_RESULTS(LIDARMAP_FW_CHECK_ACK)
enum CommandOrder { LIDARMAP_FW_DISCRETE_COMMANDS(LIDARMAP_FW_ORDER) };
LIDARMAP_FW_DISCRETE_COMMANDS(LIDARMAP_FW_CHECK_COMMAND)
#undef LIDARMAP_FW_CHECK_COMMAND
#undef LIDARMAP_FW_CHECK_ACK
#undef LIDARMAP_FW_CHECK_ORDER
#undef LIDARMAP_FW_ORDER

// A command payload is its body, optionally followed by a tag: returns the tag or null,
// and false for any other length.
bool split_tag(const uint8_t* p, size_t len, size_t body, const uint8_t** tag) {
  if (len == body) {
    *tag = 0;
    return true;
  }
  if (len == body + kTagSize) {
    *tag = p + body;
    return true;
  }
  return false;
}

size_t finish(const Writer& w) { return w.ok() ? w.size() : 0; }
}  // namespace

#define LIDARMAP_FW_DEFINE_fixed(Name, snake)                              \
  size_t encode_##snake(uint8_t* out, size_t cap, const Name##Msg& m) {    \
    if (!valid(m)) return 0;                                               \
    Writer w(out, cap);                                                    \
    put(w, m);                                                             \
    return finish(w);                                                      \
  }                                                                        \
  bool decode_##snake(const uint8_t* p, size_t len, Name##Msg* m) {        \
    if (len != k##Name##FieldsSize) return false;                          \
    Reader r(p, len);                                                      \
    get(r, *m);                                                            \
    return valid(*m);                                                      \
  }
#define LIDARMAP_FW_DEFINE_command(Name, snake)                            \
  size_t encode_##snake(uint8_t* out, size_t cap, const Name##Msg& m) {    \
    if (!valid(m)) return 0;                                               \
    Writer w(out, cap);                                                    \
    put(w, m);                                                             \
    if (m.tag) w.bytes(m.tag, kTagSize);                                   \
    return finish(w);                                                      \
  }                                                                        \
  bool decode_##snake(const uint8_t* p, size_t len, Name##Msg* m) {        \
    if (!split_tag(p, len, k##Name##FieldsSize, &m->tag)) return false;    \
    Reader r(p, k##Name##FieldsSize);                                      \
    get(r, *m);                                                            \
    return valid(*m);                                                      \
  }
// A batch's first field is its count of samples.
#define LIDARMAP_FW_DEFINE_batch(Name, snake)                                                      \
  size_t encode_##snake(uint8_t* out, size_t cap, const Name##Msg& m, const WireSample* samples) { \
    if (!valid(m)) return 0;                                                                       \
    Writer w(out, cap);                                                                            \
    put(w, m);                                                                                     \
    for (size_t i = 0; i < m.count; ++i) {                                                         \
      if (!valid(samples[i])) return 0;                                                            \
      put(w, samples[i]);                                                                          \
    }                                                                                              \
    return finish(w);                                                                              \
  }                                                                                                \
  bool decode_##snake(const uint8_t* p, size_t len, Name##Msg* m) {                                \
    if (len < k##Name##FieldsSize) return false;                                                   \
    Reader r(p, len);                                                                              \
    get(r, *m);                                                                                    \
    if (!valid(*m) || len != k##Name##FieldsSize + kWireSampleSize * m->count) return false;       \
    for (size_t i = 0; i < m->count; ++i) {                                                        \
      WireSample s;                                                                                \
      get(r, s);                                                                                   \
      if (!valid(s)) return false;                                                                 \
    }                                                                                              \
    return true;                                                                                   \
  }
#define LIDARMAP_FW_DEFINE(NAME, Kind, code, Name, snake, layout, FIELDS) LIDARMAP_FW_DEFINE_##layout(Name, snake)
LIDARMAP_FW_MESSAGES(LIDARMAP_FW_DEFINE)
#undef LIDARMAP_FW_DEFINE

WireSample lidar_sample(const uint8_t* payload, size_t i) {
  Reader r(payload + kLidarBatchHeaderSize + kWireSampleSize * i, kWireSampleSize);
  WireSample s;
  get(r, s);
  return s;
}

#define LIDARMAP_FW_BODY_SIZE_fixed(Kind, Name)
#define LIDARMAP_FW_BODY_SIZE_batch(Kind, Name)
#define LIDARMAP_FW_BODY_SIZE_command(Kind, Name) \
  case kMsg##Kind:                                \
    return k##Name##FieldsSize;
#define LIDARMAP_FW_BODY_SIZE(NAME, Kind, code, Name, snake, layout, FIELDS) LIDARMAP_FW_BODY_SIZE_##layout(Kind, Name)
size_t command_body_size(uint8_t type) {
  switch (type) {
    LIDARMAP_FW_MESSAGES(LIDARMAP_FW_BODY_SIZE)
    default: return 0;
  }
}
#undef LIDARMAP_FW_BODY_SIZE

#define LIDARMAP_FW_IS_COMMAND(NAME, Kind, code, Name, snake, layout, FIELDS) \
  case kMsg##Kind:                                                            \
    return LIDARMAP_FW_IS_COMMAND_##layout;
#define LIDARMAP_FW_IS_COMMAND_fixed false
#define LIDARMAP_FW_IS_COMMAND_batch false
#define LIDARMAP_FW_IS_COMMAND_command true
bool is_command(uint8_t type) {
  switch (type) {
    LIDARMAP_FW_MESSAGES(LIDARMAP_FW_IS_COMMAND)
    default: return false;
  }
}
#undef LIDARMAP_FW_IS_COMMAND

}  // namespace lidarmap_fw
