#pragma once
// SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104), streaming, no heap: the pre-shared-key
// authentication of motion commands (PROTOCOL.md). Debian ships no header-only C++
// SHA-256 that also builds with avr-g++, hence this small one, checked against the
// FIPS 180-4 examples and the RFC 4231 test cases.
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

const size_t kSha256DigestSize = 32;
const size_t kSha256BlockSize = 64;

class Sha256 {
 public:
  Sha256() { reset(); }
  void reset();
  void update(const uint8_t* data, size_t n);
  // Writes the 32-byte digest; the object must be reset() before reuse.
  void finish(uint8_t out[kSha256DigestSize]);

 private:
  void compress(const uint8_t block[kSha256BlockSize]);
  uint32_t h_[8];
  uint8_t block_[kSha256BlockSize];
  size_t fill_;
  uint64_t total_bytes_;
};

void sha256(const uint8_t* data, size_t n, uint8_t out[kSha256DigestSize]);

// HMAC-SHA256 with a key of any length (keys longer than 64 bytes are hashed first).
class HmacSha256 {
 public:
  HmacSha256(const uint8_t* key, size_t key_len);
  void update(const uint8_t* data, size_t n) { inner_.update(data, n); }
  void finish(uint8_t out[kSha256DigestSize]);

 private:
  uint8_t opad_key_[kSha256BlockSize];
  Sha256 inner_;
};

void hmac_sha256(const uint8_t* key, size_t key_len, const uint8_t* data, size_t n, uint8_t out[kSha256DigestSize]);

// Comparison whose time does not depend on where the first difference is.
bool equal_constant_time(const uint8_t* a, const uint8_t* b, size_t n);

}  // namespace lidarmap_fw
