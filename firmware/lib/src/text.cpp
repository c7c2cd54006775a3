#include "lidarmap_fw/text.hpp"

#include <math.h>

namespace lidarmap_fw {

LineCommandParser::Result LineCommandParser::push(uint8_t c) {
  if (c != '\n') {
    if (c == '\r' || c == ' ' || c == '\t') return kNone;
    if (len_ < kMaxLine) {
      line_[len_++] = static_cast<char>(c);
    } else {
      overflow_ = true;
    }
    return kNone;
  }
  const bool single_digit = !overflow_ && len_ == 1 && line_[0] >= '0' && line_[0] <= '4';
  const bool empty = !overflow_ && len_ == 0;
  if (single_digit) command_ = static_cast<uint8_t>(line_[0] - '0');
  len_ = 0;
  overflow_ = false;
  if (empty) return kNone;
  if (single_digit) return kCommand;
  ++invalid_;
  return kInvalid;
}

size_t format_fixed(char* out, size_t cap, double value, uint8_t decimals) {
  if (!(fabs(value) < 1e9) || decimals > 9) return 0;
  double scale = 1.0;
  for (uint8_t i = 0; i < decimals; ++i) scale *= 10.0;
  const bool negative = value < 0.0;
  const double scaled = floor(fabs(value) * scale + 0.5);
  // integer and fraction parts, at most 9 + 9 digits: fits a 64-bit integer
  const uint64_t units = static_cast<uint64_t>(scaled);
  const uint64_t whole = units / static_cast<uint64_t>(scale);
  uint64_t frac = units % static_cast<uint64_t>(scale);
  char digits[24];
  size_t n = 0;
  for (uint8_t i = 0; i < decimals; ++i) {
    digits[n++] = static_cast<char>('0' + frac % 10);
    frac /= 10;
  }
  if (decimals > 0) digits[n++] = '.';
  uint64_t w = whole;
  do {
    digits[n++] = static_cast<char>('0' + w % 10);
    w /= 10;
  } while (w > 0);
  if (negative && units > 0) digits[n++] = '-';
  if (n + 1 > cap) return 0;
  for (size_t i = 0; i < n; ++i) out[i] = digits[n - 1 - i];
  out[n] = '\0';
  return n;
}

size_t format_text_sample(char* out, size_t cap, double angle_deg, double distance_mm, double yaw_deg) {
  const double values[3] = {angle_deg, distance_mm, yaw_deg};
  size_t len = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t n = format_fixed(out + len, cap - len, values[i], 5);
    if (n == 0 || len + n + 2 > cap) return 0;
    len += n;
    out[len++] = i < 2 ? ',' : '\n';
  }
  out[len] = '\0';
  return len;
}

}  // namespace lidarmap_fw
