#pragma once
// The ESP32's whole behaviour, host-testable: the X4 and the gyro in, the PCs (TCP) and the UNO
// (UART) on either side. It speaks the thesis's text protocol to a client until that client
// sends a valid frame, then lidarmap's framed protocol on that connection (PROTOCOL.md, "Which
// protocol"). Up to kMaxPcClients clients at once: one drives (the first to send a motion
// command while nobody drives), the others observe -- they get the stream, their motion
// commands and heartbeats are refused (COMMAND_ACK "not driver"; a stop is obeyed from
// anyone). A client beyond the last slot is refused with busy_line() (PROTOCOL.md, "Several
// clients").
#include <stddef.h>
#include <stdint.h>

#include "lidarmap_fw/gyro.hpp"
#include "lidarmap_fw/motor.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/robot.hpp"
#include "lidarmap_fw/text.hpp"
#include "lidarmap_fw/x4.hpp"

namespace lidarmap_fw {

struct BridgeParams {
  double text_max_distance_mm;  // text mode sends samples up to this distance (thesis: 1000)
  uint16_t sample_interval_us;  // X4: 5000 samples/s
  uint32_t watchdog_us;         // no command or heartbeat from the PC: stop the UNO (500 ms)
  uint32_t gyro_period_us;      // GYRO frames
  uint32_t status_period_us;    // STATUS frames
  uint16_t gyro_calibration_samples;  // readings averaged into the gyro bias at start-up (5000)
  uint16_t lidar_batch_samples;  // a LIDAR_SAMPLES frame goes once it holds this many (1: one per X4 packet)
  uint32_t lidar_batch_us;       // ... or once its first packet is this old
};
BridgeParams default_bridge_params();

const size_t kMaxPcClients = 4;
const size_t kMaxClientName = 48;  // bytes of a client's name (its address), NUL included

class Bridge : private X4Sink, private FrameSink {
 public:
  // `pc` is client 0's output; set_pc_sink() gives the others theirs.
  Bridge(const BridgeParams& params, ByteSink& pc, ByteSink& uno);
  void set_pc_sink(size_t client, ByteSink& sink);
  // A new connection in slot `client` (0..kMaxPcClients-1) starts in text mode; `name` (its
  // address, may be null) is what busy_line() tells. A lost driver stops the motors.
  void on_pc_connected(size_t client, uint32_t now_us, const char* name = nullptr);
  void on_pc_disconnected(size_t client, uint32_t now_us);
  void on_pc_bytes(size_t client, const uint8_t* data, size_t n, uint32_t now_us);
  // The single-client calls of the first version: client 0.
  void on_pc_connected(uint32_t now_us) { on_pc_connected(0, now_us); }
  void on_pc_disconnected(uint32_t now_us) { on_pc_disconnected(0, now_us); }
  void on_pc_bytes(const uint8_t* data, size_t n, uint32_t now_us) { on_pc_bytes(0, data, n, now_us); }
  // A free slot for a new connection, or -1 when every one is taken.
  int free_slot() const;
  // The line a client gets when no slot is free ("BUSY ...\r\n", naming the driver); its length.
  size_t busy_line(char* out, size_t cap) const;
  // The client that drives (-1: nobody does).
  int driver() const { return driver_; }
  bool connected(size_t client) const { return client < kMaxPcClients && clients_[client].connected; }
  void on_uno_bytes(const uint8_t* data, size_t n, uint32_t now_us);
  void on_lidar_bytes(const uint8_t* data, size_t n, uint32_t now_us);
  // One GYRO_ZOUT reading: the first 5000 calibrate the bias, the rest integrate the yaw.
  void on_gyro_raw(int16_t raw, uint32_t now_us);
  void tick(uint32_t now_us);

  bool framed() const { return clients_[0].framed; }
  bool framed(size_t client) const { return client < kMaxPcClients && clients_[client].framed; }
  uint32_t refused_commands() const { return refused_commands_; }
  bool motion_active() const { return motion_active_; }
  uint32_t watchdog_trips() const { return watchdog_trips_; }
  const GyroIntegrator& gyro() const { return gyro_; }
  const X4Decoder& lidar() const { return x4_; }
  const FrameDecoderStats& pc_frame_stats() const { return clients_[0].decoder.stats(); }
  uint32_t pc_text_commands() const { return text_commands_; }
  uint32_t pings() const { return pings_; }

 private:
  struct PcFrames : FrameSink {
    Bridge* self;
    size_t client;
    void on_frame(const FrameView& f) { self->on_pc_frame(client, f); }
  };
  struct Client {
    Client() : input(decoder, frames) {}
    ByteSink* sink = nullptr;
    bool connected = false;
    bool framed = false;
    FrameDecoderWithBuffer<128> decoder;
    PcFrames frames;
    CommandInput input;
    char name[kMaxClientName] = {0};
  };
  void on_packet(const X4Packet& p);
  void on_frame(const FrameView& f);  // from the UNO
  void on_pc_frame(size_t client, const FrameView& f);
  void on_motion_frame(size_t client, const FrameView& f);
  bool may_drive(size_t client, bool stop);
  void refuse(size_t client, const FrameView& f);
  // A frame to one client (client < kMaxPcClients) or to every framed client (kMaxPcClients).
  void send_pc(uint8_t type, const uint8_t* payload, size_t n, size_t client = kMaxPcClients);
  void write_framed(const uint8_t* frame, size_t size, size_t client);
  bool any_framed() const;
  void stop_uno();
  void motion(bool moving, uint8_t command);
  void flush_lidar();

  BridgeParams p_;
  ByteSink& uno_;
  X4Decoder x4_;
  Client clients_[kMaxPcClients];
  FrameDecoderWithBuffer<64> uno_decoder_;
  int driver_;
  size_t last_commander_;  // the client whose command went to the UNO last (its acks go back to it)
  uint32_t refused_commands_;
  GyroCalibrator calibrator_;
  GyroIntegrator gyro_;
  Watchdog watchdog_;
  Clock64 clock_;
  uint32_t now_us_;
  uint32_t seq_;
  bool motion_active_;
  uint8_t command_;
  uint32_t watchdog_trips_;
  bool tripped_;  // the watchdog stopped the motors since the last motion command
  uint16_t scan_rate_centihz_;
  uint32_t last_packet_us_;
  bool have_packet_;
  uint32_t last_gyro_frame_us_;
  uint32_t last_status_us_;
  uint32_t text_commands_;
  uint32_t pings_;
  WireSample batch_[kMaxSamplesPerBatch];  // LiDAR samples waiting for their frame
  size_t batch_n_;
  uint64_t batch_t_;         // time of batch_[0], robot clock
  uint32_t batch_since_us_;  // when batch_[0] arrived
  uint8_t frame_[kMaxFrameSize];
};

}  // namespace lidarmap_fw
