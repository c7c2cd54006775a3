#include "lidarmap_fw/x4.hpp"

#include <math.h>
#include <string.h>

#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/bytes.hpp"

namespace lidarmap_fw {
namespace {
const double kQ6 = 64.0;  // FSA/LSA hold angles in 1/64 degree
}  // namespace

double x4_angle_correction_deg(double distance_mm) {
  if (!(distance_mm > 0.0)) return 0.0;
  return atan(21.8 * (155.3 - distance_mm) / (155.3 * distance_mm)) * kDegreesPerRadian;
}

double X4Packet::first_angle_deg() const { return (load_u16(raw_ + 4) >> 1) / kQ6; }
double X4Packet::last_angle_deg() const { return (load_u16(raw_ + 6) >> 1) / kQ6; }

uint16_t X4Packet::distance_quarter_mm(size_t i) const { return i < count() ? load_u16(raw_ + kX4HeaderSize + 2 * i) : 0; }

double X4Packet::raw_angle_deg(size_t i) const {
  const double first = first_angle_deg();
  if (count() <= 1) return wrap_degrees_360(first);
  double span = last_angle_deg() - first;
  if (span < 0.0) span += 360.0;  // the packet crosses 0 degrees
  return wrap_degrees_360(first + span * static_cast<double>(i) / (count() - 1));
}

double X4Packet::angle_deg(size_t i) const { return wrap_degrees_360(raw_angle_deg(i) + x4_angle_correction_deg(distance_mm(i))); }

uint16_t x4_checksum(const uint8_t* packet, size_t size) {
  uint16_t cs = 0;
  for (size_t off = 0; off + 1 < size; off += 2) {
    if (off == 8) continue;  // the CS field
    cs = static_cast<uint16_t>(cs ^ load_u16(packet + off));
  }
  return cs;
}

size_t encode_x4_packet(uint8_t* out, size_t cap, bool zero, uint8_t scan_frequency_decihertz, uint16_t first_q6,
                        uint16_t last_q6, const uint16_t* distance_quarter_mm, size_t count) {
  const size_t size = kX4HeaderSize + 2 * count;
  if (count == 0 || count > kX4MaxSamples || size > cap || scan_frequency_decihertz > kX4MaxScanDecihertz ||
      first_q6 >= 360 * 64 || last_q6 >= 360 * 64)
    return 0;
  out[0] = kX4HeaderByte0;
  out[1] = kX4HeaderByte1;
  out[2] = static_cast<uint8_t>(zero ? (1u | (static_cast<unsigned>(scan_frequency_decihertz) << 1)) : 0u);
  out[3] = static_cast<uint8_t>(count);
  store_u16(out + 4, static_cast<uint16_t>((first_q6 << 1) | 1u));
  store_u16(out + 6, static_cast<uint16_t>((last_q6 << 1) | 1u));
  for (size_t i = 0; i < count; ++i) store_u16(out + kX4HeaderSize + 2 * i, distance_quarter_mm[i]);
  store_u16(out + 8, 0);
  store_u16(out + 8, x4_checksum(out, size));
  return size;
}

X4Decoder::Prefix X4Decoder::check_prefix() const {
  if (buf_[0] != kX4HeaderByte0) return kBad;
  if (len_ < 2) return kNeedMore;
  if (buf_[1] != kX4HeaderByte1) return kBad;
  if (len_ < 4) return kNeedMore;
  if (buf_[3] == 0) return kBad;  // LSN >= 1
  if (len_ < 5) return kNeedMore;
  if ((buf_[4] & 0x01) == 0) return kBad;  // FSA check bit
  if (len_ < 7) return kNeedMore;
  if ((buf_[6] & 0x01) == 0) return kBad;  // LSA check bit
  return len_ < kX4HeaderSize + 2u * buf_[3] ? kNeedMore : kComplete;
}

void X4Decoder::discard_to_next_header(size_t from) {
  size_t next = from;
  while (next < len_ && buf_[next] != kX4HeaderByte0) ++next;
  dropped_bytes_ += static_cast<uint32_t>(next);
  len_ -= next;
  memmove(buf_, buf_ + next, len_);
}

void X4Decoder::drain(X4Sink& sink) {
  while (len_ > 0) {
    const Prefix p = check_prefix();
    if (p == kNeedMore) return;
    if (p == kBad) {
      discard_to_next_header(1);
      continue;
    }
    const size_t size = kX4HeaderSize + 2u * buf_[3];
    if (x4_checksum(buf_, size) != load_u16(buf_ + 8)) {
      ++checksum_errors_;
      discard_to_next_header(1);
      continue;
    }
    ++packets_;
    sink.on_packet(X4Packet(buf_));
    len_ -= size;
    memmove(buf_, buf_ + size, len_);
  }
}

void X4Decoder::feed(const uint8_t* data, size_t n, X4Sink& sink) {
  for (size_t i = 0; i < n; ++i) {
    buf_[len_++] = data[i];
    drain(sink);
  }
}

}  // namespace lidarmap_fw
