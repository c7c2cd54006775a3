// libFuzzer target: the frame decoder (full size and UNO size), every payload decoder, the
// command guard and the whole UNO loop (Robot) on arbitrary bytes in arbitrary chunks.
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/robot.hpp"

using namespace lidarmap_fw;

namespace {
struct Check : FrameSink {
  CommandGuard guard;
  Check() {
    const uint8_t key[4] = {1, 2, 3, 4};
    guard.set_key(key, sizeof key);
  }
  void on_frame(const FrameView& f) override {
    if (f.size != f.header.length + kFrameOverhead || f.header.length > kMaxPayload) abort();
    const uint8_t* p = f.payload;
    const size_t n = f.header.length;
    uint16_t count, dt;
    if (decode_lidar_header(p, n, &count, &dt)) {
      for (size_t i = 0; i < count; ++i) {
        const WireSample s = lidar_sample(p, i);
        if (angle_from_wire(s.angle) >= 6.2832) abort();
      }
    }
    GyroMsg g;
    EncodersMsg e;
    StatusMsg s;
    DiscreteCommandMsg dc;
    VelocityCommandMsg vc;
    HeartbeatMsg hb;
    CommandAckMsg ack;
    PingMsg pi;
    PongMsg po;
    decode_gyro(p, n, &g);
    decode_encoders(p, n, &e);
    decode_status(p, n, &s);
    if (decode_discrete_command(p, n, &dc) && dc.command > kMaxDiscreteCommand) abort();
    decode_velocity_command(p, n, &vc);
    decode_heartbeat(p, n, &hb);
    decode_command_ack(p, n, &ack);
    decode_ping(p, n, &pi);
    decode_pong(p, n, &po);
    if (guard.check(f) > kAckInvalid) abort();
  }
};
struct Discard : ByteSink {
  void write(const uint8_t*, size_t) override {}
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const size_t chunk = 1 + data[0] % 128;
  FrameDecoderWithBuffer<kMaxFrameSize> big;
  FrameDecoderWithBuffer<64> small;
  Check check;
  Discard out;
  Robot robot(default_robot_params(), out);
  uint32_t now = 0;
  for (size_t pos = 1; pos < size; pos += chunk) {
    const size_t n = size - pos < chunk ? size - pos : chunk;
    big.feed(data + pos, n, check);
    small.feed(data + pos, n, check);
    for (size_t i = 0; i < n; ++i) robot.on_byte(data[pos + i], now);
    now += 7919;
    const MotorOutput& o = robot.tick(now);
    if (o.left.direction < -1 || o.left.direction > 1) abort();
    if (big.pending_bytes() > kMaxFrameSize || small.pending_bytes() > 64) abort();
  }
  return 0;
}
