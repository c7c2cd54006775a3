// The ESP32's loop: text mode as the original program, the switch to frames, the watchdog
// that stops the UNO, ping/pong and UNO frames relayed with the ESP32's clock.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "lidarmap_fw/bridge.hpp"

using namespace lidarmap_fw;

namespace {
struct Capture : ByteSink {
  std::vector<uint8_t> bytes;
  void write(const uint8_t* d, size_t n) override { bytes.insert(bytes.end(), d, d + n); }
  std::string text() const { return std::string(bytes.begin(), bytes.end()); }
};
struct Frames : FrameSink {
  std::vector<FrameHeader> headers;
  std::vector<std::vector<uint8_t>> payloads;
  void on_frame(const FrameView& f) override {
    headers.push_back(f.header);
    payloads.emplace_back(f.payload, f.payload + f.header.length);
  }
};
Frames frames_of(const std::vector<uint8_t>& bytes) {
  FrameDecoderWithBuffer<kMaxFrameSize> d;
  Frames f;
  d.feed(bytes.data(), bytes.size(), f);
  return f;
}
std::vector<uint8_t> frame(uint8_t type, uint32_t seq, const std::vector<uint8_t>& payload) {
  std::vector<uint8_t> out(payload.size() + kFrameOverhead);
  encode_frame(out.data(), out.size(), type, seq, 0, payload.data(), payload.size());
  return out;
}
// FSA 10 deg, LSA 20 deg, distances 1000 mm, 0, 2000 mm (CS worked out as in test_x4.cpp:
// 0x55AA ^ 0x0300 ^ 0x0501 ^ 0x0A01 ^ 0x0FA0 ^ 0x1F40 = 0x494A)
const std::vector<uint8_t> kPacket = {0xAA, 0x55, 0x00, 0x03, 0x01, 0x05, 0x01, 0x0A, 0x4A, 0x49,
                                      0xA0, 0x0F, 0x00, 0x00, 0x40, 0x1F};
}  // namespace

TEST(Bridge, TextModeSpeaksTheOriginalProtocol) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  b.on_pc_connected(0);
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 1000);
  // 2000 mm is beyond the 1000 mm of the original program; the no-return sample is sent
  EXPECT_EQ(pc.text(), "3.23781,1000.00000,0.00000\n15.00000,0.00000,0.00000\n");
  const std::string cmd = "1\n";
  b.on_pc_bytes(reinterpret_cast<const uint8_t*>(cmd.data()), cmd.size(), 2000);
  EXPECT_EQ(std::string(uno.bytes.begin(), uno.bytes.end()), "1\r\n");
  EXPECT_FALSE(b.framed());
}

TEST(Bridge, WatchdogStopsTheUnoWhenThePcGoesSilent) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  const std::string cmd = "4\n";
  b.on_pc_bytes(reinterpret_cast<const uint8_t*>(cmd.data()), cmd.size(), 100);
  b.tick(499999 + 100);
  EXPECT_TRUE(b.motion_active());
  b.tick(500100);
  EXPECT_FALSE(b.motion_active());
  EXPECT_EQ(std::string(uno.bytes.begin(), uno.bytes.end()), "4\r\n0\r\n");
  EXPECT_EQ(b.watchdog_trips(), 1u);
  b.tick(900000);  // no repeated stops
  EXPECT_EQ(b.watchdog_trips(), 1u);
  // a lost connection stops the motors at once
  b.on_pc_bytes(reinterpret_cast<const uint8_t*>(cmd.data()), cmd.size(), 1000000);
  b.on_pc_disconnected(1000001);
  EXPECT_FALSE(b.motion_active());
}

TEST(Bridge, FramedModeAfterTheFirstFrame) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  uint8_t ping[8];
  encode_ping(ping, sizeof ping, PingMsg{12345});
  auto f = frame(kMsgPing, 1, std::vector<uint8_t>(ping, ping + 8));
  b.on_pc_bytes(f.data(), f.size(), 5000);
  ASSERT_TRUE(b.framed());
  auto cmd = frame(kMsgCommandDiscrete, 2, {1});
  b.on_pc_bytes(cmd.data(), cmd.size(), 6000);
  EXPECT_EQ(uno.bytes, cmd);  // forwarded verbatim: the UNO checks the key
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 7000);
  // the UNO's ack comes back re-stamped
  uint8_t ack[6];
  encode_command_ack(ack, sizeof ack, CommandAckMsg{2, kMsgCommandDiscrete, kAckAccepted});
  auto uno_frame = frame(kMsgCommandAck, 900, std::vector<uint8_t>(ack, ack + 6));
  b.on_uno_bytes(uno_frame.data(), uno_frame.size(), 8000);
  Frames got = frames_of(pc.bytes);
  ASSERT_EQ(got.headers.size(), 3u);
  EXPECT_EQ(got.headers[0].type, kMsgPong);
  PongMsg pong{};
  ASSERT_TRUE(decode_pong(got.payloads[0].data(), got.payloads[0].size(), &pong));
  EXPECT_EQ(pong.host_send_us, 12345u);
  EXPECT_EQ(pong.robot_receive_us, 5000u);
  EXPECT_EQ(got.headers[1].type, kMsgLidarSamples);
  EXPECT_EQ(got.headers[1].time_us, 7000u - 3 * 200u);  // first sample's time
  uint16_t count = 0, dt = 0;
  ASSERT_TRUE(decode_lidar_header(got.payloads[1].data(), got.payloads[1].size(), &count, &dt));
  EXPECT_EQ(count, 3);
  EXPECT_EQ(lidar_sample(got.payloads[1].data(), 2).distance, 8000);  // all samples, 1/4 mm
  EXPECT_EQ(got.headers[2].type, kMsgCommandAck);
  EXPECT_EQ(got.headers[2].seq, got.headers[1].seq + 1);  // the ESP32's own sequence
  EXPECT_EQ(got.headers[2].time_us, 8000u);
  EXPECT_EQ(got.payloads[2], std::vector<uint8_t>(ack, ack + 6));
}

TEST(Bridge, GyroCalibratesThenIntegrates) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  uint32_t t = 0;
  for (int i = 0; i < 5000; ++i) b.on_gyro_raw(20, t += 1000);  // bias 20 LSB
  for (int i = 0; i <= 1000; ++i) b.on_gyro_raw(20 + 655, t += 1000);  // 10 deg/s for 1 s
  EXPECT_NEAR(b.gyro().yaw_deg(), 10.0, 1e-6);
}

TEST(Bridge, APacketLongerThanAFrameGoesOutInSeveral) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  auto ping = frame(kMsgPing, 1, std::vector<uint8_t>(8, 0));
  b.on_pc_bytes(ping.data(), ping.size(), 1000);
  pc.bytes.clear();
  std::vector<uint16_t> d(255, 2000);
  uint8_t buf[kX4MaxPacketSize];
  const size_t n = encode_x4_packet(buf, sizeof buf, false, 0, 0, 100 * 64, d.data(), d.size());
  ASSERT_GT(n, 0u);
  b.on_lidar_bytes(buf, n, 100000);
  Frames got = frames_of(pc.bytes);
  ASSERT_EQ(got.headers.size(), 2u);  // 170 + 85 samples, none malformed or lost
  uint16_t c0 = 0, c1 = 0, dt = 0;
  ASSERT_TRUE(decode_lidar_header(got.payloads[0].data(), got.payloads[0].size(), &c0, &dt));
  ASSERT_TRUE(decode_lidar_header(got.payloads[1].data(), got.payloads[1].size(), &c1, &dt));
  EXPECT_EQ(c0 + c1, 255);
  EXPECT_EQ(c0, kMaxSamplesPerBatch);
  EXPECT_EQ(got.headers[0].time_us, 100000u - 255 * 200u);
  EXPECT_EQ(got.headers[1].time_us, 100000u - 85 * 200u);
}

TEST(Bridge, CountsPingsAndTextCommands) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  const std::string cmd = "1\n0\nx\n";
  b.on_pc_bytes(reinterpret_cast<const uint8_t*>(cmd.data()), cmd.size(), 100);
  auto ping = frame(kMsgPing, 1, std::vector<uint8_t>(8, 0));
  b.on_pc_bytes(ping.data(), ping.size(), 200);
  EXPECT_EQ(b.pc_text_commands(), 2u);
  EXPECT_EQ(b.pings(), 1u);
  EXPECT_EQ(b.pc_frame_stats().frames, 1u);
}

TEST(Bridge, APreviousClientsUnfinishedLineDoesNotSwallowTheNextOnesFrames) {
  Capture pc, uno;
  Bridge b(default_bridge_params(), pc, uno);
  b.on_pc_connected(0);
  const std::vector<uint8_t> junk(300, 0);  // a line that never ends, then the client goes
  b.on_pc_bytes(junk.data(), junk.size(), 100);
  b.on_pc_disconnected(200);
  b.on_pc_connected(300);
  auto ping = frame(kMsgPing, 1, std::vector<uint8_t>(8, 0));
  b.on_pc_bytes(ping.data(), ping.size(), 400);
  EXPECT_TRUE(b.framed());
  Frames got = frames_of(pc.bytes);
  ASSERT_EQ(got.headers.size(), 1u);
  EXPECT_EQ(got.headers[0].type, kMsgPong);
}

TEST(Bridge, ShortContiguousPacketsCanShareAFrame) {
  Capture pc, uno;
  BridgeParams params = default_bridge_params();
  params.lidar_batch_samples = 6;
  Bridge b(params, pc, uno);
  auto ping = frame(kMsgPing, 1, std::vector<uint8_t>(8, 0));
  b.on_pc_bytes(ping.data(), ping.size(), 1000);
  pc.bytes.clear();
  // packets of 3 samples, 600 us each: two in a row, then one after a gap of a packet
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 100600);
  EXPECT_TRUE(pc.bytes.empty());  // held: 3 of 6
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 101200);
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 102400);  // 600 us missing: starts a new frame
  b.tick(102400 + params.lidar_batch_us);                    // which goes when it is old enough
  Frames got = frames_of(pc.bytes);
  ASSERT_EQ(got.headers.size(), 2u);
  uint16_t count = 0, dt = 0;
  ASSERT_TRUE(decode_lidar_header(got.payloads[0].data(), got.payloads[0].size(), &count, &dt));
  EXPECT_EQ(count, 6);
  EXPECT_EQ(got.headers[0].time_us, 100000u);  // the first sample of the first packet
  ASSERT_TRUE(decode_lidar_header(got.payloads[1].data(), got.payloads[1].size(), &count, &dt));
  EXPECT_EQ(count, 3);
  EXPECT_EQ(got.headers[1].time_us, 101800u);
}

namespace {
std::vector<uint8_t> discrete(uint32_t seq, uint8_t command) {
  uint8_t p[kMaxPayload];
  const size_t n = encode_discrete_command(p, sizeof p, command, nullptr);
  return frame(kMsgCommandDiscrete, seq, std::vector<uint8_t>(p, p + n));
}
std::vector<uint8_t> ping_frame(uint32_t seq) {
  uint8_t ping[8];
  encode_ping(ping, sizeof ping, PingMsg{1});
  return frame(kMsgPing, seq, std::vector<uint8_t>(ping, ping + 8));
}
}  // namespace

TEST(Bridge, OneClientDrivesTheOthersObserve) {
  Capture pc0, pc1, pc2, uno;
  Bridge b(default_bridge_params(), pc0, uno);
  b.set_pc_sink(1, pc1);
  b.set_pc_sink(2, pc2);
  b.on_pc_connected(0, 0, "10.0.0.2:5000");
  b.on_pc_connected(1, 0, "10.0.0.3:5001");
  b.on_pc_connected(2, 0, "10.0.0.4:5002");
  EXPECT_EQ(b.driver(), -1);
  auto p0 = ping_frame(1), p1 = ping_frame(1);
  b.on_pc_bytes(0, p0.data(), p0.size(), 100);  // both framed, client 2 stays on text
  b.on_pc_bytes(1, p1.data(), p1.size(), 100);
  pc0.bytes.clear();
  pc1.bytes.clear();
  // client 1 sends the first motion command: it drives
  auto go = discrete(2, kCommandForward);
  b.on_pc_bytes(1, go.data(), go.size(), 200);
  EXPECT_EQ(b.driver(), 1);
  EXPECT_TRUE(b.motion_active());
  // client 0's command is refused with "not driver" and never reaches the UNO
  const size_t uno_before = uno.bytes.size();
  auto left = discrete(3, kCommandLeft);
  b.on_pc_bytes(0, left.data(), left.size(), 300);
  EXPECT_EQ(uno.bytes.size(), uno_before);
  Frames f0 = frames_of(pc0.bytes);
  ASSERT_EQ(f0.headers.size(), 1u);
  EXPECT_EQ(f0.headers[0].type, kMsgCommandAck);
  CommandAckMsg ack;
  ASSERT_TRUE(decode_command_ack(f0.payloads[0].data(), f0.payloads[0].size(), &ack));
  EXPECT_EQ(ack.result, kAckNotDriver);
  EXPECT_EQ(ack.acked_seq, 3u);
  EXPECT_EQ(b.refused_commands(), 1u);
  // the stream goes to every client, each in its protocol
  pc0.bytes.clear();
  b.on_lidar_bytes(kPacket.data(), kPacket.size(), 1000);
  b.tick(20000);
  EXPECT_EQ(frames_of(pc0.bytes).headers.size(), frames_of(pc1.bytes).headers.size());
  EXPECT_GE(frames_of(pc0.bytes).headers.size(), 1u);
  EXPECT_EQ(pc2.text(), "3.23781,1000.00000,0.00000\n15.00000,0.00000,0.00000\n");
  // STATUS tells the observer it observes, the driver that it drives
  b.tick(1000000);
  bool saw0 = false, saw1 = false;
  for (int k = 0; k < 2; ++k) {
    Frames f = frames_of(k ? pc1.bytes : pc0.bytes);
    for (size_t i = 0; i < f.headers.size(); ++i) {
      if (f.headers[i].type != kMsgStatus) continue;
      StatusMsg s;
      ASSERT_TRUE(decode_status(f.payloads[i].data(), f.payloads[i].size(), &s));
      (k ? saw1 : saw0) = true;
      EXPECT_EQ(bool(s.flags & kStatusObserver), k == 0);
    }
  }
  EXPECT_TRUE(saw0 && saw1);
  // an observer's stop is obeyed (a stop always is)
  auto stop = discrete(4, kCommandStop);
  b.on_pc_bytes(0, stop.data(), stop.size(), 1100000);
  EXPECT_FALSE(b.motion_active());
  EXPECT_EQ(b.driver(), 1);
  // every slot taken: a fifth connection gets the BUSY line naming the driver
  b.on_pc_connected(3, 0, "10.0.0.5:5003");
  EXPECT_EQ(b.free_slot(), -1);
  char line[160];
  const std::string busy(line, b.busy_line(line, sizeof line));
  EXPECT_EQ(busy.rfind("BUSY robot held by 10.0.0.3:5001", 0), 0u) << busy;
  // the driver leaves: the motors stop, the next motion command's sender drives
  b.on_pc_bytes(1, go.data(), go.size(), 1200000);
  EXPECT_TRUE(b.motion_active());
  b.on_pc_disconnected(1, 1300000);
  EXPECT_FALSE(b.motion_active());
  EXPECT_EQ(b.driver(), -1);
  EXPECT_EQ(b.free_slot(), 1);
  auto go0 = discrete(5, kCommandForward);
  b.on_pc_bytes(0, go0.data(), go0.size(), 1400000);
  EXPECT_EQ(b.driver(), 0);
  EXPECT_TRUE(b.motion_active());
}
