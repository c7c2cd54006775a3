#include "lidarmap_fw/bridge.hpp"

#include <stdio.h>
#include <string.h>

#include "lidarmap_fw/angles.hpp"

namespace lidarmap_fw {

BridgeParams default_bridge_params() {
  BridgeParams p;
  p.text_max_distance_mm = 1000.0;
  p.sample_interval_us = 200;
  p.watchdog_us = 500000;
  p.gyro_period_us = 20000;
  p.status_period_us = 1000000;
  p.gyro_calibration_samples = mpu6050::kCalibrationSamples;
  p.lidar_batch_samples = 1;
  p.lidar_batch_us = 10000;
  return p;
}

Bridge::Bridge(const BridgeParams& params, ByteSink& pc, ByteSink& uno)
    : p_(params),
      uno_(uno),
      driver_(-1),
      last_commander_(kMaxPcClients),
      refused_commands_(0),
      calibrator_(params.gyro_calibration_samples),
      watchdog_(params.watchdog_us),
      now_us_(0),
      seq_(0),
      motion_active_(false),
      command_(0),
      watchdog_trips_(0),
      tripped_(false),
      scan_rate_centihz_(0),
      last_packet_us_(0),
      have_packet_(false),
      last_gyro_frame_us_(0),
      last_status_us_(0),
      text_commands_(0),
      pings_(0),
      batch_n_(0),
      batch_t_(0),
      batch_since_us_(0) {
  for (size_t i = 0; i < kMaxPcClients; ++i) {
    clients_[i].frames.self = this;
    clients_[i].frames.client = i;
  }
  clients_[0].sink = &pc;
}

void Bridge::set_pc_sink(size_t client, ByteSink& sink) {
  if (client < kMaxPcClients) clients_[client].sink = &sink;
}

int Bridge::free_slot() const {
  for (size_t i = 0; i < kMaxPcClients; ++i)
    if (!clients_[i].connected && clients_[i].sink) return static_cast<int>(i);
  return -1;
}

size_t Bridge::busy_line(char* out, size_t cap) const {
  const char* who = driver_ >= 0 && clients_[driver_].name[0] ? clients_[driver_].name : "another client";
  const int n = snprintf(out, cap, "BUSY robot held by %s (%u clients connected, no free slot)\r\n",
                         driver_ >= 0 ? who : "its observers", static_cast<unsigned>(kMaxPcClients));
  return n < 0 ? 0 : (static_cast<size_t>(n) < cap ? static_cast<size_t>(n) : cap - 1);
}

bool Bridge::any_framed() const {
  for (size_t i = 0; i < kMaxPcClients; ++i)
    if (clients_[i].connected && clients_[i].framed) return true;
  return false;
}

void Bridge::write_framed(const uint8_t* frame, size_t size, size_t client) {
  for (size_t i = 0; i < kMaxPcClients; ++i) {
    Client& c = clients_[i];
    if (c.connected && c.framed && c.sink && (client == kMaxPcClients || client == i)) c.sink->write(frame, size);
  }
}

void Bridge::send_pc(uint8_t type, const uint8_t* payload, size_t n, size_t client) {
  const size_t size = encode_frame(frame_, sizeof frame_, type, seq_++, clock_.extend(now_us_), payload, n);
  if (size) write_framed(frame_, size, client);
}

void Bridge::stop_uno() {
  static const uint8_t kStop[3] = {'0', '\r', '\n'};  // a stop is obeyed with or without a key
  uno_.write(kStop, sizeof kStop);
  motion(false, kCommandStop);
}

void Bridge::motion(bool moving, uint8_t command) {
  motion_active_ = moving;
  command_ = command;
  if (moving) tripped_ = false;
}

void Bridge::on_pc_connected(size_t client, uint32_t now_us, const char* name) {
  if (client >= kMaxPcClients) return;
  now_us_ = now_us;
  Client& c = clients_[client];
  c.connected = true;
  c.framed = false;
  c.input.reset();  // a partial line or frame of the previous client must not swallow this one's bytes
  c.name[0] = 0;
  if (name) {
    strncpy(c.name, name, sizeof c.name - 1);
    c.name[sizeof c.name - 1] = 0;
  }
  if (!any_framed()) batch_n_ = 0;
}

void Bridge::on_pc_disconnected(size_t client, uint32_t now_us) {
  if (client >= kMaxPcClients) return;
  now_us_ = now_us;
  clients_[client].connected = false;
  clients_[client].framed = false;
  if (driver_ == static_cast<int>(client)) {
    driver_ = -1;  // the next client to send a motion command drives
    if (motion_active_) stop_uno();
  }
}

// A motion command or heartbeat from `client`: the driver's go on; from nobody's turn, the
// sender becomes the driver; an observer's are refused, except a stop (always obeyed).
bool Bridge::may_drive(size_t client, bool stop) {
  if (driver_ < 0 && !stop) driver_ = static_cast<int>(client);
  return driver_ == static_cast<int>(client) || stop;
}

void Bridge::on_pc_bytes(size_t client, const uint8_t* data, size_t n, uint32_t now_us) {
  if (client >= kMaxPcClients) return;
  now_us_ = now_us;
  Client& cl = clients_[client];
  cl.connected = true;  // bytes from a client say it is there (the first version's callers connect implicitly)
  for (size_t i = 0; i < n; ++i) {
    if (cl.input.push(data[i]) != LineCommandParser::kCommand) continue;
    // a text command line, forwarded as the original program does (println: "N\r\n")
    const uint8_t c = cl.input.lines().command();
    ++text_commands_;
    if (!may_drive(client, c == kCommandStop)) {
      ++refused_commands_;
      continue;
    }
    const uint8_t line[3] = {static_cast<uint8_t>('0' + c), '\r', '\n'};
    uno_.write(line, sizeof line);
    motion(c != kCommandStop, c);
    watchdog_.feed(now_us);
  }
}

void Bridge::refuse(size_t client, const FrameView& f) {
  ++refused_commands_;
  CommandAckMsg a;
  a.acked_seq = f.header.seq;
  a.acked_type = f.header.type;
  a.result = kAckNotDriver;
  uint8_t payload[8];
  send_pc(kMsgCommandAck, payload, encode_command_ack(payload, sizeof payload, a), client);
}

void Bridge::on_motion_frame(size_t client, const FrameView& f) {
  DiscreteCommandMsg d;
  VelocityCommandMsg v;
  bool stop = false;
  if (f.header.type == kMsgCommandDiscrete && decode_discrete_command(f.payload, f.header.length, &d)) {
    stop = d.command == kCommandStop;
  } else if (f.header.type == kMsgCommandVelocity && decode_velocity_command(f.payload, f.header.length, &v)) {
    stop = v.v == 0.0f && v.omega == 0.0f;
  }
  if (!may_drive(client, stop)) {
    refuse(client, f);
    return;
  }
  uno_.write(f.bytes, f.size);  // the UNO checks the key and acknowledges
  last_commander_ = client;
  if (f.header.type == kMsgCommandDiscrete && decode_discrete_command(f.payload, f.header.length, &d)) {
    watchdog_.feed(now_us_);
    motion(d.command != kCommandStop, d.command);
  } else if (f.header.type == kMsgCommandVelocity && decode_velocity_command(f.payload, f.header.length, &v)) {
    watchdog_.feed(now_us_);
    const bool moving = v.v != 0.0f || v.omega != 0.0f;
    motion(moving, moving ? 0xFF : kCommandStop);
  } else if (f.header.type == kMsgHeartbeat) {
    watchdog_.feed(now_us_);
  }
}

void Bridge::on_pc_frame(size_t client, const FrameView& f) {
  clients_[client].framed = true;
  switch (f.header.type) {
    case kMsgCommandDiscrete:
    case kMsgCommandVelocity:
    case kMsgHeartbeat:
      on_motion_frame(client, f);
      break;
    case kMsgPing: {
      PingMsg ping;
      if (!decode_ping(f.payload, f.header.length, &ping)) break;
      ++pings_;
      PongMsg pong;
      pong.host_send_us = ping.host_send_us;
      pong.robot_receive_us = clock_.extend(now_us_);
      uint8_t payload[16];
      send_pc(kMsgPong, payload, encode_pong(payload, sizeof payload, pong), client);
      break;
    }
    default:
      break;
  }
}

void Bridge::on_uno_bytes(const uint8_t* data, size_t n, uint32_t now_us) {
  now_us_ = now_us;
  uno_decoder_.feed(data, n, *this);
}

// UNO frames (acks, encoders) go to the PC re-stamped with the ESP32's sequence and clock,
// the one clock the PC synchronises to: an acknowledgement to the client whose command it
// answers, the rest to every framed client.
void Bridge::on_frame(const FrameView& f) {
  if (f.header.type == kMsgCommandAck) {
    if (last_commander_ < kMaxPcClients) send_pc(f.header.type, f.payload, f.header.length, last_commander_);
    return;
  }
  send_pc(f.header.type, f.payload, f.header.length);
}

void Bridge::on_lidar_bytes(const uint8_t* data, size_t n, uint32_t now_us) {
  now_us_ = now_us;
  x4_.feed(data, n, *this);
}

void Bridge::on_packet(const X4Packet& p) {
  last_packet_us_ = now_us_;
  have_packet_ = true;
  if (p.zero() && p.scan_frequency_decihertz() > 0) scan_rate_centihz_ = static_cast<uint16_t>(p.scan_frequency_decihertz() * 10u);
  char line[64];
  for (size_t i = 0; i < p.count(); ++i) {
    if (p.distance_mm(i) > p_.text_max_distance_mm) continue;
    size_t len = 0;
    for (size_t k = 0; k < kMaxPcClients; ++k) {
      Client& c = clients_[k];
      if (!c.connected || c.framed || !c.sink) continue;
      if (!len) len = format_text_sample(line, sizeof line, p.angle_deg(i), p.distance_mm(i), gyro_.yaw_deg());
      c.sink->write(reinterpret_cast<const uint8_t*>(line), len);
    }
  }
  if (!any_framed()) return;
  // Samples go out in LIDAR_SAMPLES frames, stamped with their first sample's time (a packet
  // arrives after its samples were taken). With lidar_batch_samples = 1 (the default) each X4
  // packet is one frame; a larger value gathers contiguous packets into frames of at least
  // that many samples (flushed after lidar_batch_us, and at a gap in time).
  const uint64_t first = clock_.extend(now_us_) - static_cast<uint64_t>(p.count()) * p_.sample_interval_us;
  if (batch_n_ > 0) {
    const uint64_t expected = batch_t_ + static_cast<uint64_t>(batch_n_) * p_.sample_interval_us;
    const uint64_t gap = first > expected ? first - expected : expected - first;
    if (2 * gap > p_.sample_interval_us) flush_lidar();
  }
  for (size_t i = 0; i < p.count(); ++i) {
    if (batch_n_ == kMaxSamplesPerBatch) flush_lidar();
    if (batch_n_ == 0) {
      batch_t_ = first + static_cast<uint64_t>(i) * p_.sample_interval_us;
      batch_since_us_ = now_us_;
    }
    WireSample& w = batch_[batch_n_++];
    w.angle = angle_to_wire(p.angle_deg(i) / kDegreesPerRadian);
    w.distance = p.distance_quarter_mm(i);  // the X4's own unit
    w.quality = w.distance ? 255 : 0;
    w.flags = p.zero() && i == 0 ? kSampleRevolutionStart : 0;
  }
  if (batch_n_ >= p_.lidar_batch_samples) flush_lidar();
}

void Bridge::flush_lidar() {
  if (batch_n_ == 0) return;
  uint8_t payload[kLidarBatchHeaderSize + kWireSampleSize * kMaxSamplesPerBatch];
  const size_t len = encode_lidar_samples(payload, sizeof payload, batch_, batch_n_, p_.sample_interval_us);
  const size_t size = encode_frame(frame_, sizeof frame_, kMsgLidarSamples, seq_++, batch_t_, payload, len);
  if (size) write_framed(frame_, size, kMaxPcClients);
  batch_n_ = 0;
}

void Bridge::on_gyro_raw(int16_t raw, uint32_t now_us) {
  now_us_ = now_us;
  if (!calibrator_.done()) {
    calibrator_.add(raw);
    if (calibrator_.done()) gyro_.set_bias(calibrator_.bias_dps());
    return;
  }
  gyro_.update(raw, now_us);
}

void Bridge::tick(uint32_t now_us) {
  now_us_ = now_us;
  clock_.extend(now_us);
  if (motion_active_ && watchdog_.expired(now_us)) {
    stop_uno();
    ++watchdog_trips_;
    tripped_ = true;
  }
  if (!any_framed()) return;
  if (batch_n_ > 0 && now_us - batch_since_us_ >= p_.lidar_batch_us) flush_lidar();
  if (now_us - last_gyro_frame_us_ >= p_.gyro_period_us && calibrator_.done()) {
    last_gyro_frame_us_ = now_us;
    GyroMsg g;
    g.rate = static_cast<float>(gyro_.rate_dps() / kDegreesPerRadian);
    g.yaw = static_cast<float>(gyro_.yaw_deg() / kDegreesPerRadian);
    uint8_t payload[8];
    send_pc(kMsgGyro, payload, encode_gyro(payload, sizeof payload, g));
  }
  if (now_us - last_status_us_ >= p_.status_period_us) {
    last_status_us_ = now_us;
    StatusMsg s;
    s.command = command_;
    s.flags = static_cast<uint8_t>((tripped_ ? kStatusWatchdogTripped : 0) |
                                   (have_packet_ && now_us - last_packet_us_ < 1000000 ? kStatusLidarOk : 0) |
                                   (calibrator_.done() ? kStatusGyroOk : kStatusGyroCalibrating));
    s.scan_rate_centihz = scan_rate_centihz_;
    s.auth_failures = 0;  // the UNO checks the key; its acks report failures
    const uint8_t flags = s.flags;
    for (size_t k = 0; k < kMaxPcClients; ++k) {  // each client its own receive counters
      const Client& c = clients_[k];
      if (!c.connected || !c.framed) continue;
      s.flags = static_cast<uint8_t>(flags | (driver_ >= 0 && driver_ != static_cast<int>(k) ? kStatusObserver : 0));
      s.rx_frames = c.decoder.stats().frames;
      s.rx_crc_errors = c.decoder.stats().crc_errors;
      s.rx_dropped_bytes = c.decoder.stats().dropped_bytes;
      uint8_t payload[20];
      send_pc(kMsgStatus, payload, encode_status(payload, sizeof payload, s), k);
    }
  }
}

}  // namespace lidarmap_fw
