#include "lidarmap_fw/bytes.hpp"

#include <string.h>

namespace lidarmap_fw {

float load_f32(const uint8_t* p) {
  const uint32_t bits = load_u32(p);
  float v;
  memcpy(&v, &bits, sizeof v);
  return v;
}

void store_f32(uint8_t* p, float v) {
  uint32_t bits;
  memcpy(&bits, &v, sizeof bits);
  store_u32(p, bits);
}

void Writer::bytes(const uint8_t* p, size_t n) {
  if (n == 0 || !room(n)) return;
  memcpy(buf_ + len_, p, n);
  len_ += n;
}

}  // namespace lidarmap_fw
