#pragma once
// The optional pre-shared key on motion commands (PROTOCOL.md, "Authentication").
// tag = HMAC-SHA256(key, seq as u32 LE || type || command body); the robot accepts a
// command only with a valid tag and a sequence number above the last one it accepted.
#include <stddef.h>
#include <stdint.h>

#include "lidarmap_fw/protocol.hpp"

namespace lidarmap_fw {

const size_t kMaxKeySize = 64;

void command_tag(const uint8_t* key, size_t key_len, uint32_t seq, uint8_t type, const uint8_t* body, size_t body_len,
                 uint8_t tag[kTagSize]);

// Robot side: holds the key (none = open, as the thesis's robot) and the replay window.
class CommandGuard {
 public:
  CommandGuard() : key_len_(0), last_seq_(0), have_seq_(false), failures_(0) {}
  // A key of 1..64 bytes; returns false (and keeps the robot open) for any other length.
  bool set_key(const uint8_t* key, size_t key_len);
  bool key_required() const { return key_len_ > 0; }
  // Checks a command or heartbeat frame's payload; AckResult. Without a key every
  // well-formed command is accepted and tags are ignored.
  uint8_t check(const FrameView& frame);
  uint32_t failures() const { return failures_; }

 private:
  uint8_t key_[kMaxKeySize];
  size_t key_len_;
  uint32_t last_seq_;
  bool have_seq_;
  uint32_t failures_;
};

}  // namespace lidarmap_fw
