#pragma once
// Little-endian byte order on the wire, whatever the CPU: explicit shifts, no type punning
// (AVR, Xtensa and x86 all agree then, and unaligned buffers are fine).
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

inline uint16_t load_u16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8)); }
inline uint32_t load_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) | (static_cast<uint32_t>(p[2]) << 16) |
         (static_cast<uint32_t>(p[3]) << 24);
}
inline uint64_t load_u64(const uint8_t* p) {
  return static_cast<uint64_t>(load_u32(p)) | (static_cast<uint64_t>(load_u32(p + 4)) << 32);
}
inline void store_u16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}
inline void store_u32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
inline void store_u64(uint8_t* p, uint64_t v) {
  store_u32(p, static_cast<uint32_t>(v));
  store_u32(p + 4, static_cast<uint32_t>(v >> 32));
}

// IEEE-754 binary32 through its bit pattern (memcpy-free union-free conversion is not
// possible in C++11 without memcpy; <string.h> memcpy is available on every target).
float load_f32(const uint8_t* p);
void store_f32(uint8_t* p, float v);

// A bounds-checked cursor for writing a payload: every put reports overflow once through ok().
class Writer {
 public:
  Writer(uint8_t* buf, size_t cap) : buf_(buf), cap_(cap), len_(0), ok_(true) {}
  void u8(uint8_t v) {
    if (room(1)) buf_[len_++] = v;
  }
  void u16(uint16_t v) {
    if (room(2)) { store_u16(buf_ + len_, v); len_ += 2; }
  }
  void u32(uint32_t v) {
    if (room(4)) { store_u32(buf_ + len_, v); len_ += 4; }
  }
  void u64(uint64_t v) {
    if (room(8)) { store_u64(buf_ + len_, v); len_ += 8; }
  }
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void f32(float v) {
    if (room(4)) { store_f32(buf_ + len_, v); len_ += 4; }
  }
  void bytes(const uint8_t* p, size_t n);
  size_t size() const { return len_; }
  bool ok() const { return ok_; }

 private:
  bool room(size_t n) {
    if (!ok_ || cap_ - len_ < n) ok_ = false;
    return ok_;
  }
  uint8_t* buf_;
  size_t cap_;
  size_t len_;
  bool ok_;
};

// The reading counterpart: reads past the end return 0 and clear ok().
class Reader {
 public:
  Reader(const uint8_t* buf, size_t len) : buf_(buf), len_(len), pos_(0), ok_(true) {}
  uint8_t u8() { return room(1) ? buf_[pos_++] : 0; }
  uint16_t u16() {
    if (!room(2)) return 0;
    pos_ += 2;
    return load_u16(buf_ + pos_ - 2);
  }
  uint32_t u32() {
    if (!room(4)) return 0;
    pos_ += 4;
    return load_u32(buf_ + pos_ - 4);
  }
  uint64_t u64() {
    if (!room(8)) return 0;
    pos_ += 8;
    return load_u64(buf_ + pos_ - 8);
  }
  int32_t i32() { return static_cast<int32_t>(u32()); }
  float f32() {
    if (!room(4)) return 0.0f;
    pos_ += 4;
    return load_f32(buf_ + pos_ - 4);
  }
  const uint8_t* take(size_t n) {
    if (!room(n)) return 0;
    pos_ += n;
    return buf_ + pos_ - n;
  }
  size_t remaining() const { return len_ - pos_; }
  bool ok() const { return ok_; }

 private:
  bool room(size_t n) {
    if (!ok_ || len_ - pos_ < n) ok_ = false;
    return ok_;
  }
  const uint8_t* buf_;
  size_t len_;
  size_t pos_;
  bool ok_;
};

}  // namespace lidarmap_fw
