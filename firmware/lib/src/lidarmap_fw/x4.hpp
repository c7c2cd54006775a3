#pragma once
// YDLiDAR X4 / X4 PRO scan packets (X4 development manual, "scan command" response):
//
//   offset  size  field
//   0       2     PH   packet header, 0xAA 0x55 (the word 0x55AA little-endian)
//   2       1     CT   bit 0: 1 = zero packet (start of a revolution); bits 7..1 in a zero
//                      packet: scan frequency in 0.1 Hz (0 when the firmware does not report it)
//   3       1     LSN  number of samples in the packet (>= 1)
//   4       2     FSA  angle of the first sample: bit 0 check bit (always 1), bits 15..1 in 1/64 degree
//   6       2     LSA  angle of the last sample, same layout
//   8       2     CS   XOR of every other 16-bit little-endian word of the packet
//   10      2*LSN Si   distance of sample i in 1/4 mm (0 = no return)
//
// Sample angles are spread evenly from FSA to LSA (crossing 360 degrees when LSA < FSA) and
// then corrected for the triangulation geometry: AngCorrect = atan(21.8 (155.3 - d) / (155.3 d))
// degrees for a distance d > 0 in mm, 0 otherwise.
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

const uint8_t kX4HeaderByte0 = 0xAA;
const uint8_t kX4HeaderByte1 = 0x55;
const size_t kX4HeaderSize = 10;
const size_t kX4MaxSamples = 255;
const size_t kX4MaxPacketSize = kX4HeaderSize + 2 * kX4MaxSamples;
const uint8_t kX4MaxScanDecihertz = 127;  // the zero packet's scan frequency (0.1 Hz) has 7 bits

// Commands to the X4 (sent by the host or the ESP32): start and stop scanning.
const uint8_t kX4CommandStartScan[2] = {0xA5, 0x60};
const uint8_t kX4CommandStop[2] = {0xA5, 0x65};

// The triangulation angle correction, degrees, for a distance in mm (0 for d <= 0).
double x4_angle_correction_deg(double distance_mm);

// A complete packet whose checksum matched, viewed in the decoder's buffer: valid only
// during the X4Sink::on_packet call that receives it.
class X4Packet {
 public:
  explicit X4Packet(const uint8_t* raw) : raw_(raw) {}
  bool zero() const { return (raw_[2] & 0x01) != 0; }
  // Scan frequency carried by a zero packet, in 0.1 Hz; 0 when absent.
  uint8_t scan_frequency_decihertz() const { return zero() ? static_cast<uint8_t>(raw_[2] >> 1) : 0; }
  uint8_t count() const { return raw_[3]; }
  double first_angle_deg() const;
  double last_angle_deg() const;
  uint16_t distance_quarter_mm(size_t i) const;
  double distance_mm(size_t i) const { return distance_quarter_mm(i) / 4.0; }
  // Evenly interpolated angle of sample i before the correction, degrees in [0, 360).
  double raw_angle_deg(size_t i) const;
  // raw_angle_deg(i) + x4_angle_correction_deg(distance_mm(i)), wrapped to [0, 360).
  double angle_deg(size_t i) const;
  size_t size_bytes() const { return kX4HeaderSize + 2u * count(); }
  const uint8_t* bytes() const { return raw_; }

 private:
  const uint8_t* raw_;
};

class X4Sink {
 public:
  virtual void on_packet(const X4Packet& packet) = 0;

 protected:
  ~X4Sink() {}
};

// The 16-bit XOR checksum over a whole packet (the CS field itself excluded).
uint16_t x4_checksum(const uint8_t* packet, size_t size);

// Writes the packet an X4 sends for `count` samples (1..255) whose distances (1/4 mm) are
// `distance_quarter_mm` and whose uncorrected angles run evenly from `first_q6` to `last_q6`
// (1/64 degree, 0..23039); `zero` marks the packet that starts a revolution, with the scan
// frequency in 0.1 Hz (0..127, 0 = not reported). Returns the size, 0 when the arguments
// are out of range or the packet does not fit in `cap`. The inverse of X4Decoder: the
// virtual robot and the tests build their X4 byte streams with it.
size_t encode_x4_packet(uint8_t* out, size_t cap, bool zero, uint8_t scan_frequency_decihertz, uint16_t first_q6,
                        uint16_t last_q6, const uint16_t* distance_quarter_mm, size_t count);

// Incremental decoder: bytes may arrive in any chunks. A byte that cannot start a packet
// is dropped; after a bad checksum (or a broken check bit) the search for the next header
// restarts at the byte after the false one, so a packet hidden behind garbage is still found.
class X4Decoder {
 public:
  X4Decoder() : len_(0), packets_(0), checksum_errors_(0), dropped_bytes_(0) {}
  void feed(const uint8_t* data, size_t n, X4Sink& sink);
  void reset() { len_ = 0; }
  uint32_t packets() const { return packets_; }
  uint32_t checksum_errors() const { return checksum_errors_; }
  // Bytes discarded: garbage between packets and the bytes of rejected packets.
  uint32_t dropped_bytes() const { return dropped_bytes_; }
  // Bytes held while waiting for the rest of a packet.
  size_t pending_bytes() const { return len_; }

 private:
  enum Prefix { kNeedMore, kBad, kComplete };
  Prefix check_prefix() const;
  void drain(X4Sink& sink);
  void discard_to_next_header(size_t from);

  uint8_t buf_[kX4MaxPacketSize];
  size_t len_;
  uint32_t packets_;
  uint32_t checksum_errors_;
  uint32_t dropped_bytes_;
};

}  // namespace lidarmap_fw
