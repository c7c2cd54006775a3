#include "lidarmap_fw/auth.hpp"

#include <string.h>

#include "lidarmap_fw/bytes.hpp"
#include "lidarmap_fw/sha256.hpp"

namespace lidarmap_fw {

void command_tag(const uint8_t* key, size_t key_len, uint32_t seq, uint8_t type, const uint8_t* body, size_t body_len,
                 uint8_t tag[kTagSize]) {
  uint8_t prefix[5];
  store_u32(prefix, seq);
  prefix[4] = type;
  HmacSha256 mac(key, key_len);
  mac.update(prefix, sizeof prefix);
  mac.update(body, body_len);
  mac.finish(tag);
}

bool CommandGuard::set_key(const uint8_t* key, size_t key_len) {
  if (key_len == 0 || key_len > kMaxKeySize) return false;
  memcpy(key_, key, key_len);
  key_len_ = key_len;
  have_seq_ = false;
  return true;
}

uint8_t CommandGuard::check(const FrameView& frame) {
  const uint8_t type = frame.header.type;
  const size_t body = command_body_size(type);
  if (!is_command(type) || (frame.header.length != body && frame.header.length != body + kTagSize)) {
    ++failures_;
    return kAckInvalid;
  }
  if (!key_required()) return kAckAccepted;
  if (frame.header.length != body + kTagSize) {
    ++failures_;
    return kAckMissingTag;
  }
  uint8_t expected[kTagSize];
  command_tag(key_, key_len_, frame.header.seq, type, frame.payload, body, expected);
  if (!equal_constant_time(expected, frame.payload + body, kTagSize)) {
    ++failures_;
    return kAckBadTag;
  }
  if (have_seq_ && frame.header.seq <= last_seq_) {
    ++failures_;
    return kAckReplay;
  }
  last_seq_ = frame.header.seq;
  have_seq_ = true;
  return kAckAccepted;
}

}  // namespace lidarmap_fw
