// The virtual robot's electronics for lidarmap.link.server: the firmware's own Bridge (ESP32)
// and Robot (UNO) wired by an instantaneous UART, fed the simulator's X4 bytes, raw gyro
// readings and encoder pulses. Every rule of the robot (text/frame switch, watchdog, a stop
// always obeyed, acks, key, clamps) is the firmware's code; this file only schedules events.
// One object serialises its calls with a mutex taken with the GIL released, so it can be
// used from any thread.
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common.hpp"
#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/bridge.hpp"
#include "lidarmap_fw/gyro.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/robot.hpp"
#include "lidarmap_fw/text.hpp"
#include "lidarmap_fw/x4.hpp"

namespace lidarmap_py {
namespace fw = lidarmap_fw;

namespace {

struct Queue : fw::ByteSink {
  std::vector<uint8_t> bytes;
  bool open = true;
  void write(const uint8_t* d, size_t n) override {
    if (open) bytes.insert(bytes.end(), d, d + n);
  }
};

// The thesis's original ESP32 program (PROTOCOL.md part A), which is not lidarmap's firmware
// and never switches to frames: lines for samples up to 1000 mm with the angle truncated to
// 1/64 degree and the yaw in (0, 360]; command lines trimmed and sent on with println.
class ThesisEsp32 : private fw::X4Sink {
 public:
  ThesisEsp32(fw::ByteSink& pc, fw::ByteSink& uno, uint16_t calibration_samples, uint16_t sample_interval_us)
      : pc_(pc), uno_(uno), calibrator_(calibration_samples), interval_us_(sample_interval_us) {}
  void on_pc_connected() { line_.clear(); }
  void on_pc_disconnected() {
    static const uint8_t kStop[3] = {'0', '\r', '\n'};  // the virtual robot stops when its client goes
    if (motion_) uno_.write(kStop, 3);
    motion_ = false;
  }
  void on_pc_bytes(const uint8_t* d, size_t n) {
    for (size_t i = 0; i < n; ++i) {
      if (d[i] != '\n') {
        if (line_.size() < kMaxLine) line_.push_back(static_cast<char>(d[i]));
        continue;
      }
      // readStringUntil('\n'), trim(), println(): whitespace off both ends, "\r\n" after
      size_t a = 0, b = line_.size();
      while (a < b && static_cast<unsigned char>(line_[a]) <= ' ') ++a;
      while (b > a && static_cast<unsigned char>(line_[b - 1]) <= ' ') --b;
      const std::string command = line_.substr(a, b - a);
      if (command.size() == 1 && command[0] >= '0' && command[0] <= '4') motion_ = command[0] != '0';
      std::string out = command + "\r\n";
      uno_.write(reinterpret_cast<const uint8_t*>(out.data()), out.size());
      line_.clear();
    }
  }
  void on_lidar_bytes(const uint8_t* d, size_t n, int64_t now_us) {
    now_us_ = now_us;
    x4_.feed(d, n, *this);
  }
  void on_gyro_raw(int16_t raw, int64_t t_us) {
    if (!calibrator_.done()) {
      calibrator_.add(raw);
      if (calibrator_.done()) gyro_.set_bias(calibrator_.bias_dps());
      return;
    }
    gyro_.update(raw, static_cast<uint32_t>(static_cast<uint64_t>(t_us) & 0xFFFFFFFFu));
    yaw_.push_back({t_us, gyro_.yaw_deg()});
    if (yaw_.size() > 512) yaw_.erase(yaw_.begin(), yaw_.begin() + 256);
  }
  const fw::X4Decoder& lidar() const { return x4_; }

 private:
  static const size_t kMaxLine = 256;  // the String would grow; the UNO refuses long lines anyway
  // The yaw integrated up to time t: the program integrates the gyro at every LiDAR sample.
  double yaw_at(int64_t t) const {
    double yaw = gyro_.yaw_deg();
    for (size_t k = yaw_.size(); k-- > 0;) {
      yaw = yaw_[k].second;
      if (yaw_[k].first <= t) break;
    }
    return yaw <= 0.0 ? yaw + 360.0 : yaw;
  }
  void on_packet(const fw::X4Packet& p) override {
    char line[64];
    for (size_t i = 0; i < p.count(); ++i) {
      if (p.distance_mm(i) > 1000.0) continue;
      const double yaw = yaw_at(now_us_ - static_cast<int64_t>(p.count() - i) * interval_us_);
      const double angle = std::floor(p.angle_deg(i) * 64.0) / 64.0;
      const size_t len = fw::format_text_sample(line, sizeof line, angle, p.distance_mm(i), yaw);
      pc_.write(reinterpret_cast<const uint8_t*>(line), len);
    }
  }
  fw::ByteSink& pc_;
  fw::ByteSink& uno_;
  fw::X4Decoder x4_;
  fw::GyroCalibrator calibrator_;
  fw::GyroIntegrator gyro_;
  int64_t interval_us_;
  int64_t now_us_ = 0;
  bool motion_ = false;  // a line other than a stop was sent on last
  std::vector<std::pair<int64_t, double>> yaw_;  // (time us, yaw deg) of the recent readings
  std::string line_;
};

struct Motion {
  int64_t t_us;
  int code;  // 0..4, -1 for a (v, omega) command
  double v, omega;
};

struct Config {
  bool framed = true;                 // lidarmap's ESP32 (Bridge); false: the thesis's program
  std::optional<std::string> key;     // the UNO's pre-shared key
  double watchdog_s = 0.5;            // robot-clock seconds
  uint16_t sample_interval_us = 200;  // X4: 5000 samples/s
  uint8_t scan_decihertz = 80;        // in the zero packets
  double max_wheel_speed = 0.4398;    // m/s at full duty
  double wheel_base = 0.135;          // m
  uint16_t pulses_per_revolution = 20;
  uint16_t calibration_samples = fw::mpu6050::kCalibrationSamples;
  double angle_tolerance_deg = 1.0 / 64.0;  // X4 packets reproduce every sample angle within this
  size_t max_packet_samples = 40;           // as the X4's packets
  uint16_t lidar_batch_samples = 40;        // the Bridge gathers short packets into frames this long
};

class VirtualRobot {
 public:
  explicit VirtualRobot(const Config& c)
      : cfg_(c),
        bridge_(bridge_params(c), pc_out_[0], esp_to_uno_),
        thesis_(pc_out_[0], esp_to_uno_, c.calibration_samples, c.sample_interval_us),
        robot_(robot_params(c), uno_to_esp_) {
    if (c.key) {
      if (!robot_.set_key(reinterpret_cast<const uint8_t*>(c.key->data()), c.key->size()))
        throw py::value_error("key must be 1 to " + std::to_string(fw::kMaxKeySize) + " bytes");
    }
    for (size_t i = 0; i < fw::kMaxPcClients; ++i) {
      pc_out_[i].open = false;
      if (i) bridge_.set_pc_sink(i, pc_out_[i]);
    }
    last_commands_ = robot_.motors().commands();
    last_trips_ = robot_.motors().watchdog_trips();
  }

  static fw::BridgeParams bridge_params(const Config& c) {
    fw::BridgeParams p = fw::default_bridge_params();
    p.watchdog_us = watchdog_us(c.watchdog_s);
    p.sample_interval_us = c.sample_interval_us;
    p.gyro_calibration_samples = c.calibration_samples;
    p.lidar_batch_samples = c.lidar_batch_samples;
    return p;
  }
  static fw::RobotParams robot_params(const Config& c) {
    fw::RobotParams p = fw::default_robot_params();
    p.motor.watchdog_us = watchdog_us(c.watchdog_s);
    p.motor.max_wheel_speed = static_cast<float>(c.max_wheel_speed);
    p.motor.wheel_base = static_cast<float>(c.wheel_base);
    p.encoder.pulses_per_revolution = c.pulses_per_revolution;
    return p;
  }
  static uint32_t watchdog_us(double s) {
    if (!(s > 0.0) || s * 1e6 > 2.0e9) throw py::value_error("watchdog must be in (0, 2000] s of robot time");
    return static_cast<uint32_t>(std::llround(s * 1e6));
  }

  std::mutex mu;

  // ---------------------------------------------------------------- the PC side
  // Clients 0..kMaxPcClients-1 of lidarmap's ESP32 (one drives, the others observe);
  // the thesis's program serves client 0 only.
  size_t clients() const { return cfg_.framed ? fw::kMaxPcClients : 1; }
  void check_client(size_t c) const {
    if (c >= clients())
      throw py::value_error("client must be 0.." + std::to_string(clients() - 1) +
                            (cfg_.framed ? "" : " (the thesis's ESP32 program serves one client)"));
  }
  void connect(int64_t t_us, size_t c, const std::string& name) {
    now(t_us);
    pc_out_[c].bytes.clear();
    pc_out_[c].open = true;
    if (cfg_.framed) bridge_.on_pc_connected(c, u32(), name.c_str());
    else thesis_.on_pc_connected();
    if (!cfg_.framed) text_client_ = name;
    pump();
  }
  void disconnect(int64_t t_us, size_t c) {
    now(t_us);
    pc_out_[c].open = false;
    pc_out_[c].bytes.clear();
    if (cfg_.framed) bridge_.on_pc_disconnected(c, u32());
    else thesis_.on_pc_disconnected();
    pump();
  }
  void receive(const uint8_t* d, size_t n, int64_t t_us, size_t c) {
    now(t_us);
    bytes_received_ += n;
    // one byte at a time through the UART, so that every command takes effect in order
    for (size_t i = 0; i < n; ++i) {
      if (cfg_.framed) bridge_.on_pc_bytes(c, d + i, 1, u32());
      else thesis_.on_pc_bytes(d + i, 1);
      pump();
    }
    tick();
  }
  std::vector<uint8_t> take_output(size_t c) {
    std::vector<uint8_t> out;
    out.swap(pc_out_[c].bytes);
    return out;
  }
  int free_slot() const {
    if (cfg_.framed) return bridge_.free_slot();
    return pc_out_[0].open ? -1 : 0;
  }
  std::string busy_line() const {
    char line[160];
    if (!cfg_.framed) return "BUSY robot held by " + (text_client_.empty() ? "another client" : text_client_) + "\r\n";
    return std::string(line, bridge_.busy_line(line, sizeof line));
  }
  int driver() const { return cfg_.framed ? bridge_.driver() : (pc_out_[0].open ? 0 : -1); }
  std::vector<Motion> take_motion() {
    std::vector<Motion> out;
    out.swap(motion_);
    return out;
  }

  // ---------------------------------------------------------------- the sensors
  void calibrate(const int16_t* raw, size_t n, int64_t start_us) {
    for (size_t i = 0; i < n; ++i) gyro(raw[i], start_us);
    // the integration's clock starts one reading before start_us: the first reading after
    // the calibration is integrated over its period, as the simulator's yaw is
    if (n) gyro(raw[n - 1], start_us - gyro_period_us_);
  }
  void set_gyro_period_us(int64_t p) { gyro_period_us_ = p; }

  struct Event {
    int64_t t;
    int kind;  // 0 gyro, 1 encoder pulse left, 2 right, 3 lidar packet, 4 tick: a reading is in before a tick reports it
    size_t index;
    bool operator<(const Event& o) const { return t != o.t ? t < o.t : kind < o.kind; }
  };

  void step(int64_t t_end, const int64_t* lt, const double* la, const uint16_t* ld, size_t nl, const int64_t* gt,
            const int16_t* graw, size_t ng, const int64_t* et, const int64_t* el, const int64_t* er, size_t ne) {
    for (size_t i = 0; i < nl; ++i) lidar_.push_back({lt[i], la[i], ld[i]});
    events_.clear();
    packets_.clear();
    packetize(t_end);
    for (size_t i = 0; i < packets_.size(); ++i) events_.push_back({packets_[i].done_us, 3, i});
    for (size_t i = 0; i < ng; ++i) events_.push_back({gt[i], 0, i});
    pulse_times_[0].clear();
    pulse_times_[1].clear();
    for (size_t k = 0; k < ne; ++k) {
      const int64_t ticks[2] = {el[k], er[k]};
      for (int s = 0; s < 2; ++s) {
        if (have_ticks_) {
          const int64_t delta = std::llabs(ticks[s] - last_ticks_[s]);
          const int64_t from = last_tick_us_, span = et[k] - last_tick_us_;
          for (int64_t j = 1; j <= delta && j <= 100000; ++j) pulse_times_[s].push_back(from + span * j / delta);
        }
        last_ticks_[s] = ticks[s];
      }
      last_tick_us_ = et[k];
      have_ticks_ = true;
    }
    for (int s = 0; s < 2; ++s)
      for (size_t i = 0; i < pulse_times_[s].size(); ++i) events_.push_back({pulse_times_[s][i], 1 + s, i});
    for (int64_t t = (now_ / 1000 + 1) * 1000; t < t_end; t += 1000) events_.push_back({t, 4, 0});
    std::stable_sort(events_.begin(), events_.end());
    for (size_t k = 0; k < events_.size(); ++k) {
      const Event& e = events_[k];
      now(e.t);
      switch (e.kind) {
        case 0: gyro(graw[e.index], e.t); break;
        case 1: robot_.on_left_pulse(u32()); break;
        case 2: robot_.on_right_pulse(u32()); break;
        case 3: {
          const Packet& p = packets_[e.index];
          if (cfg_.framed) bridge_.on_lidar_bytes(p.bytes.data(), p.bytes.size(), u32());
          else thesis_.on_lidar_bytes(p.bytes.data(), p.bytes.size(), now_);
          break;
        }
        default: break;
      }
      pump();
      // every reading of an instant is in before the firmware's loop reports on it
      if (k + 1 == events_.size() || events_[k + 1].t != e.t) tick();
    }
    // the instant before t_end: the readings taken at t_end belong to the next step
    now(t_end - 1);
    tick();
  }

  // ---------------------------------------------------------------- state
  bool moving() const {
    const fw::MotorOutput& o = robot_.motors().output();
    return o.left.pwm != 0 || o.right.pwm != 0;
  }
  py::dict counters() const {
    py::dict d;
    const fw::RobotCounters& c = robot_.counters();
    const fw::FrameDecoderStats& s = bridge_.pc_frame_stats();
    d["frames_received"] = cfg_.framed ? s.frames : 0;
    d["crc_errors"] = cfg_.framed ? s.crc_errors : 0;
    d["dropped_bytes"] = cfg_.framed ? s.dropped_bytes : 0;
    d["oversized"] = cfg_.framed ? s.oversized : 0;
    d["pings"] = bridge_.pings();
    d["text_commands"] = cfg_.framed ? bridge_.pc_text_commands() : c.text_commands;
    d["ignored_text_commands"] = c.ignored_text_commands;
    d["commands_accepted"] = c.commands_accepted;
    d["commands_refused"] = c.commands_refused;
    d["heartbeats"] = c.heartbeats;
    d["auth_failures"] = robot_.auth_failures();
    d["invalid_lines"] = robot_.text_invalid_lines();
    d["watchdog_trips"] = cfg_.framed ? bridge_.watchdog_trips() : robot_.motors().watchdog_trips();
    d["uno_watchdog_trips"] = robot_.motors().watchdog_trips();
    d["motion_commands"] = robot_.motors().commands();
    d["x4_packets"] = packets_sent_;
    d["bytes_received"] = bytes_received_;
    d["observer_commands_refused"] = cfg_.framed ? bridge_.refused_commands() : 0;
    return d;
  }
  py::tuple output() const {
    const fw::MotorOutput& o = robot_.motors().output();
    return py::make_tuple(py::make_tuple(o.left.direction, o.left.pwm), py::make_tuple(o.right.direction, o.right.pwm));
  }
  int active_command() const { return robot_.motors().active_command(); }
  bool framed() const { return cfg_.framed && bridge_.framed(); }
  int64_t time_us() const { return now_; }

 private:
  struct Sample {
    int64_t t;
    double angle_deg;  // the X4's clockwise angle, corrected (where the beam went)
    uint16_t q2;
  };
  struct Packet {
    int64_t done_us;
    std::vector<uint8_t> bytes;
  };

  void now(int64_t t) { now_ = std::max(now_, t); }
  uint32_t u32() const { return static_cast<uint32_t>(static_cast<uint64_t>(now_) & 0xFFFFFFFFu); }
  void gyro(int16_t raw, int64_t t) {
    if (cfg_.framed) bridge_.on_gyro_raw(raw, static_cast<uint32_t>(static_cast<uint64_t>(t) & 0xFFFFFFFFu));
    else thesis_.on_gyro_raw(raw, t);
  }
  void tick() {
    if (cfg_.framed) bridge_.tick(u32());
    pump();
    robot_.tick(u32());
    pump();
    note_motion();
  }
  // The UART both ways until both queues are empty (the UNO answers a command with an ack).
  void pump() {
    for (int round = 0; round < 8 && (!esp_to_uno_.bytes.empty() || !uno_to_esp_.bytes.empty()); ++round) {
      std::vector<uint8_t> down;
      down.swap(esp_to_uno_.bytes);
      for (uint8_t b : down) {
        robot_.on_byte(b, u32());
        note_motion();
      }
      std::vector<uint8_t> up;
      up.swap(uno_to_esp_.bytes);
      if (!up.empty() && cfg_.framed) bridge_.on_uno_bytes(up.data(), up.size(), u32());
    }
  }
  void note_motion() {
    const fw::MotorController& m = robot_.motors();
    if (m.commands() == last_commands_ && m.watchdog_trips() == last_trips_) return;
    last_commands_ = m.commands();
    last_trips_ = m.watchdog_trips();
    const uint8_t a = m.active_command();
    const fw::MotorParams& p = m.params();
    const double l = fw::side_speed(m.output().left, p), r = fw::side_speed(m.output().right, p);
    motion_.push_back({now_, a == 0xFF ? -1 : a, (l + r) / 2.0, (r - l) / p.wheel_base});
  }

  // X4 packets of the pending samples, each completed (its last byte sent) one sample
  // interval after its last sample; packets completing at or after t_end wait for the next step.
  void packetize(int64_t t_end) {
    size_t a = 0;
    const size_t n = lidar_.size();
    while (a < n) {
      const bool zero = a > 0 ? revolution_start(lidar_[a - 1].angle_deg, lidar_[a].angle_deg)
                              : (have_prev_ && revolution_start(prev_angle_, lidar_[a].angle_deg));
      size_t b = a + 1;  // one past the end
      std::vector<uint8_t> best = build(a, b, zero);
      if (!zero) {
        while (b < n && b - a < cfg_.max_packet_samples && !revolution_start(lidar_[b - 1].angle_deg, lidar_[b].angle_deg) &&
               lidar_[b].t - lidar_[b - 1].t == cfg_.sample_interval_us) {
          std::vector<uint8_t> next = build(a, b + 1, false);
          if (next.empty()) break;
          best.swap(next);
          ++b;
        }
      }
      const int64_t done = lidar_[b - 1].t + cfg_.sample_interval_us;
      if (done >= t_end || best.empty()) break;
      packets_.push_back({done, std::move(best)});
      ++packets_sent_;
      prev_angle_ = lidar_[b - 1].angle_deg;
      have_prev_ = true;
      a = b;
    }
    lidar_.erase(lidar_.begin(), lidar_.begin() + static_cast<std::ptrdiff_t>(a));
  }
  static bool revolution_start(double prev, double cur) { return std::fabs(cur - prev) > 180.0; }
  static uint16_t q6(double deg) {
    long v = std::lround(deg * 64.0) % (360 * 64);
    if (v < 0) v += 360 * 64;
    return static_cast<uint16_t>(v);
  }
  // The packet of samples [a, b) whose uncorrected angles are the beams' less the X4's
  // correction; empty when the decoder's even interpolation misses a sample by more than
  // the tolerance.
  std::vector<uint8_t> build(size_t a, size_t b, bool zero) {
    const size_t count = b - a;
    uint16_t d[fw::kX4MaxSamples];
    for (size_t i = 0; i < count; ++i) d[i] = lidar_[a + i].q2;
    const uint16_t first = q6(lidar_[a].angle_deg - fw::x4_angle_correction_deg(d[0] / 4.0));
    const uint16_t last = q6(lidar_[b - 1].angle_deg - fw::x4_angle_correction_deg(d[count - 1] / 4.0));
    std::vector<uint8_t> out(fw::kX4HeaderSize + 2 * count);
    if (!fw::encode_x4_packet(out.data(), out.size(), zero, zero ? cfg_.scan_decihertz : 0, first, last, d, count))
      return {};
    const fw::X4Packet p(out.data());
    for (size_t i = 0; i < count; ++i) {
      double e = std::fabs(p.angle_deg(i) - lidar_[a + i].angle_deg);
      e = std::min(e, 360.0 - e);
      if (count > 1 && e > cfg_.angle_tolerance_deg) return {};
    }
    return out;
  }

  Config cfg_;
  Queue pc_out_[fw::kMaxPcClients];
  Queue esp_to_uno_, uno_to_esp_;
  std::string text_client_;  // the thesis's program: who holds its one connection
  fw::Bridge bridge_;
  ThesisEsp32 thesis_;
  fw::Robot robot_;
  int64_t now_ = 0;
  int64_t gyro_period_us_ = 1000;
  std::vector<Sample> lidar_;
  std::vector<Packet> packets_;
  std::vector<Event> events_;
  std::vector<int64_t> pulse_times_[2];
  int64_t last_ticks_[2] = {0, 0};
  int64_t last_tick_us_ = 0;
  bool have_ticks_ = false;
  double prev_angle_ = 0.0;
  bool have_prev_ = false;
  std::vector<Motion> motion_;
  uint32_t last_commands_ = 0, last_trips_ = 0;
  uint64_t bytes_received_ = 0;
  uint64_t packets_sent_ = 0;
};

template <typename T>
using Arr = py::array_t<T, py::array::c_style | py::array::forcecast>;

const uint8_t* buffer_bytes(const py::buffer& b, size_t* n) {
  py::buffer_info info = b.request();
  if (info.ndim > 1 || info.itemsize != 1 || (info.ndim == 1 && info.strides[0] != 1))
    throw py::type_error("data must be contiguous bytes-like");
  *n = static_cast<size_t>(info.size);
  return static_cast<const uint8_t*>(info.ptr);
}

}  // namespace

void define_robot(py::module_& m) {
  py::class_<Config>(m, "VirtualRobotConfig", "Settings of a VirtualRobot (robot-clock SI units).")
      .def(py::init<>())
      .def_readwrite("framed", &Config::framed)
      .def_readwrite("key", &Config::key)
      .def_readwrite("watchdog_s", &Config::watchdog_s)
      .def_readwrite("sample_interval_us", &Config::sample_interval_us)
      .def_readwrite("scan_decihertz", &Config::scan_decihertz)
      .def_readwrite("max_wheel_speed", &Config::max_wheel_speed)
      .def_readwrite("wheel_base", &Config::wheel_base)
      .def_readwrite("pulses_per_revolution", &Config::pulses_per_revolution)
      .def_readwrite("calibration_samples", &Config::calibration_samples)
      .def_readwrite("angle_tolerance_deg", &Config::angle_tolerance_deg)
      .def_readwrite("max_packet_samples", &Config::max_packet_samples)
      .def_readwrite("lidar_batch_samples", &Config::lidar_batch_samples);

  using VR = VirtualRobot;
  py::class_<VR>(m, "VirtualRobot",
                 "The firmware's Bridge (ESP32) and Robot (UNO) behind a simulator; calls are serialised.")
      .def(py::init([](const Config& c) {
             if (c.max_packet_samples < 1 || c.max_packet_samples > fw::kX4MaxSamples)
               throw py::value_error("max_packet_samples must be 1.." + std::to_string(fw::kX4MaxSamples));
             if (c.sample_interval_us == 0) throw py::value_error("sample_interval_us must be > 0");
             if (c.lidar_batch_samples < 1 || c.lidar_batch_samples > fw::kMaxSamplesPerBatch)
               throw py::value_error("lidar_batch_samples must be 1.." + std::to_string(fw::kMaxSamplesPerBatch));
             if (c.scan_decihertz > fw::kX4MaxScanDecihertz)
               throw py::value_error("scan_decihertz must be 0.." + std::to_string(fw::kX4MaxScanDecihertz));
             if (!(c.max_wheel_speed > 0.0) || !(c.wheel_base > 0.0) || !std::isfinite(c.max_wheel_speed) ||
                 !std::isfinite(c.wheel_base))
               throw py::value_error("max_wheel_speed and wheel_base must be finite and > 0");
             if (c.pulses_per_revolution == 0) throw py::value_error("pulses_per_revolution must be > 0");
             if (c.calibration_samples == 0) throw py::value_error("calibration_samples must be 1..65535");
             return std::make_unique<VR>(c);
           }),
           py::arg("config"))
      .def(
          "connect",
          [](VR& r, int64_t t, size_t c, const std::string& name) {
            r.check_client(c);
            py::gil_scoped_release g;
            std::lock_guard<std::mutex> l(r.mu);
            r.connect(t, c, name);
          },
          py::arg("time_us"), py::arg("client") = 0, py::arg("name") = "",
          "A PC connected at this robot time in slot `client` (see free_slot); `name` (its address) is what "
          "busy_line tells.")
      .def(
          "disconnect",
          [](VR& r, int64_t t, size_t c) {
            r.check_client(c);
            py::gil_scoped_release g;
            std::lock_guard<std::mutex> l(r.mu);
            r.disconnect(t, c);
          },
          py::arg("time_us"), py::arg("client") = 0, "A PC went away: if it drove, the ESP32 stops the UNO.")
      .def(
          "receive",
          [](VR& r, const py::buffer& data, int64_t t, size_t c) {
            r.check_client(c);
            size_t n = 0;
            const uint8_t* p = buffer_bytes(data, &n);
            std::vector<uint8_t> copy(p, p + n);
            py::gil_scoped_release g;
            std::lock_guard<std::mutex> l(r.mu);
            r.receive(copy.data(), copy.size(), t, c);
          },
          py::arg("data"), py::arg("time_us"), py::arg("client") = 0, "Bytes from a PC at this robot time.")
      .def(
          "free_slot",
          [](VR& r) {
            std::lock_guard<std::mutex> l(r.mu);
            return r.free_slot();
          },
          "A free client slot for a new connection, or -1 when every one is taken.")
      .def(
          "busy_line",
          [](VR& r) {
            std::lock_guard<std::mutex> l(r.mu);
            return py::bytes(r.busy_line());
          },
          "The line the ESP32 sends a connection it has no slot for (naming who drives).")
      .def(
          "driver",
          [](VR& r) {
            std::lock_guard<std::mutex> l(r.mu);
            return r.driver();
          },
          "The client that drives, or -1.")
      .def(
          "calibrate",
          [](VR& r, const Arr<int16_t>& raw, int64_t start_us, int64_t period_us) {
            if (period_us <= 0) throw py::value_error("period_us must be > 0");
            std::vector<int16_t> v(raw.data(), raw.data() + raw.size());
            py::gil_scoped_release g;
            std::lock_guard<std::mutex> l(r.mu);
            r.set_gyro_period_us(period_us);
            r.calibrate(v.data(), v.size(), start_us);
          },
          py::arg("raw"), py::arg("start_us"), py::arg("period_us"),
          "The gyro's start-up readings at rest (the firmware averages them into its bias).")
      .def(
          "step",
          [](VR& r, int64_t t_end, const Arr<int64_t>& lt, const Arr<double>& la, const Arr<uint16_t>& ld,
             const Arr<int64_t>& gt, const Arr<int16_t>& graw, const Arr<int64_t>& et, const Arr<int64_t>& el,
             const Arr<int64_t>& er) {
            if (la.size() != lt.size() || ld.size() != lt.size()) throw py::value_error("lidar arrays differ in length");
            if (graw.size() != gt.size()) throw py::value_error("gyro arrays differ in length");
            if (el.size() != et.size() || er.size() != et.size()) throw py::value_error("encoder arrays differ in length");
            py::gil_scoped_release g;
            std::lock_guard<std::mutex> l(r.mu);
            r.step(t_end, lt.data(), la.data(), ld.data(), static_cast<size_t>(lt.size()), gt.data(), graw.data(),
                   static_cast<size_t>(gt.size()), et.data(), el.data(), er.data(), static_cast<size_t>(et.size()));
          },
          py::arg("t_end_us"), py::arg("lidar_t_us"), py::arg("lidar_angle_deg"), py::arg("lidar_quarter_mm"),
          py::arg("gyro_t_us"), py::arg("gyro_raw"), py::arg("encoder_t_us"), py::arg("encoder_left"),
          py::arg("encoder_right"),
          "Run the electronics up to just before t_end_us on the sensors' output over [last t_end_us, t_end_us): "
          "X4 angles clockwise, degrees, corrected (where each beam went).")
      .def(
          "take_output",
          [](VR& r, size_t c) {
            r.check_client(c);
            std::vector<uint8_t> out;
            {
              py::gil_scoped_release g;
              std::lock_guard<std::mutex> l(r.mu);
              out = r.take_output(c);
            }
            return py::bytes(reinterpret_cast<const char*>(out.data()), out.size());
          },
          py::arg("client") = 0, "Bytes the ESP32 wrote to a PC since the last call.")
      .def(
          "take_motion",
          [](VR& r) {
            std::vector<Motion> out;
            {
              py::gil_scoped_release g;
              std::lock_guard<std::mutex> l(r.mu);
              out = r.take_motion();
            }
            py::list lst;
            for (const Motion& m : out) lst.append(py::make_tuple(m.t_us, m.code, m.v, m.omega));
            return lst;
          },
          "[(time_us, code, v m/s, omega rad/s)]: what the H-bridge was set to (code -1: a (v, omega) command).")
      .def_property_readonly("moving",
                             [](VR& r) {
                               py::gil_scoped_release g;
                               std::lock_guard<std::mutex> l(r.mu);
                               return r.moving();
                             })
      .def_property_readonly("framed",
                             [](VR& r) {
                               py::gil_scoped_release g;
                               std::lock_guard<std::mutex> l(r.mu);
                               return r.framed();
                             })
      .def_property_readonly("active_command",
                             [](VR& r) {
                               py::gil_scoped_release g;
                               std::lock_guard<std::mutex> l(r.mu);
                               return r.active_command();
                             })
      .def_property_readonly("time_us",
                             [](VR& r) {
                               py::gil_scoped_release g;
                               std::lock_guard<std::mutex> l(r.mu);
                               return r.time_us();
                             })
      .def("output",
           [](VR& r) {
             std::unique_lock<std::mutex> l(r.mu, std::defer_lock);
             {
               py::gil_scoped_release g;
               l.lock();
             }
             return r.output();
           })
      .def("counters", [](VR& r) {
        std::unique_lock<std::mutex> l(r.mu, std::defer_lock);
        {
          py::gil_scoped_release g;
          l.lock();
        }
        return r.counters();
      });
}

}  // namespace lidarmap_py
