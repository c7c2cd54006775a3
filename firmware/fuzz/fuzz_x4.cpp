// libFuzzer target: the X4 decoder on arbitrary bytes in arbitrary chunks. Every packet it
// delivers must be self-consistent; ASan/UBSan report any out-of-bounds read or UB.
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmath>

#include "lidarmap_fw/x4.hpp"

namespace {
struct Check : lidarmap_fw::X4Sink {
  void on_packet(const lidarmap_fw::X4Packet& p) override {
    if (p.count() == 0 || p.size_bytes() > lidarmap_fw::kX4MaxPacketSize) abort();
    if (lidarmap_fw::x4_checksum(p.bytes(), p.size_bytes()) != (p.bytes()[8] | (p.bytes()[9] << 8))) abort();
    for (size_t i = 0; i < p.count(); ++i) {
      const double a = p.angle_deg(i), d = p.distance_mm(i);
      if (!(a >= 0.0 && a < 360.0) || !(d >= 0.0 && d <= 16383.75) || !std::isfinite(a)) abort();
    }
  }
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const size_t chunk = 1 + data[0] % 64;  // the first byte picks the read size
  lidarmap_fw::X4Decoder d;
  Check c;
  for (size_t pos = 1; pos < size; pos += chunk) {
    const size_t n = size - pos < chunk ? size - pos : chunk;
    d.feed(data + pos, n, c);
    if (d.pending_bytes() > lidarmap_fw::kX4MaxPacketSize) abort();
  }
  if (d.dropped_bytes() + d.pending_bytes() > size - 1) abort();
  return 0;
}
