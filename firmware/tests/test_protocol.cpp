// The framed protocol: byte layout, round trips of every message type, and a decoder that
// survives truncation, bad CRCs, oversized lengths and garbage without losing valid frames.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/crc32.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/sha256.hpp"

using namespace lidarmap_fw;

namespace {
using Bytes = std::vector<uint8_t>;

Bytes frame(uint8_t type, uint32_t seq, uint64_t t, const Bytes& payload) {
  Bytes out(payload.size() + kFrameOverhead);
  size_t n = encode_frame(out.data(), out.size(), type, seq, t, payload.data(), payload.size());
  EXPECT_EQ(n, out.size());
  return out;
}

struct Got {
  FrameHeader h;
  Bytes payload;
};
struct Collect : FrameSink {
  std::vector<Got> got;
  void on_frame(const FrameView& f) override { got.push_back({f.header, Bytes(f.payload, f.payload + f.header.length)}); }
};

template <size_t N = kMaxFrameSize>
std::vector<Got> decode_all(const Bytes& stream, FrameDecoderStats* stats = nullptr) {
  FrameDecoderWithBuffer<N> d;
  Collect c;
  d.feed(stream.data(), stream.size(), c);
  if (stats) *stats = d.stats();
  return c.got;
}

Bytes payload_of(size_t (*enc)(uint8_t*, size_t, const GyroMsg&), const GyroMsg& m) {
  Bytes p(64);
  p.resize(enc(p.data(), p.size(), m));
  return p;
}
}  // namespace

TEST(Frame, ByteLayout) {
  const Bytes payload = {0xDE, 0xAD};
  Bytes f = frame(kMsgGyro, 0x01020304, 0x1122334455667788ull, payload);
  const Bytes head = {0xEB, 0x90, 0x01, 0x02, 0x02, 0x00, 0x04, 0x03, 0x02, 0x01,
                      0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, 0xDE, 0xAD};
  ASSERT_EQ(f.size(), 24u);
  EXPECT_EQ(Bytes(f.begin(), f.begin() + 20), head);
  const uint32_t crc = crc32(head.data(), head.size());
  EXPECT_EQ(f[20], crc & 0xFF);
  EXPECT_EQ(f[23], crc >> 24);
}

TEST(Frame, EncodeRefusesOversizedPayloadAndSmallBuffer) {
  Bytes big(kMaxPayload + 1), out(kMaxFrameSize + 8);
  EXPECT_EQ(encode_frame(out.data(), out.size(), 1, 0, 0, big.data(), big.size()), 0u);
  EXPECT_EQ(encode_frame(out.data(), 10, 1, 0, 0, big.data(), 0), 0u);
  EXPECT_EQ(encode_frame(out.data(), out.size(), 1, 0, 0, big.data(), kMaxPayload), kMaxFrameSize);
}

TEST(Messages, LidarSamplesRoundTrip) {
  WireSample s[3] = {{angle_to_wire(0.0), distance_to_wire(1.0), 255, kSampleRevolutionStart},
                     {angle_to_wire(3.14159265358979), distance_to_wire(0.12345), 255, 0},
                     {angle_to_wire(-0.5), 0, 0, 0}};
  Bytes p(64);
  p.resize(encode_lidar_samples(p.data(), p.size(), s, 3, 200));
  ASSERT_EQ(p.size(), 4u + 18u);
  auto got = decode_all(frame(kMsgLidarSamples, 7, 1000, p));
  ASSERT_EQ(got.size(), 1u);
  uint16_t count = 0, dt = 0;
  ASSERT_TRUE(decode_lidar_header(got[0].payload.data(), got[0].payload.size(), &count, &dt));
  EXPECT_EQ(count, 3);
  EXPECT_EQ(dt, 200);
  const WireSample a = lidar_sample(got[0].payload.data(), 0), b = lidar_sample(got[0].payload.data(), 1),
                   c = lidar_sample(got[0].payload.data(), 2);
  EXPECT_EQ(a.angle, 0);
  EXPECT_EQ(a.distance, 4000);  // 1 m in 1/4 mm
  EXPECT_EQ(a.flags, kSampleRevolutionStart);
  EXPECT_NEAR(angle_from_wire(b.angle), 3.14159265358979, 2 * 3.1416 / 65536);
  EXPECT_EQ(b.distance, 494);  // 123.45 mm * 4 = 493.8
  EXPECT_NEAR(angle_from_wire(c.angle), 2 * 3.14159265358979 - 0.5, 2 * 3.1416 / 65536);
  EXPECT_EQ(c.quality, 0);
  // a length that disagrees with the count is refused
  EXPECT_FALSE(decode_lidar_header(p.data(), p.size() - 1, &count, &dt));
  EXPECT_EQ(distance_to_wire(100.0), 65535);  // saturates
  EXPECT_EQ(distance_to_wire(-1.0), 0);
}

TEST(Messages, EveryOtherTypeRoundTrips) {
  GyroMsg g{-0.25f, 6.0f};
  GyroMsg g2{};
  Bytes p = payload_of(encode_gyro, g);
  ASSERT_TRUE(decode_gyro(p.data(), p.size(), &g2));
  EXPECT_EQ(g2.rate, -0.25f);
  EXPECT_EQ(g2.yaw, 6.0f);
  EXPECT_FALSE(decode_gyro(p.data(), 7, &g2));

  EncodersMsg e{-5, 123456, -60.5f, 120.0f}, e2{};
  Bytes pe(16);
  ASSERT_EQ(encode_encoders(pe.data(), pe.size(), e), 16u);
  ASSERT_TRUE(decode_encoders(pe.data(), pe.size(), &e2));
  EXPECT_EQ(e2.left_ticks, -5);
  EXPECT_EQ(e2.right_ticks, 123456);
  EXPECT_EQ(e2.left_rpm, -60.5f);

  StatusMsg s{3, kStatusWatchdogTripped | kStatusKeyRequired, 812, 1, 2, 3, 4}, s2{};
  Bytes ps(20);
  ASSERT_EQ(encode_status(ps.data(), ps.size(), s), 20u);
  ASSERT_TRUE(decode_status(ps.data(), ps.size(), &s2));
  EXPECT_EQ(s2.command, 3);
  EXPECT_EQ(s2.flags, kStatusWatchdogTripped | kStatusKeyRequired);
  EXPECT_EQ(s2.scan_rate_centihz, 812);
  EXPECT_EQ(s2.auth_failures, 4u);

  Bytes pc(64);
  DiscreteCommandMsg d{};
  ASSERT_EQ(encode_discrete_command(pc.data(), pc.size(), 4, nullptr), 1u);
  ASSERT_TRUE(decode_discrete_command(pc.data(), 1, &d));
  EXPECT_EQ(d.command, 4);
  EXPECT_EQ(d.tag, nullptr);
  EXPECT_EQ(encode_discrete_command(pc.data(), pc.size(), 5, nullptr), 0u);
  uint8_t tag[32];
  for (int i = 0; i < 32; ++i) tag[i] = static_cast<uint8_t>(i);
  ASSERT_EQ(encode_discrete_command(pc.data(), pc.size(), 1, tag), 33u);
  ASSERT_TRUE(decode_discrete_command(pc.data(), 33, &d));
  ASSERT_NE(d.tag, nullptr);
  EXPECT_EQ(std::memcmp(d.tag, tag, 32), 0);
  EXPECT_FALSE(decode_discrete_command(pc.data(), 2, &d));
  pc[0] = 9;
  EXPECT_FALSE(decode_discrete_command(pc.data(), 1, &d));

  VelocityCommandMsg v{};
  ASSERT_EQ(encode_velocity_command(pc.data(), pc.size(), 0.3f, -1.5f, tag), 40u);
  ASSERT_TRUE(decode_velocity_command(pc.data(), 40, &v));
  EXPECT_EQ(v.v, 0.3f);
  EXPECT_EQ(v.omega, -1.5f);
  EXPECT_EQ(encode_velocity_command(pc.data(), pc.size(), NAN, 0.0f, nullptr), 0u);

  HeartbeatMsg h{};
  ASSERT_EQ(encode_heartbeat(pc.data(), pc.size(), nullptr), 0u);
  EXPECT_TRUE(decode_heartbeat(pc.data(), 0, &h));
  EXPECT_FALSE(decode_heartbeat(pc.data(), 5, &h));

  CommandAckMsg a{99, kMsgCommandVelocity, kAckReplay}, a2{};
  ASSERT_EQ(encode_command_ack(pc.data(), pc.size(), a), 6u);
  ASSERT_TRUE(decode_command_ack(pc.data(), 6, &a2));
  EXPECT_EQ(a2.acked_seq, 99u);
  EXPECT_EQ(a2.acked_type, kMsgCommandVelocity);
  EXPECT_EQ(a2.result, kAckReplay);

  PingMsg pi{0xFFFFFFFFFFull}, pi2{};
  ASSERT_EQ(encode_ping(pc.data(), pc.size(), pi), 8u);
  ASSERT_TRUE(decode_ping(pc.data(), 8, &pi2));
  EXPECT_EQ(pi2.host_send_us, 0xFFFFFFFFFFull);
  PongMsg po{1, 2}, po2{};
  ASSERT_EQ(encode_pong(pc.data(), pc.size(), po), 16u);
  ASSERT_TRUE(decode_pong(pc.data(), 16, &po2));
  EXPECT_EQ(po2.host_send_us, 1u);
  EXPECT_EQ(po2.robot_receive_us, 2u);
}

// The payload sizes PROTOCOL.md's table of messages gives, and the fields' wire order, as
// the message table (messages.hpp) generates them.
TEST(MessageTable, SizesAndOrderAreTheDocumented) {
  EXPECT_EQ(kLidarSamplesFieldsSize, 4u);
  EXPECT_EQ(kWireSampleSize, 6u);
  EXPECT_EQ(kMaxSamplesPerBatch, 170u);
  EXPECT_EQ(kGyroFieldsSize, 8u);
  EXPECT_EQ(kEncodersFieldsSize, 16u);
  EXPECT_EQ(kStatusFieldsSize, 20u);
  EXPECT_EQ(kDiscreteCommandFieldsSize, 1u);
  EXPECT_EQ(kVelocityCommandFieldsSize, 8u);
  EXPECT_EQ(kCommandAckFieldsSize, 6u);
  EXPECT_EQ(kHeartbeatFieldsSize, 0u);
  EXPECT_EQ(kPingFieldsSize, 8u);
  EXPECT_EQ(kPongFieldsSize, 16u);
  EXPECT_EQ(command_body_size(kMsgCommandVelocity), 8u);
  EXPECT_EQ(command_body_size(kMsgGyro), 0u);
  EXPECT_TRUE(is_command(kMsgHeartbeat) && is_command(kMsgCommandDiscrete) && is_command(kMsgCommandVelocity));
  EXPECT_FALSE(is_command(kMsgCommandAck) || is_command(kMsgPing) || is_command(0x7F));
  EXPECT_EQ(kMaxDiscreteCommand, kCommandRight);
  EXPECT_EQ(kAckResultCount, kAckNotDriver + 1);

  StatusMsg s{0x11, 0x22, 0x4433, 0x88776655u, 1, 2, 3};
  Bytes p(kStatusFieldsSize);
  ASSERT_EQ(encode_status(p.data(), p.size(), s), kStatusFieldsSize);
  EXPECT_EQ(Bytes(p.begin(), p.begin() + 8), (Bytes{0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}));
  EncodersMsg e{-2, 3, 1.0f, -2.0f};
  Bytes pe(kEncodersFieldsSize);
  ASSERT_EQ(encode_encoders(pe.data(), pe.size(), e), kEncodersFieldsSize);
  EXPECT_EQ(Bytes(pe.begin(), pe.begin() + 8), (Bytes{0xFE, 0xFF, 0xFF, 0xFF, 3, 0, 0, 0}));
  EXPECT_EQ(Bytes(pe.begin() + 8, pe.end()), (Bytes{0, 0, 0x80, 0x3F, 0, 0, 0, 0xC0}));
}

// Each field's range is checked once, from the table: encoders refuse what decoders reject.
TEST(MessageTable, EncodersRefuseWhatDecodersReject) {
  Bytes p(64);
  EXPECT_EQ(encode_gyro(p.data(), p.size(), GyroMsg{NAN, 0.0f}), 0u);
  EXPECT_EQ(encode_encoders(p.data(), p.size(), EncodersMsg{0, 0, 0.0f, INFINITY}), 0u);
  EXPECT_EQ(encode_command_ack(p.data(), p.size(), CommandAckMsg{1, kMsgPing, kAckResultCount}), 0u);
  ASSERT_EQ(encode_command_ack(p.data(), p.size(), CommandAckMsg{1, kMsgPing, kAckNotDriver}), 6u);
  CommandAckMsg a{};
  EXPECT_TRUE(decode_command_ack(p.data(), 6, &a));
  p[5] = kAckResultCount;
  EXPECT_FALSE(decode_command_ack(p.data(), 6, &a));
  const uint32_t nan_bits = 0x7FC00000u;
  Bytes g(8, 0);
  std::memcpy(g.data() + 4, &nan_bits, 4);  // little-endian host
  GyroMsg gm{};
  EXPECT_FALSE(decode_gyro(g.data(), g.size(), &gm));
  WireSample s[2] = {{1, 2, 3, 4}, {5, 6, 7, 8}};
  LidarSamplesMsg too_many = {static_cast<uint16_t>(kMaxSamplesPerBatch + 1), 200};
  EXPECT_EQ(encode_lidar_samples(p.data(), p.size(), too_many, s), 0u);
}

TEST(FrameDecoder, HeaderFieldsSurvive) {
  auto got = decode_all(frame(kMsgPing, 0xFFFFFFFFu, 0xFFFFFFFFFFFFFFFFull, Bytes(8, 1)));
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].h.version, kProtocolVersion);
  EXPECT_EQ(got[0].h.type, kMsgPing);
  EXPECT_EQ(got[0].h.seq, 0xFFFFFFFFu);
  EXPECT_EQ(got[0].h.time_us, 0xFFFFFFFFFFFFFFFFull);
}

TEST(FrameDecoder, TruncatedFrameWaitsThenCompletes) {
  Bytes f = frame(kMsgHeartbeat, 1, 2, {});
  FrameDecoderWithBuffer<kMaxFrameSize> d;
  Collect c;
  d.feed(f.data(), f.size() - 1, c);
  EXPECT_TRUE(c.got.empty());
  d.feed(&f.back(), 1, c);
  EXPECT_EQ(c.got.size(), 1u);
}

TEST(FrameDecoder, BadCrcRejectedNextFrameKept) {
  Bytes bad = frame(kMsgGyro, 1, 2, Bytes(8, 0x11));
  bad[20] ^= 0x40;
  Bytes good = frame(kMsgGyro, 2, 3, Bytes(8, 0x22));
  Bytes stream = bad;
  stream.insert(stream.end(), good.begin(), good.end());
  FrameDecoderStats st{};
  auto got = decode_all(stream, &st);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].h.seq, 2u);
  EXPECT_EQ(st.crc_errors, 1u);
  EXPECT_EQ(st.dropped_bytes, bad.size());
}

TEST(FrameDecoder, OversizedLengthRejectedAndResynchronised) {
  Bytes bogus = {0xEB, 0x90, 0x01, 0x01, 0xFF, 0xFF};  // length 65535
  Bytes good = frame(kMsgHeartbeat, 5, 6, {});
  Bytes stream = bogus;
  stream.insert(stream.end(), good.begin(), good.end());
  FrameDecoderStats st{};
  auto got = decode_all(stream, &st);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(st.oversized, 1u);
  EXPECT_EQ(st.dropped_bytes, bogus.size());
}

TEST(FrameDecoder, SmallBufferRejectsLongFramesButKeepsShortOnes) {
  Bytes lidar = frame(kMsgLidarSamples, 1, 1, Bytes(100, 0));
  Bytes cmd = frame(kMsgCommandDiscrete, 2, 2, {1});
  Bytes stream = lidar;
  stream.insert(stream.end(), cmd.begin(), cmd.end());
  FrameDecoderStats st{};
  auto got = decode_all<64>(stream, &st);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].h.type, kMsgCommandDiscrete);
  EXPECT_GE(st.oversized, 1u);
}

TEST(FrameDecoder, GarbageBetweenFramesAndRandomChunks) {
  std::mt19937 rng(42);
  Bytes stream;
  std::vector<uint32_t> sent;
  size_t garbage = 0;
  for (uint32_t i = 0; i < 200; ++i) {
    // garbage that contains sync bytes and false headers
    const size_t n = rng() % 12;
    for (size_t k = 0; k < n; ++k) stream.push_back(k % 3 == 0 ? 0xEB : static_cast<uint8_t>(rng()));
    garbage += n;
    Bytes p(rng() % 40);
    for (auto& b : p) b = static_cast<uint8_t>(rng());
    Bytes f = frame(kMsgStatus, i, i * 10ull, p);
    stream.insert(stream.end(), f.begin(), f.end());
    sent.push_back(i);
  }
  FrameDecoderWithBuffer<kMaxFrameSize> d;
  Collect c;
  for (size_t pos = 0; pos < stream.size();) {
    const size_t n = std::min<size_t>(1 + rng() % 50, stream.size() - pos);
    d.feed(stream.data() + pos, n, c);
    pos += n;
  }
  // A false header can only hold back real frames until its CRC fails: none is lost, unless
  // garbage happened to form a whole valid frame (impossible to 2^-32 here).
  ASSERT_EQ(c.got.size(), sent.size());
  for (size_t i = 0; i < sent.size(); ++i) EXPECT_EQ(c.got[i].h.seq, sent[i]);
  EXPECT_EQ(d.stats().dropped_bytes, garbage);
}

TEST(FrameDecoder, OtherVersionSkippedWhole) {
  Bytes f = frame(kMsgHeartbeat, 1, 1, {});
  f[2] = 2;
  const uint32_t crc = crc32(f.data(), f.size() - 4);
  for (int i = 0; i < 4; ++i) f[f.size() - 4 + i] = static_cast<uint8_t>(crc >> (8 * i));
  FrameDecoderStats st{};
  EXPECT_TRUE(decode_all(f, &st).empty());
  EXPECT_EQ(st.bad_version, 1u);
  EXPECT_EQ(st.dropped_bytes, f.size());
}

// ---------------------------------------------------------------- authentication
namespace {
FrameView view_of(const Bytes& f) {
  FrameView v{};
  v.header.version = f[2];
  v.header.type = f[3];
  v.header.length = static_cast<uint16_t>(f[4] | (f[5] << 8));
  v.header.seq = static_cast<uint32_t>(f[6] | (f[7] << 8) | (f[8] << 16) | (static_cast<uint32_t>(f[9]) << 24));
  v.payload = f.data() + kFrameHeaderSize;
  v.bytes = f.data();
  v.size = f.size();
  return v;
}
Bytes signed_discrete(const Bytes& key, uint32_t seq, uint8_t cmd) {
  uint8_t tag[32];
  command_tag(key.data(), key.size(), seq, kMsgCommandDiscrete, &cmd, 1, tag);
  Bytes p(33);
  encode_discrete_command(p.data(), p.size(), cmd, tag);
  return frame(kMsgCommandDiscrete, seq, 0, p);
}
}  // namespace

TEST(Auth, TagIsHmacOverSeqTypeBody) {
  const Bytes key = {'k', 'e', 'y'};
  uint8_t tag[32], ref[32];
  const uint8_t body[1] = {3};
  command_tag(key.data(), key.size(), 0x0A0B0C0D, kMsgCommandDiscrete, body, 1, tag);
  const uint8_t msg[6] = {0x0D, 0x0C, 0x0B, 0x0A, kMsgCommandDiscrete, 3};
  hmac_sha256(key.data(), key.size(), msg, sizeof msg, ref);
  EXPECT_EQ(std::memcmp(tag, ref, 32), 0);
}

TEST(Auth, GuardAcceptsValidRejectsForgedAndReplayed) {
  const Bytes key = {1, 2, 3, 4, 5, 6, 7, 8};
  CommandGuard g;
  // open robot: a command without a tag is fine
  Bytes plain = frame(kMsgCommandDiscrete, 1, 0, {1});
  EXPECT_EQ(g.check(view_of(plain)), kAckAccepted);
  ASSERT_TRUE(g.set_key(key.data(), key.size()));
  EXPECT_FALSE(g.set_key(key.data(), 0));
  EXPECT_EQ(g.check(view_of(plain)), kAckMissingTag);
  Bytes ok = signed_discrete(key, 10, 1);
  EXPECT_EQ(g.check(view_of(ok)), kAckAccepted);
  EXPECT_EQ(g.check(view_of(ok)), kAckReplay);                              // same seq again
  EXPECT_EQ(g.check(view_of(signed_discrete(key, 9, 1))), kAckReplay);      // older seq
  EXPECT_EQ(g.check(view_of(signed_discrete(key, 11, 2))), kAckAccepted);
  Bytes wrong_key = signed_discrete({9, 9, 9}, 12, 1);
  EXPECT_EQ(g.check(view_of(wrong_key)), kAckBadTag);
  Bytes tampered = signed_discrete(key, 13, 1);
  tampered[kFrameHeaderSize] = 2;  // body changed after signing
  EXPECT_EQ(g.check(view_of(tampered)), kAckBadTag);
  Bytes reseq = signed_discrete(key, 14, 1);
  reseq[6] = 15;  // sequence number changed after signing
  EXPECT_EQ(g.check(view_of(reseq)), kAckBadTag);
  EXPECT_EQ(g.failures(), 6u);
}
