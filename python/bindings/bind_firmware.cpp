// The firmware's portable codec and X4 decoder for the host (lidarmap.x4, lidarmap.protocol):
// the very code the robot runs, so host and robot cannot disagree about the wire.
// The frames' side (decoding into dicts, encode_message, PROTOCOL_MESSAGES) is generated from
// the firmware's message table, lidarmap_fw/messages.hpp, as the firmware's codec is.
// Each bound decoder serialises its calls with a mutex, always taken with the GIL released
// (so two threads can never deadlock on it and the decoding itself runs without the GIL):
// a decoder fed from several threads at once stays consistent and never crashes.
#include <pybind11/stl.h>

#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common.hpp"
#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/bridge.hpp"
#include "lidarmap_fw/gyro.hpp"
#include "lidarmap_fw/motor.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/robot.hpp"
#include "lidarmap_fw/text.hpp"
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

py::value_error key_error() {
  return py::value_error("key must be 1 to " + std::to_string(fw::kMaxKeySize) + " bytes");
}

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

// Runs fn() holding `mu`, the GIL released while waiting and while running.
template <typename Fn>
auto locked(std::mutex& mu, Fn fn) -> decltype(fn()) {
  py::gil_scoped_release release;
  std::lock_guard<std::mutex> lock(mu);
  return fn();
}

class PyX4Decoder {
 public:
  py::list feed(const py::buffer& data) {
    const BytesView v = view(data, "data");
    const std::vector<uint8_t> bytes(v.data, v.data + v.size);  // the caller's buffer may change once the GIL is released
    X4Collect c;
    locked(mu_, [&] { decoder_.feed(bytes.data(), bytes.size(), c); });
    py::list out;
    for (const DecodedX4& p : c.packets) {
      py::object rate = p.zero && p.freq_decihertz > 0 ? py::object(py::float_(p.freq_decihertz / 10.0))
                                                        : py::object(py::none());
      out.append(py::make_tuple(p.zero, to_array(p.angles), to_array(p.ranges), rate));
    }
    return out;
  }
  void reset() { locked(mu_, [&] { decoder_.reset(); }); }
  uint32_t packets() { return locked(mu_, [&] { return decoder_.packets(); }); }
  uint32_t checksum_errors() { return locked(mu_, [&] { return decoder_.checksum_errors(); }); }
  uint32_t dropped_bytes() { return locked(mu_, [&] { return decoder_.dropped_bytes(); }); }
  size_t pending_bytes() { return locked(mu_, [&] { return decoder_.pending_bytes(); }); }

 private:
  std::mutex mu_;
  fw::X4Decoder decoder_;
};

struct PyLineParser {
  std::mutex mu;
  fw::LineCommandParser parser;
};

struct PyGuard {
  std::mutex mu;
  fw::CommandGuard guard;
};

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

// A frame decoded into the firmware's own message structs (under the decoder's lock); the
// Python dict is built from them afterwards, with the GIL. Both steps, like the encoder
// below, are generated from the firmware's message table (lidarmap_fw/messages.hpp).
struct Decoded {
  RawFrame f;
  enum Kind { kOk, kMalformed, kUnknown } kind = kUnknown;
#define LIDARMAP_PY_MEMBER(NAME, Kind, code, Name, snake, layout, FIELDS) fw::Name##Msg snake{};
  LIDARMAP_FW_MESSAGES(LIDARMAP_PY_MEMBER)
#undef LIDARMAP_PY_MEMBER
};

Decoded decode_frame(RawFrame&& raw) {
  Decoded d;
  d.f = std::move(raw);
  const uint8_t* p = d.f.payload.data();
  const size_t n = d.f.payload.size();
  bool ok = false;
  switch (d.f.header.type) {
#define LIDARMAP_PY_DECODE(NAME, Kind, code, Name, snake, layout, FIELDS) \
  case fw::kMsg##Kind:                                                     \
    ok = fw::decode_##snake(p, n, &d.snake);                               \
    break;
    LIDARMAP_FW_MESSAGES(LIDARMAP_PY_DECODE)
#undef LIDARMAP_PY_DECODE
    default:
      d.kind = Decoded::kUnknown;
      return d;
  }
  d.kind = ok ? Decoded::kOk : Decoded::kMalformed;
  return d;
}

// A field in the units of its Python view: the wire value / scale (the value itself at 1).
template <typename T>
py::object view_of(T wire, double scale) {
  if (scale == 1.0) return py::cast(wire);
  return py::float_(static_cast<double>(wire) / scale);
}

class PyFrameDecoder {
 public:
  explicit PyFrameDecoder(size_t capacity) : buffer_(checked(capacity)), decoder_(buffer_.data(), capacity) {}
  static size_t checked(size_t capacity) {
    if (capacity < fw::kFrameOverhead || capacity > fw::kMaxFrameSize)
      throw py::value_error("capacity must be " + std::to_string(fw::kFrameOverhead) + " to " +
                            std::to_string(fw::kMaxFrameSize) + " bytes (the longest frame), got " +
                            std::to_string(capacity));
    return capacity;
  }

  py::list feed(const py::buffer& data) {
    const BytesView v = view(data, "data");
    const std::vector<uint8_t> bytes(v.data, v.data + v.size);  // the caller's buffer may change once the GIL is released
    std::vector<Decoded> decoded;
    locked(mu_, [&] {
      FrameCollect c;
      decoder_.feed(bytes.data(), bytes.size(), c);
      for (RawFrame& f : c.frames) {
        decoded.push_back(decode_frame(std::move(f)));
        if (decoded.back().kind == Decoded::kMalformed) ++malformed_;
        if (decoded.back().kind == Decoded::kUnknown) ++unknown_;
      }
    });
    py::list out;
    for (const Decoded& d : decoded)
      if (d.kind == Decoded::kOk) out.append(to_dict(d));
    return out;
  }
  fw::FrameDecoderStats stats() { return locked(mu_, [&] { return decoder_.stats(); }); }
  size_t pending() { return locked(mu_, [&] { return decoder_.pending_bytes(); }); }
  uint32_t malformed() { return locked(mu_, [&] { return malformed_; }); }
  uint32_t unknown() { return locked(mu_, [&] { return unknown_; }); }

 private:
  static py::dict to_dict(const Decoded& m);
  std::mutex mu_;
  std::vector<uint8_t> buffer_;
  fw::FrameDecoder decoder_;
  // Frames whose payload does not fit their type, and frames of unknown types.
  uint32_t malformed_ = 0;
  uint32_t unknown_ = 0;
};

py::dict PyFrameDecoder::to_dict(const Decoded& m) {
  const RawFrame& f = m.f;
  const uint8_t* p = f.payload.data();
  const size_t n = f.payload.size();
  py::dict d;
  d["type"] = f.header.type;
  d["seq"] = f.header.seq;
  d["time_us"] = f.header.time_us;
  switch (f.header.type) {
#define LIDARMAP_PY_VIEW(wire, name, view, scale, unit, lo, hi) d[#view] = view_of(msg.name, scale);
#define LIDARMAP_PY_TO_DICT(NAME, Kind, code, Name, snake, layout, FIELDS) \
  case fw::kMsg##Kind: {                                                   \
    const fw::Name##Msg& msg = m.snake;                                    \
    FIELDS(LIDARMAP_PY_VIEW)                                               \
    (void)msg;                                                             \
    break;                                                                 \
  }
    LIDARMAP_FW_MESSAGES(LIDARMAP_PY_TO_DICT)
#undef LIDARMAP_PY_TO_DICT
#undef LIDARMAP_PY_VIEW
    default:
      break;
  }
  if (f.header.type == fw::kMsgLidarSamples) {
    // A batch: its count becomes the arrays' length, its records the arrays (the angle and
    // distance conversions are the firmware's own, as the encoder's).
    const size_t count = m.lidar_samples.count;
    PyDict_DelItemString(d.ptr(), "count");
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
  }
  const size_t body = fw::command_body_size(f.header.type);
  if (fw::is_command(f.header.type)) {
    // A command: its tag, when it has one, and the payload CommandGuard.check authenticates.
    d["tag"] = n == body + fw::kTagSize ? py::object(to_bytes(p + body, fw::kTagSize)) : py::object(py::none());
    d["payload"] = to_bytes(p, n);
  }
  return d;
}

py::bytes frame(uint8_t type, uint32_t seq, uint64_t time_us, const uint8_t* payload, size_t n) {
  std::vector<uint8_t> out(n + fw::kFrameOverhead);
  const size_t size = fw::encode_frame(out.data(), out.size(), type, seq, time_us, payload, n);
  if (size == 0)
    throw py::value_error("payload longer than the protocol's " + std::to_string(fw::kMaxPayload) + " bytes");
  return to_bytes(out.data(), size);
}

// Builds a command's payload: body, then the tag when a key is given.
py::bytes command_frame(uint8_t type, uint32_t seq, uint64_t time_us, const std::vector<uint8_t>& body,
                        const std::optional<py::bytes>& key) {
  std::vector<uint8_t> payload = body;
  if (key) {
    const std::string k = *key;
    if (k.empty() || k.size() > fw::kMaxKeySize) throw key_error();
    uint8_t tag[fw::kTagSize];
    fw::command_tag(reinterpret_cast<const uint8_t*>(k.data()), k.size(), seq, type, body.data(), body.size(), tag);
    payload.insert(payload.end(), tag, tag + fw::kTagSize);
  }
  return frame(type, seq, time_us, payload.data(), payload.size());
}

// encode_message: a frame of any fixed or command message from its fields' wire values, in
// the table's order (lidarmap.link.wire converts the SI views and checks their ranges first;
// the firmware's encoder checks them again and refuses, as on the robot).
#define LIDARMAP_PY_FROM_TUPLE(wire, name, ...) m.name = values[i++].cast<fw::wire_type::wire>();
#define LIDARMAP_PY_FIELD_COUNT(...) +1
#define LIDARMAP_PY_ENCODE_BODY(NAME, Name, snake, FIELDS)                                                  \
  fw::Name##Msg m{};                                                                                        \
  const size_t fields = 0 FIELDS(LIDARMAP_PY_FIELD_COUNT);                                                  \
  if (values.size() != fields)                                                                              \
    throw py::value_error(std::string(#NAME " has ") + std::to_string(fields) + " fields, got " +          \
                          std::to_string(values.size()) + " values");                                      \
  size_t i = 0;                                                                                             \
  FIELDS(LIDARMAP_PY_FROM_TUPLE)                                                                            \
  (void)i;                                                                                                  \
  uint8_t payload[fw::k##Name##FieldsSize + 1];                                                             \
  const size_t n = fw::encode_##snake(payload, sizeof payload, m);                                          \
  if (n != fw::k##Name##FieldsSize) throw py::value_error(#NAME " field out of its range");
#define LIDARMAP_PY_ENCODE_fixed(NAME, Name, snake, FIELDS)   \
  {                                                           \
    LIDARMAP_PY_ENCODE_BODY(NAME, Name, snake, FIELDS)        \
    if (key) throw py::value_error(#NAME " takes no key");    \
    return frame(type, seq, time_us, payload, n);             \
  }
#define LIDARMAP_PY_ENCODE_command(NAME, Name, snake, FIELDS)                                \
  {                                                                                          \
    LIDARMAP_PY_ENCODE_BODY(NAME, Name, snake, FIELDS)                                       \
    return command_frame(type, seq, time_us, std::vector<uint8_t>(payload, payload + n), key); \
  }
#define LIDARMAP_PY_ENCODE_batch(NAME, Name, snake, FIELDS) \
  throw py::value_error(#NAME " frames are built by encode_" #snake);
#define LIDARMAP_PY_ENCODE(NAME, Kind, code, Name, snake, layout, FIELDS) \
  case fw::kMsg##Kind:                                                    \
    LIDARMAP_PY_ENCODE_##layout(NAME, Name, snake, FIELDS)

py::bytes encode_message(uint8_t type, uint32_t seq, uint64_t time_us, const py::tuple& values,
                         const std::optional<py::bytes>& key) {
  switch (type) {
    LIDARMAP_FW_MESSAGES(LIDARMAP_PY_ENCODE)
    default:
      throw py::value_error("unknown message type " + std::to_string(type));
  }
}
#undef LIDARMAP_PY_ENCODE
#undef LIDARMAP_PY_ENCODE_batch
#undef LIDARMAP_PY_ENCODE_command
#undef LIDARMAP_PY_ENCODE_fixed
#undef LIDARMAP_PY_ENCODE_BODY
#undef LIDARMAP_PY_FIELD_COUNT
#undef LIDARMAP_PY_FROM_TUPLE

// The table itself, for Python: per message its type, view class, layout, fields' size, and
// per field {name, view, wire, size, scale, unit, min, max} (min/max in wire values).
#define LIDARMAP_PY_FIELD(wire, name, view, scale, unit, lo, hi)                                                 \
  {                                                                                                              \
    py::dict f;                                                                                                  \
    f["name"] = #name;                                                                                           \
    f["view"] = #view;                                                                                           \
    f["wire"] = #wire;                                                                                           \
    f["size"] = fw::wire_size::wire;                                                                             \
    f["scale"] = static_cast<double>(scale);                                                                     \
    f["unit"] = unit;                                                                                            \
    f["min"] = py::cast(static_cast<fw::wire_type::wire>(lo));                                                   \
    f["max"] = py::cast(static_cast<fw::wire_type::wire>(hi));                                                   \
    fields.append(f);                                                                                            \
  }
py::list sample_fields() {
  using namespace lidarmap_fw;  // the lists name the firmware's constants unqualified
  py::list fields;
  LIDARMAP_FW_SAMPLE_FIELDS(LIDARMAP_PY_FIELD)
  return fields;
}

py::dict message_table() {
  using namespace lidarmap_fw;
  py::dict table;
#define LIDARMAP_PY_MESSAGE(NAME, Kind, code, Name, snake, layout, FIELDS) \
  {                                                                       \
    py::list fields;                                                      \
    FIELDS(LIDARMAP_PY_FIELD)                                             \
    py::dict msg;                                                         \
    msg["type"] = static_cast<int>(code);                                 \
    msg["name"] = #Name;                                                  \
    msg["snake"] = #snake;                                                \
    msg["layout"] = #layout;                                              \
    msg["size"] = k##Name##FieldsSize;                                    \
    msg["fields"] = fields;                                               \
    table[#NAME] = msg;                                                   \
  }
  LIDARMAP_FW_MESSAGES(LIDARMAP_PY_MESSAGE)
#undef LIDARMAP_PY_MESSAGE
  return table;
}
#undef LIDARMAP_PY_FIELD

}  // namespace

void define_firmware(py::module_& m) {
  // ---------------------------------------------------------------- X4
  py::class_<PyX4Decoder>(m, "X4Decoder", "Incremental YDLiDAR X4 packet decoder (firmware/lib/src/x4.cpp).")
      .def(py::init<>())
      .def("feed", &PyX4Decoder::feed, py::arg("data"),
           "Decode bytes; returns [(zero, angles rad, ranges m, scan_rate Hz or None)].")
      .def("reset", &PyX4Decoder::reset)
      .def_property_readonly("packets", &PyX4Decoder::packets)
      .def_property_readonly("checksum_errors", &PyX4Decoder::checksum_errors)
      .def_property_readonly("dropped_bytes", &PyX4Decoder::dropped_bytes)
      .def_property_readonly("pending_bytes", &PyX4Decoder::pending_bytes);
  m.def(
      "encode_x4_packet",
      [](bool zero, int freq, int first_q6, int last_q6,
         const py::array_t<uint16_t, py::array::c_style | py::array::forcecast>& distances) {
        if (freq < 0 || freq > fw::kX4MaxScanDecihertz)
          throw py::value_error("scan frequency must be 0.." + std::to_string(fw::kX4MaxScanDecihertz) + " (0.1 Hz)");
        if (first_q6 < 0 || first_q6 >= 360 * 64 || last_q6 < 0 || last_q6 >= 360 * 64)
          throw py::value_error("angles must be 0..23039 (1/64 degree)");
        const size_t n = static_cast<size_t>(distances.size());
        if (n < 1 || n > fw::kX4MaxSamples)
          throw py::value_error("an X4 packet holds 1.." + std::to_string(fw::kX4MaxSamples) + " samples");
        uint8_t out[fw::kX4MaxPacketSize];
        const size_t size = fw::encode_x4_packet(out, sizeof out, zero, static_cast<uint8_t>(freq),
                                                 static_cast<uint16_t>(first_q6), static_cast<uint16_t>(last_q6),
                                                 distances.data(), n);
        return to_bytes(out, size);
      },
      py::arg("zero"), py::arg("scan_frequency_decihertz"), py::arg("first_q6"), py::arg("last_q6"),
      py::arg("distances_quarter_mm"), "The bytes of one X4 packet (firmware encode_x4_packet).");
  m.def(
      "gyro_calibration_bias_dps",
      [](const py::array_t<int16_t, py::array::c_style | py::array::forcecast>& raw) {
        const size_t n = static_cast<size_t>(raw.size());
        if (n < 1 || n > 65535) throw py::value_error("the firmware calibrates on 1 to 65535 readings");
        fw::GyroCalibrator cal(static_cast<uint16_t>(n));
        for (size_t i = 0; i < n; ++i) cal.add(raw.data()[i]);
        return cal.bias_dps();
      },
      py::arg("raw"), "The ESP32's gyro bias from its start-up readings (GYRO_ZOUT, LSB), deg/s.");
  m.attr("MPU6050_LSB_PER_DPS") = fw::mpu6050::kLsbPerDps;
  m.def("x4_angle_correction_deg", &fw::x4_angle_correction_deg, py::arg("distance_mm"));
  m.attr("X4_START_SCAN") = to_bytes(fw::kX4CommandStartScan, 2);
  m.attr("X4_STOP") = to_bytes(fw::kX4CommandStop, 2);

  // ---------------------------------------------------------------- frames
  py::class_<PyFrameDecoder>(m, "FrameDecoder", "Incremental decoder of the framed protocol.")
      .def(py::init<size_t>(), py::arg("capacity") = fw::kMaxFrameSize)
      .def("feed", &PyFrameDecoder::feed, py::arg("data"), "Decode bytes; returns message dicts.")
      .def_property_readonly("frames", [](PyFrameDecoder& d) { return d.stats().frames; })
      .def_property_readonly("crc_errors", [](PyFrameDecoder& d) { return d.stats().crc_errors; })
      .def_property_readonly("oversized", [](PyFrameDecoder& d) { return d.stats().oversized; })
      .def_property_readonly("bad_version", [](PyFrameDecoder& d) { return d.stats().bad_version; })
      .def_property_readonly("dropped_bytes", [](PyFrameDecoder& d) { return d.stats().dropped_bytes; })
      .def_property_readonly("pending_bytes", &PyFrameDecoder::pending)
      .def_property_readonly("malformed", &PyFrameDecoder::malformed)
      .def_property_readonly("unknown", &PyFrameDecoder::unknown);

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
        if (n > fw::kMaxSamplesPerBatch)
          throw py::value_error("at most " + std::to_string(fw::kMaxSamplesPerBatch) + " samples per batch");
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
  m.def("encode_message", &encode_message, py::arg("type"), py::arg("seq"), py::arg("time_us"), py::arg("values"),
        py::arg("key") = py::none(),
        "A frame of a fixed or command message from its fields' wire values, in PROTOCOL_MESSAGES order.");
  m.def(
      "encode_frame",
      [](uint8_t type, uint32_t seq, uint64_t t, const py::buffer& payload) {
        const BytesView v = view(payload, "payload");
        return frame(type, seq, t, v.data, v.size);
      },
      py::arg("type"), py::arg("seq"), py::arg("time_us"), py::arg("payload"));

  py::class_<PyGuard>(m, "CommandGuard", "Robot-side HMAC and replay check of motion commands.")
      .def(py::init([](const std::optional<py::bytes>& key) {
             auto g = std::make_unique<PyGuard>();
             if (key) {
               const std::string k = *key;
               if (!g->guard.set_key(reinterpret_cast<const uint8_t*>(k.data()), k.size()))
                 throw key_error();
             }
             return g;
           }),
           py::arg("key") = py::none())
      .def(
          "check",
          [](PyGuard& g, uint8_t type, uint32_t seq, const py::buffer& payload) {
            const BytesView v = view(payload, "payload");
            if (v.size > fw::kMaxPayload) return static_cast<uint8_t>(fw::kAckInvalid);
            std::vector<uint8_t> copy(v.data, v.data + v.size);
            fw::FrameView f{};
            f.header.version = fw::kProtocolVersion;
            f.header.type = type;
            f.header.length = static_cast<uint16_t>(copy.size());
            f.header.seq = seq;
            f.payload = copy.data();
            return locked(g.mu, [&] { return g.guard.check(f); });
          },
          py::arg("type"), py::arg("seq"), py::arg("payload"))
      .def_property_readonly("key_required", [](PyGuard& g) { return locked(g.mu, [&] { return g.guard.key_required(); }); })
      .def_property_readonly("failures", [](PyGuard& g) { return locked(g.mu, [&] { return g.guard.failures(); }); });

  py::class_<PyLineParser>(m, "LineCommandParser", "The firmware's text command line parser.")
      .def(py::init<>())
      .def(
          "push",
          [](PyLineParser& p, uint8_t c) -> py::object {
            int command = -1;
            locked(p.mu, [&] {
              if (p.parser.push(c) == fw::LineCommandParser::kCommand) command = p.parser.command();
            });
            return command < 0 ? py::object(py::none()) : py::object(py::int_(command));
          },
          py::arg("byte"))
      .def_property_readonly("idle", [](PyLineParser& p) { return locked(p.mu, [&] { return p.parser.idle(); }); })
      .def_property_readonly("invalid_lines",
                             [](PyLineParser& p) { return locked(p.mu, [&] { return p.parser.invalid_lines(); }); });
  m.attr("TEXT_MAX_COMMAND_LINE") = py::int_(static_cast<size_t>(fw::LineCommandParser::kMaxLine));

  // The message table and the constants Python takes from it (lidarmap_fw/messages.hpp).
  m.attr("PROTOCOL_MESSAGES") = message_table();
  m.attr("PROTOCOL_SAMPLE_FIELDS") = sample_fields();
  py::dict types;
#define LIDARMAP_PY_TYPE(NAME, Kind, code, ...) types[#NAME] = static_cast<int>(fw::kMsg##Kind);
  LIDARMAP_FW_MESSAGES(LIDARMAP_PY_TYPE)
#undef LIDARMAP_PY_TYPE
  m.attr("PROTOCOL_MESSAGE_TYPES") = types;
  // The named values, {name: value} in wire order.
#define LIDARMAP_PY_VALUES(NAME_, LIST)                                      \
  {                                                                         \
    py::dict values;                                                        \
    LIST(LIDARMAP_PY_VALUE)                                                 \
    m.attr(NAME_) = values;                                                 \
  }
#define LIDARMAP_PY_VALUE(NAME, Name, value) values[#NAME] = static_cast<int>(value);
  LIDARMAP_PY_VALUES("PROTOCOL_ACK_RESULTS", LIDARMAP_FW_ACK_RESULTS)
  LIDARMAP_PY_VALUES("PROTOCOL_DISCRETE_COMMANDS", LIDARMAP_FW_DISCRETE_COMMANDS)
  LIDARMAP_PY_VALUES("PROTOCOL_STATUS_FLAGS", LIDARMAP_FW_STATUS_FLAGS)
  LIDARMAP_PY_VALUES("PROTOCOL_SAMPLE_FLAGS", LIDARMAP_FW_SAMPLE_FLAGS)
#undef LIDARMAP_PY_VALUE
#undef LIDARMAP_PY_VALUES
  m.attr("PROTOCOL_VERSION") = fw::kProtocolVersion;
  m.attr("PROTOCOL_MAX_PAYLOAD") = fw::kMaxPayload;
  m.attr("PROTOCOL_MAX_SAMPLES_PER_BATCH") = fw::kMaxSamplesPerBatch;
  const uint8_t sync[2] = {fw::kSync0, fw::kSync1};
  m.attr("PROTOCOL_SYNC") = to_bytes(sync, 2);
  m.attr("PROTOCOL_FRAME_OVERHEAD") = fw::kFrameOverhead;
  m.attr("PROTOCOL_MAX_FRAME_SIZE") = fw::kMaxFrameSize;
  m.attr("PROTOCOL_TAG_SIZE") = fw::kTagSize;
  m.attr("PROTOCOL_MAX_KEY_SIZE") = fw::kMaxKeySize;
  m.attr("PROTOCOL_MAX_DISCRETE_COMMAND") = fw::kMaxDiscreteCommand;
  m.attr("PROTOCOL_MAX_DISTANCE") = fw::distance_from_wire(fw::kU16Max);  // m

  // The robot's own settings (firmware defaults), SI units.
  const fw::MotorParams mp = fw::default_motor_params();
  const fw::BridgeParams bp = fw::default_bridge_params();
  const fw::RobotParams rp = fw::default_robot_params();
  py::dict robot;
  robot["watchdog"] = bp.watchdog_us * 1e-6;               // s, ESP32 and UNO
  robot["max_wheel_speed"] = static_cast<double>(mp.max_wheel_speed);  // m/s
  robot["wheel_base"] = static_cast<double>(mp.wheel_base);            // m
  robot["dead_band"] = static_cast<double>(mp.dead_band);              // fraction of the top speed
  robot["gyro_period"] = bp.gyro_period_us * 1e-6;         // s between GYRO frames
  robot["status_period"] = bp.status_period_us * 1e-6;     // s between STATUS frames
  robot["encoder_period"] = rp.report_period_us * 1e-6;    // s between ENCODERS frames
  robot["sample_interval"] = bp.sample_interval_us * 1e-6; // s between X4 samples
  robot["text_max_distance"] = bp.text_max_distance_mm / 1000.0;  // m
  robot["gyro_calibration_samples"] = bp.gyro_calibration_samples;
  m.attr("ROBOT_DEFAULTS") = robot;
  m.def(
      "limit_wheel_speeds",
      [](double v, double omega) {
        float l = 0.0f, r = 0.0f;
        fw::limit_wheel_speeds(static_cast<float>(v), static_cast<float>(omega), fw::default_motor_params(), &l, &r);
        return py::make_tuple(l, r);
      },
      py::arg("v"), py::arg("omega"),
      "The firmware's clamp: (left, right) wheel speeds, m/s, a (v m/s, omega rad/s) command drives at.");
}

}  // namespace lidarmap_py
