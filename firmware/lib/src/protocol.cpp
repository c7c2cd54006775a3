#include "lidarmap_fw/protocol.hpp"

#include <math.h>
#include <string.h>

#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/bytes.hpp"
#include "lidarmap_fw/crc32.hpp"

namespace lidarmap_fw {
namespace {
bool finite(float v) { return v == v && v - v == 0.0f; }  // no isfinite on every AVR libc
}  // namespace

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

size_t encode_lidar_samples(uint8_t* out, size_t cap, const WireSample* samples, size_t count,
                            uint16_t sample_interval_us) {
  if (count > kMaxSamplesPerBatch) return 0;
  Writer w(out, cap);
  w.u16(static_cast<uint16_t>(count));
  w.u16(sample_interval_us);
  for (size_t i = 0; i < count; ++i) {
    w.u16(samples[i].angle);
    w.u16(samples[i].distance);
    w.u8(samples[i].quality);
    w.u8(samples[i].flags);
  }
  return w.ok() ? w.size() : 0;
}

bool decode_lidar_header(const uint8_t* payload, size_t len, uint16_t* count, uint16_t* sample_interval_us) {
  if (len < kLidarBatchHeaderSize) return false;
  const uint16_t n = load_u16(payload);
  if (len != kLidarBatchHeaderSize + kWireSampleSize * n) return false;
  *count = n;
  *sample_interval_us = load_u16(payload + 2);
  return true;
}

WireSample lidar_sample(const uint8_t* payload, size_t i) {
  const uint8_t* p = payload + kLidarBatchHeaderSize + kWireSampleSize * i;
  WireSample s;
  s.angle = load_u16(p);
  s.distance = load_u16(p + 2);
  s.quality = p[4];
  s.flags = p[5];
  return s;
}

// ---------------------------------------------------------------- sensors and status
size_t encode_gyro(uint8_t* out, size_t cap, const GyroMsg& m) {
  Writer w(out, cap);
  w.f32(m.rate);
  w.f32(m.yaw);
  return w.ok() ? w.size() : 0;
}

bool decode_gyro(const uint8_t* p, size_t len, GyroMsg* m) {
  if (len != 8) return false;
  Reader r(p, len);
  m->rate = r.f32();
  m->yaw = r.f32();
  return finite(m->rate) && finite(m->yaw);
}

size_t encode_encoders(uint8_t* out, size_t cap, const EncodersMsg& m) {
  Writer w(out, cap);
  w.i32(m.left_ticks);
  w.i32(m.right_ticks);
  w.f32(m.left_rpm);
  w.f32(m.right_rpm);
  return w.ok() ? w.size() : 0;
}

bool decode_encoders(const uint8_t* p, size_t len, EncodersMsg* m) {
  if (len != 16) return false;
  Reader r(p, len);
  m->left_ticks = r.i32();
  m->right_ticks = r.i32();
  m->left_rpm = r.f32();
  m->right_rpm = r.f32();
  return finite(m->left_rpm) && finite(m->right_rpm);
}

size_t encode_status(uint8_t* out, size_t cap, const StatusMsg& m) {
  Writer w(out, cap);
  w.u8(m.command);
  w.u8(m.flags);
  w.u16(m.scan_rate_centihz);
  w.u32(m.rx_frames);
  w.u32(m.rx_crc_errors);
  w.u32(m.rx_dropped_bytes);
  w.u32(m.auth_failures);
  return w.ok() ? w.size() : 0;
}

bool decode_status(const uint8_t* p, size_t len, StatusMsg* m) {
  if (len != 20) return false;
  Reader r(p, len);
  m->command = r.u8();
  m->flags = r.u8();
  m->scan_rate_centihz = r.u16();
  m->rx_frames = r.u32();
  m->rx_crc_errors = r.u32();
  m->rx_dropped_bytes = r.u32();
  m->auth_failures = r.u32();
  return true;
}

// ---------------------------------------------------------------- commands
size_t command_body_size(uint8_t type) {
  switch (type) {
    case kMsgCommandDiscrete: return 1;
    case kMsgCommandVelocity: return 8;
    case kMsgHeartbeat: return 0;
    default: return 0;
  }
}

namespace {
size_t finish_command(Writer& w, const uint8_t* tag) {
  if (tag) w.bytes(tag, kTagSize);
  return w.ok() ? w.size() : 0;
}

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
}  // namespace

size_t encode_discrete_command(uint8_t* out, size_t cap, uint8_t command, const uint8_t* tag) {
  if (command > kMaxDiscreteCommand) return 0;
  Writer w(out, cap);
  w.u8(command);
  return finish_command(w, tag);
}

bool decode_discrete_command(const uint8_t* p, size_t len, DiscreteCommandMsg* m) {
  if (!split_tag(p, len, 1, &m->tag)) return false;
  m->command = p[0];
  return m->command <= kMaxDiscreteCommand;
}

size_t encode_velocity_command(uint8_t* out, size_t cap, float v, float omega, const uint8_t* tag) {
  if (!finite(v) || !finite(omega)) return 0;
  Writer w(out, cap);
  w.f32(v);
  w.f32(omega);
  return finish_command(w, tag);
}

bool decode_velocity_command(const uint8_t* p, size_t len, VelocityCommandMsg* m) {
  if (!split_tag(p, len, 8, &m->tag)) return false;
  m->v = load_f32(p);
  m->omega = load_f32(p + 4);
  return finite(m->v) && finite(m->omega);
}

size_t encode_heartbeat(uint8_t* out, size_t cap, const uint8_t* tag) {
  Writer w(out, cap);
  return finish_command(w, tag);
}

bool decode_heartbeat(const uint8_t* p, size_t len, HeartbeatMsg* m) { return split_tag(p, len, 0, &m->tag); }

size_t encode_command_ack(uint8_t* out, size_t cap, const CommandAckMsg& m) {
  Writer w(out, cap);
  w.u32(m.acked_seq);
  w.u8(m.acked_type);
  w.u8(m.result);
  return w.ok() ? w.size() : 0;
}

bool decode_command_ack(const uint8_t* p, size_t len, CommandAckMsg* m) {
  if (len != 6) return false;
  m->acked_seq = load_u32(p);
  m->acked_type = p[4];
  m->result = p[5];
  return m->result <= kAckNotDriver;
}

size_t encode_ping(uint8_t* out, size_t cap, const PingMsg& m) {
  Writer w(out, cap);
  w.u64(m.host_send_us);
  return w.ok() ? w.size() : 0;
}

bool decode_ping(const uint8_t* p, size_t len, PingMsg* m) {
  if (len != 8) return false;
  m->host_send_us = load_u64(p);
  return true;
}

size_t encode_pong(uint8_t* out, size_t cap, const PongMsg& m) {
  Writer w(out, cap);
  w.u64(m.host_send_us);
  w.u64(m.robot_receive_us);
  return w.ok() ? w.size() : 0;
}

bool decode_pong(const uint8_t* p, size_t len, PongMsg* m) {
  if (len != 16) return false;
  m->host_send_us = load_u64(p);
  m->robot_receive_us = load_u64(p + 8);
  return true;
}

}  // namespace lidarmap_fw
