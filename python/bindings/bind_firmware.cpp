// The firmware's portable codec and X4 decoder for the host (lidarmap.x4, lidarmap.protocol):
// the very code the robot runs, so host and robot cannot disagree about the wire.
#include <pybind11/stl.h>

#include <optional>
#include <string>
#include <vector>

#include "common.hpp"
#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/x4.hpp"

namespace lidarmap_py {
namespace fw = lidarmap_fw;

namespace {

struct BytesView {
  const uint8_t* data;
  size_t size;
};

BytesView view(const py::buffer& b, const char* name) {
  py::buffer_info info = b.request();
  if (info.ndim > 1 || info.itemsize != 1 || (info.ndim == 1 && info.strides[0] != 1))
    throw py::type_error(std::string(name) + " must be contiguous bytes-like");
  return {static_cast<const uint8_t*>(info.ptr), static_cast<size_t>(info.size)};
}

py::bytes to_bytes(const uint8_t* p, size_t n) { return py::bytes(reinterpret_cast<const char*>(p), n); }

// ---------------------------------------------------------------- X4
struct DecodedX4 {
  bool zero;
  int freq_decihertz;
  std::vector<double> angles;  // rad
  std::vector<double> ranges;  // m
};

class X4Collect : public fw::X4Sink {
 public:
  std::vector<DecodedX4> packets;
  void on_packet(const fw::X4Packet& p) override {
    DecodedX4 d{p.zero(), p.scan_frequency_decihertz(), {}, {}};
    d.angles.resize(p.count());
    d.ranges.resize(p.count());
    for (size_t i = 0; i < p.count(); ++i) {
      d.angles[i] = p.angle_deg(i) / fw::kDegreesPerRadian;
      d.ranges[i] = p.distance_mm(i) / 1000.0;
    }
    packets.push_back(std::move(d));
  }
};

py::array_t<double> to_array(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

// ---------------------------------------------------------------- frames
struct RawFrame {
  fw::FrameHeader header;
  std::vector<uint8_t> payload;
};

class FrameCollect : public fw::FrameSink {
 public:
  std::vector<RawFrame> frames;
  void on_frame(const fw::FrameView& f) override {
    frames.push_back({f.header, std::vector<uint8_t>(f.payload, f.payload + f.header.length)});
  }
};

class PyFrameDecoder {
 public:
  explicit PyFrameDecoder(size_t capacity) : buffer_(capacity), decoder_(buffer_.data(), capacity) {
    if (capacity < fw::kFrameOverhead) throw py::value_error("capacity must be at least 22 bytes");
  }
  // Frames whose payload does not fit their type, and frames of unknown types.
  uint32_t malformed = 0;
  uint32_t unknown = 0;

  py::list feed(const py::buffer& data) {
    const BytesView v = view(data, "data");
    FrameCollect c;
    {
      py::gil_scoped_release release;
      decoder_.feed(v.data, v.size, c);
    }
    py::list out;
    for (const RawFrame& f : c.frames) {
      py::object m = decode(f);
      if (!m.is_none()) out.append(m);
    }
    return out;
  }
  const fw::FrameDecoderStats& stats() const { return decoder_.stats(); }
  size_t pending() const { return decoder_.pending_bytes(); }

 private:
  py::object decode(const RawFrame& f);
  std::vector<uint8_t> buffer_;
  fw::FrameDecoder decoder_;
};

py::object tag_or_none(const uint8_t* tag) { return tag ? py::object(to_bytes(tag, fw::kTagSize)) : py::object(py::none()); }

py::object PyFrameDecoder::decode(const RawFrame& f) {
  const uint8_t* p = f.payload.data();
  const size_t n = f.payload.size();
  py::dict d;
  d["type"] = f.header.type;
  d["seq"] = f.header.seq;
  d["time_us"] = f.header.time_us;
  bool ok = false;
  switch (f.header.type) {
    case fw::kMsgLidarSamples: {
      uint16_t count = 0, dt = 0;
      ok = fw::decode_lidar_header(p, n, &count, &dt);
      if (!ok) break;
      py::array_t<double> angles(count), ranges(count);
      py::array_t<uint8_t> quality(count);
      py::array_t<bool> start(count);
      for (size_t i = 0; i < count; ++i) {
        const fw::WireSample s = fw::lidar_sample(p, i);
        angles.mutable_at(i) = fw::angle_from_wire(s.angle);
        ranges.mutable_at(i) = fw::distance_from_wire(s.distance);
        quality.mutable_at(i) = s.quality;
        start.mutable_at(i) = (s.flags & fw::kSampleRevolutionStart) != 0;
      }
      d["angles"] = angles;
      d["ranges"] = ranges;
      d["quality"] = quality;
      d["revolution_start"] = start;
      d["sample_interval_us"] = dt;
      break;
    }
    case fw::kMsgGyro: {
      fw::GyroMsg m{};
      if ((ok = fw::decode_gyro(p, n, &m))) {
        d["rate"] = m.rate;
        d["yaw"] = m.yaw;
      }
      break;
    }
    case fw::kMsgEncoders: {
      fw::EncodersMsg m{};
      if ((ok = fw::decode_encoders(p, n, &m))) {
        d["left_ticks"] = m.left_ticks;
        d["right_ticks"] = m.right_ticks;
        d["left_rpm"] = m.left_rpm;
        d["right_rpm"] = m.right_rpm;
      }
      break;
    }
    case fw::kMsgStatus: {
      fw::StatusMsg m{};
      if ((ok = fw::decode_status(p, n, &m))) {
        d["command"] = m.command;
        d["flags"] = m.flags;
        d["scan_rate"] = m.scan_rate_centihz / 100.0;
        d["rx_frames"] = m.rx_frames;
        d["rx_crc_errors"] = m.rx_crc_errors;
        d["rx_dropped_bytes"] = m.rx_dropped_bytes;
        d["auth_failures"] = m.auth_failures;
      }
      break;
    }
    case fw::kMsgCommandDiscrete: {
      fw::DiscreteCommandMsg m{};
      if ((ok = fw::decode_discrete_command(p, n, &m))) {
        d["command"] = m.command;
        d["tag"] = tag_or_none(m.tag);
      }
      break;
    }
    case fw::kMsgCommandVelocity: {
      fw::VelocityCommandMsg m{};
      if ((ok = fw::decode_velocity_command(p, n, &m))) {
        d["v"] = m.v;
        d["omega"] = m.omega;
        d["tag"] = tag_or_none(m.tag);
      }
      break;
    }
    case fw::kMsgHeartbeat: {
      fw::HeartbeatMsg m{};
      if ((ok = fw::decode_heartbeat(p, n, &m))) d["tag"] = tag_or_none(m.tag);
      break;
    }
    case fw::kMsgCommandAck: {
      fw::CommandAckMsg m{};
      if ((ok = fw::decode_command_ack(p, n, &m))) {
        d["acked_seq"] = m.acked_seq;
        d["acked_type"] = m.acked_type;
        d["result"] = m.result;
      }
      break;
    }
    case fw::kMsgPing: {
      fw::PingMsg m{};
      if ((ok = fw::decode_ping(p, n, &m))) d["host_send_us"] = m.host_send_us;
      break;
    }
    case fw::kMsgPong: {
      fw::PongMsg m{};
      if ((ok = fw::decode_pong(p, n, &m))) {
        d["host_send_us"] = m.host_send_us;
        d["robot_receive_us"] = m.robot_receive_us;
      }
      break;
    }
    default:
      ++unknown;
      return py::none();
  }
  if (!ok) {
    ++malformed;
    return py::none();
  }
  if (f.header.type == fw::kMsgCommandDiscrete || f.header.type == fw::kMsgCommandVelocity ||
      f.header.type == fw::kMsgHeartbeat) {
    d["payload"] = to_bytes(p, n);  // what CommandGuard.check authenticates
  }
  return std::move(d);
}

py::bytes frame(uint8_t type, uint32_t seq, uint64_t time_us, const uint8_t* payload, size_t n) {
  std::vector<uint8_t> out(n + fw::kFrameOverhead);
  const size_t size = fw::encode_frame(out.data(), out.size(), type, seq, time_us, payload, n);
  if (size == 0) throw py::value_error("payload longer than the protocol's 1024 bytes");
  return to_bytes(out.data(), size);
}

// Builds a command's payload: body, then the tag when a key is given.
py::bytes command_frame(uint8_t type, uint32_t seq, uint64_t time_us, const std::vector<uint8_t>& body,
                        const std::optional<py::bytes>& key) {
  std::vector<uint8_t> payload = body;
  if (key) {
    const std::string k = *key;
    if (k.empty() || k.size() > fw::kMaxKeySize) throw py::value_error("key must be 1 to 64 bytes");
    uint8_t tag[fw::kTagSize];
    fw::command_tag(reinterpret_cast<const uint8_t*>(k.data()), k.size(), seq, type, body.data(), body.size(), tag);
    payload.insert(payload.end(), tag, tag + fw::kTagSize);
  }
  return frame(type, seq, time_us, payload.data(), payload.size());
}

template <typename Msg, size_t (*Encode)(uint8_t*, size_t, const Msg&)>
py::bytes fixed_frame(uint8_t type, uint32_t seq, uint64_t time_us, const Msg& m) {
  uint8_t payload[64];
  const size_t n = Encode(payload, sizeof payload, m);
  return frame(type, seq, time_us, payload, n);
}

}  // namespace

void define_firmware(py::module_& m) {
  // ---------------------------------------------------------------- X4
  py::class_<fw::X4Decoder>(m, "X4Decoder", "Incremental YDLiDAR X4 packet decoder (firmware/lib/src/x4.cpp).")
      .def(py::init<>())
      .def(
          "feed",
          [](fw::X4Decoder& self, const py::buffer& data) {
            const BytesView v = view(data, "data");
            X4Collect c;
            {
              py::gil_scoped_release release;
              self.feed(v.data, v.size, c);
            }
            py::list out;
            for (const DecodedX4& p : c.packets) {
              py::object rate = p.zero && p.freq_decihertz > 0 ? py::object(py::float_(p.freq_decihertz / 10.0))
                                                                : py::object(py::none());
              out.append(py::make_tuple(p.zero, to_array(p.angles), to_array(p.ranges), rate));
            }
            return out;
          },
          py::arg("data"), "Decode bytes; returns [(zero, angles rad, ranges m, scan_rate Hz or None)].")
      .def("reset", &fw::X4Decoder::reset)
      .def_property_readonly("packets", &fw::X4Decoder::packets)
      .def_property_readonly("checksum_errors", &fw::X4Decoder::checksum_errors)
      .def_property_readonly("dropped_bytes", &fw::X4Decoder::dropped_bytes)
      .def_property_readonly("pending_bytes", &fw::X4Decoder::pending_bytes);
  m.def("x4_angle_correction_deg", &fw::x4_angle_correction_deg, py::arg("distance_mm"));
  m.attr("X4_START_SCAN") = to_bytes(fw::kX4CommandStartScan, 2);
  m.attr("X4_STOP") = to_bytes(fw::kX4CommandStop, 2);

  // ---------------------------------------------------------------- frames
  py::class_<PyFrameDecoder>(m, "FrameDecoder", "Incremental decoder of the framed protocol.")
      .def(py::init<size_t>(), py::arg("capacity") = fw::kMaxFrameSize)
      .def("feed", &PyFrameDecoder::feed, py::arg("data"), "Decode bytes; returns message dicts.")
      .def_property_readonly("frames", [](const PyFrameDecoder& d) { return d.stats().frames; })
      .def_property_readonly("crc_errors", [](const PyFrameDecoder& d) { return d.stats().crc_errors; })
      .def_property_readonly("oversized", [](const PyFrameDecoder& d) { return d.stats().oversized; })
      .def_property_readonly("bad_version", [](const PyFrameDecoder& d) { return d.stats().bad_version; })
      .def_property_readonly("dropped_bytes", [](const PyFrameDecoder& d) { return d.stats().dropped_bytes; })
      .def_property_readonly("pending_bytes", &PyFrameDecoder::pending)
      .def_readonly("malformed", &PyFrameDecoder::malformed)
      .def_readonly("unknown", &PyFrameDecoder::unknown);

  m.def(
      "encode_lidar_samples",
      [](uint32_t seq, uint64_t time_us, const py::array_t<double, py::array::c_style | py::array::forcecast>& angles,
         const py::array_t<double, py::array::c_style | py::array::forcecast>& ranges,
         const py::array_t<uint8_t, py::array::c_style | py::array::forcecast>& quality,
         const py::array_t<bool, py::array::c_style | py::array::forcecast>& start, uint16_t interval_us) {
        const size_t n = static_cast<size_t>(angles.size());
        if (static_cast<size_t>(ranges.size()) != n || static_cast<size_t>(quality.size()) != n ||
            static_cast<size_t>(start.size()) != n)
          throw py::value_error("angles, ranges, quality and revolution_start must have the same length");
        if (n > fw::kMaxSamplesPerBatch) throw py::value_error("at most 170 samples per batch");
        std::vector<fw::WireSample> s(n);
        for (size_t i = 0; i < n; ++i)
          s[i] = {fw::angle_to_wire(angles.data()[i]), fw::distance_to_wire(ranges.data()[i]), quality.data()[i],
                  static_cast<uint8_t>(start.data()[i] ? fw::kSampleRevolutionStart : 0)};
        std::vector<uint8_t> payload(fw::kMaxPayload);
        const size_t len = fw::encode_lidar_samples(payload.data(), payload.size(), s.data(), n, interval_us);
        return frame(fw::kMsgLidarSamples, seq, time_us, payload.data(), len);
      },
      py::arg("seq"), py::arg("time_us"), py::arg("angles"), py::arg("ranges"), py::arg("quality"),
      py::arg("revolution_start"), py::arg("sample_interval_us"));
  m.def(
      "encode_gyro",
      [](uint32_t seq, uint64_t t, float rate, float yaw) {
        return fixed_frame<fw::GyroMsg, fw::encode_gyro>(fw::kMsgGyro, seq, t, fw::GyroMsg{rate, yaw});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("rate"), py::arg("yaw"));
  m.def(
      "encode_encoders",
      [](uint32_t seq, uint64_t t, int32_t lt, int32_t rt, float lr, float rr) {
        return fixed_frame<fw::EncodersMsg, fw::encode_encoders>(fw::kMsgEncoders, seq, t, fw::EncodersMsg{lt, rt, lr, rr});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("left_ticks"), py::arg("right_ticks"), py::arg("left_rpm"),
      py::arg("right_rpm"));
  m.def(
      "encode_status",
      [](uint32_t seq, uint64_t t, uint8_t command, uint8_t flags, uint16_t scan_rate_centihz, uint32_t rx_frames,
         uint32_t rx_crc_errors, uint32_t rx_dropped, uint32_t auth_failures) {
        return fixed_frame<fw::StatusMsg, fw::encode_status>(
            fw::kMsgStatus, seq, t,
            fw::StatusMsg{command, flags, scan_rate_centihz, rx_frames, rx_crc_errors, rx_dropped, auth_failures});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("command"), py::arg("flags"), py::arg("scan_rate_centihz"),
      py::arg("rx_frames"), py::arg("rx_crc_errors"), py::arg("rx_dropped_bytes"), py::arg("auth_failures"));
  m.def(
      "encode_discrete_command",
      [](uint32_t seq, uint64_t t, uint8_t command, const std::optional<py::bytes>& key) {
        if (command > fw::kMaxDiscreteCommand) throw py::value_error("command must be 0..4");
        return command_frame(fw::kMsgCommandDiscrete, seq, t, {command}, key);
      },
      py::arg("seq"), py::arg("time_us"), py::arg("command"), py::arg("key") = py::none());
  m.def(
      "encode_velocity_command",
      [](uint32_t seq, uint64_t t, float v, float omega, const std::optional<py::bytes>& key) {
        uint8_t body[8];
        if (fw::encode_velocity_command(body, sizeof body, v, omega, nullptr) != 8)
          throw py::value_error("v and omega must be finite");
        return command_frame(fw::kMsgCommandVelocity, seq, t, std::vector<uint8_t>(body, body + 8), key);
      },
      py::arg("seq"), py::arg("time_us"), py::arg("v"), py::arg("omega"), py::arg("key") = py::none());
  m.def(
      "encode_heartbeat",
      [](uint32_t seq, uint64_t t, const std::optional<py::bytes>& key) {
        return command_frame(fw::kMsgHeartbeat, seq, t, {}, key);
      },
      py::arg("seq"), py::arg("time_us"), py::arg("key") = py::none());
  m.def(
      "encode_command_ack",
      [](uint32_t seq, uint64_t t, uint32_t acked_seq, uint8_t acked_type, uint8_t result) {
        return fixed_frame<fw::CommandAckMsg, fw::encode_command_ack>(fw::kMsgCommandAck, seq, t,
                                                                      fw::CommandAckMsg{acked_seq, acked_type, result});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("acked_seq"), py::arg("acked_type"), py::arg("result"));
  m.def(
      "encode_ping",
      [](uint32_t seq, uint64_t t, uint64_t host_send_us) {
        return fixed_frame<fw::PingMsg, fw::encode_ping>(fw::kMsgPing, seq, t, fw::PingMsg{host_send_us});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("host_send_us"));
  m.def(
      "encode_pong",
      [](uint32_t seq, uint64_t t, uint64_t host_send_us, uint64_t robot_receive_us) {
        return fixed_frame<fw::PongMsg, fw::encode_pong>(fw::kMsgPong, seq, t, fw::PongMsg{host_send_us, robot_receive_us});
      },
      py::arg("seq"), py::arg("time_us"), py::arg("host_send_us"), py::arg("robot_receive_us"));
  m.def(
      "encode_frame",
      [](uint8_t type, uint32_t seq, uint64_t t, const py::buffer& payload) {
        const BytesView v = view(payload, "payload");
        return frame(type, seq, t, v.data, v.size);
      },
      py::arg("type"), py::arg("seq"), py::arg("time_us"), py::arg("payload"));

  py::class_<fw::CommandGuard>(m, "CommandGuard", "Robot-side HMAC and replay check of motion commands.")
      .def(py::init([](const std::optional<py::bytes>& key) {
             auto g = std::make_unique<fw::CommandGuard>();
             if (key) {
               const std::string k = *key;
               if (!g->set_key(reinterpret_cast<const uint8_t*>(k.data()), k.size()))
                 throw py::value_error("key must be 1 to 64 bytes");
             }
             return g;
           }),
           py::arg("key") = py::none())
      .def(
          "check",
          [](fw::CommandGuard& g, uint8_t type, uint32_t seq, const py::buffer& payload) {
            const BytesView v = view(payload, "payload");
            if (v.size > fw::kMaxPayload) return static_cast<uint8_t>(fw::kAckInvalid);
            fw::FrameView f{};
            f.header.version = fw::kProtocolVersion;
            f.header.type = type;
            f.header.length = static_cast<uint16_t>(v.size);
            f.header.seq = seq;
            f.payload = v.data;
            return g.check(f);
          },
          py::arg("type"), py::arg("seq"), py::arg("payload"))
      .def_property_readonly("key_required", &fw::CommandGuard::key_required)
      .def_property_readonly("failures", &fw::CommandGuard::failures);

  py::dict types;
  types["LIDAR_SAMPLES"] = static_cast<int>(fw::kMsgLidarSamples);
  types["GYRO"] = static_cast<int>(fw::kMsgGyro);
  types["ENCODERS"] = static_cast<int>(fw::kMsgEncoders);
  types["STATUS"] = static_cast<int>(fw::kMsgStatus);
  types["COMMAND_DISCRETE"] = static_cast<int>(fw::kMsgCommandDiscrete);
  types["COMMAND_VELOCITY"] = static_cast<int>(fw::kMsgCommandVelocity);
  types["COMMAND_ACK"] = static_cast<int>(fw::kMsgCommandAck);
  types["HEARTBEAT"] = static_cast<int>(fw::kMsgHeartbeat);
  types["PING"] = static_cast<int>(fw::kMsgPing);
  types["PONG"] = static_cast<int>(fw::kMsgPong);
  m.attr("PROTOCOL_MESSAGE_TYPES") = types;
  m.attr("PROTOCOL_VERSION") = fw::kProtocolVersion;
  m.attr("PROTOCOL_MAX_PAYLOAD") = fw::kMaxPayload;
  m.attr("PROTOCOL_MAX_SAMPLES_PER_BATCH") = fw::kMaxSamplesPerBatch;
  m.attr("PROTOCOL_SYNC") = py::bytes("\xEB\x90", 2);
}

}  // namespace lidarmap_py
