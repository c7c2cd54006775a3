#include "lidarmap_fw/sha256.hpp"

#include <string.h>

#include "lidarmap_fw/bytes.hpp"

namespace lidarmap_fw {
namespace {

// FIPS 180-4 section 4.2.2: the first 32 bits of the fractional parts of the cube roots
// of the first 64 primes.
const uint32_t kRoundConstants[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

inline uint32_t rotr(uint32_t x, unsigned n) { return (x >> n) | (x << (32 - n)); }
inline uint32_t load_be32(const uint8_t* p) {
  return (static_cast<uint32_t>(p[0]) << 24) | (static_cast<uint32_t>(p[1]) << 16) |
         (static_cast<uint32_t>(p[2]) << 8) | static_cast<uint32_t>(p[3]);
}
inline void store_be32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (24 - 8 * i));
}

}  // namespace

void Sha256::reset() {
  // FIPS 180-4 section 5.3.3: square roots of the first 8 primes.
  static const uint32_t kInit[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                    0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  memcpy(h_, kInit, sizeof h_);
  fill_ = 0;
  total_bytes_ = 0;
}

// FIPS 180-4 section 6.2.2, with the message schedule kept as a rolling 16-word window
// (W[t] for t >= 16 overwrites W[t - 16]) to need 64 bytes of stack instead of 256.
void Sha256::compress(const uint8_t block[kSha256BlockSize]) {
  uint32_t w[16];
  for (int t = 0; t < 16; ++t) w[t] = load_be32(block + 4 * t);
  uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6], h = h_[7];
  for (int t = 0; t < 64; ++t) {
    if (t >= 16) {
      const uint32_t w15 = w[(t - 15) & 15], w2 = w[(t - 2) & 15];
      const uint32_t s0 = rotr(w15, 7) ^ rotr(w15, 18) ^ (w15 >> 3);
      const uint32_t s1 = rotr(w2, 17) ^ rotr(w2, 19) ^ (w2 >> 10);
      w[t & 15] += s0 + w[(t - 7) & 15] + s1;
    }
    const uint32_t big_s1 = rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25);
    const uint32_t ch = (e & f) ^ (~e & g);
    const uint32_t t1 = h + big_s1 + ch + kRoundConstants[t] + w[t & 15];
    const uint32_t big_s0 = rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22);
    const uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
    const uint32_t t2 = big_s0 + maj;
    h = g;
    g = f;
    f = e;
    e = d + t1;
    d = c;
    c = b;
    b = a;
    a = t1 + t2;
  }
  h_[0] += a;
  h_[1] += b;
  h_[2] += c;
  h_[3] += d;
  h_[4] += e;
  h_[5] += f;
  h_[6] += g;
  h_[7] += h;
}

void Sha256::update(const uint8_t* data, size_t n) {
  total_bytes_ += n;
  while (n > 0) {
    size_t take = kSha256BlockSize - fill_;
    if (take > n) take = n;
    memcpy(block_ + fill_, data, take);
    fill_ += take;
    data += take;
    n -= take;
    if (fill_ == kSha256BlockSize) {
      compress(block_);
      fill_ = 0;
    }
  }
}

// Padding (FIPS 180-4 section 5.1.1): a 1 bit, zeros, and the message length in bits as a
// 64-bit big-endian number, so that the padded length is a multiple of 512 bits.
void Sha256::finish(uint8_t out[kSha256DigestSize]) {
  const uint64_t bit_len = total_bytes_ * 8u;
  block_[fill_++] = 0x80;
  if (fill_ > kSha256BlockSize - 8) {
    memset(block_ + fill_, 0, kSha256BlockSize - fill_);
    compress(block_);
    fill_ = 0;
  }
  memset(block_ + fill_, 0, kSha256BlockSize - 8 - fill_);
  store_be32(block_ + 56, static_cast<uint32_t>(bit_len >> 32));
  store_be32(block_ + 60, static_cast<uint32_t>(bit_len));
  compress(block_);
  for (int i = 0; i < 8; ++i) store_be32(out + 4 * i, h_[i]);
}

void sha256(const uint8_t* data, size_t n, uint8_t out[kSha256DigestSize]) {
  Sha256 s;
  s.update(data, n);
  s.finish(out);
}

// RFC 2104: H((K ^ opad) || H((K ^ ipad) || message)), K zero-padded to the block size.
HmacSha256::HmacSha256(const uint8_t* key, size_t key_len) {
  uint8_t k[kSha256BlockSize];
  memset(k, 0, sizeof k);
  if (key_len > kSha256BlockSize) {
    sha256(key, key_len, k);
  } else if (key_len > 0) {
    memcpy(k, key, key_len);
  }
  uint8_t ipad_key[kSha256BlockSize];
  for (size_t i = 0; i < kSha256BlockSize; ++i) {
    ipad_key[i] = static_cast<uint8_t>(k[i] ^ 0x36);
    opad_key_[i] = static_cast<uint8_t>(k[i] ^ 0x5c);
  }
  inner_.update(ipad_key, sizeof ipad_key);
}

void HmacSha256::finish(uint8_t out[kSha256DigestSize]) {
  uint8_t inner_digest[kSha256DigestSize];
  inner_.finish(inner_digest);
  Sha256 outer;
  outer.update(opad_key_, sizeof opad_key_);
  outer.update(inner_digest, sizeof inner_digest);
  outer.finish(out);
}

void hmac_sha256(const uint8_t* key, size_t key_len, const uint8_t* data, size_t n, uint8_t out[kSha256DigestSize]) {
  HmacSha256 mac(key, key_len);
  mac.update(data, n);
  mac.finish(out);
}

bool equal_constant_time(const uint8_t* a, const uint8_t* b, size_t n) {
  uint8_t diff = 0;
  for (size_t i = 0; i < n; ++i) diff = static_cast<uint8_t>(diff | (a[i] ^ b[i]));
  return diff == 0;
}

}  // namespace lidarmap_fw
