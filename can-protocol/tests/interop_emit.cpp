// Interop helper for tests/interop_check.py (not a GoogleTest).
//
//   can_interop_emit emit FRAMES.json FRAMES.log
//       Encodes a set of frames of every kind with our encoders, decodes them with our
//       decoders, and writes the frames with our decoded values, by DBC signal name, as JSON,
//       and the same frames as a candump log.
//   can_interop_emit parse LOG PARSED.json
//       Parses a candump log (e.g. written by python-can) with our reader and writes the
//       records (or the error lines) as JSON.
#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace can = gyroless::can;

namespace {

std::string num(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string hex(const can::Frame& f) {
  std::string s;
  char b[3];
  for (std::size_t i = 0; i < f.len; ++i) {
    std::snprintf(b, sizeof b, "%02X", f.data[i]);
    s += b;
  }
  return s;
}

struct Entry {
  can::Frame frame;
  std::string kind;
  std::vector<std::pair<std::string, double>> signals;
};

constexpr const char* kSensors[7] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
constexpr const char* kAxes = "xyz";

std::string channel_name(std::size_t c) {
  return std::string(kSensors[c / 3]) + kAxes[c % 3];
}

// Signals of the 64-byte sample payload, keyed as in the DBC (byte offset -> names).
std::vector<std::pair<std::string, double>> sample_signals(const can::SamplePayload& s,
                                                           std::size_t from, std::size_t to,
                                                           std::uint32_t crc) {
  // (offset, name, value) of every signal; a segment keeps those with from <= offset < to.
  std::vector<std::tuple<std::size_t, std::string, double>> all;
  all.emplace_back(0, "Version", s.version);
  all.emplace_back(1, "PhaseX", can::phase_from_fraction(s.phase[0]));
  all.emplace_back(4, "Timestamp", s.timestamp_us);
  all.emplace_back(8, "PhaseY", can::phase_from_fraction(s.phase[1]));
  all.emplace_back(11, "PhaseZ", can::phase_from_fraction(s.phase[2]));
  all.emplace_back(14, "Counter", s.counter);
  for (std::size_t i = 0; i < 7; ++i) {
    all.emplace_back(16, std::string("Sat_") + kSensors[i], (s.status & can::status_saturated(i)) ? 1 : 0);
    all.emplace_back(16, std::string("Fault_") + kSensors[i], (s.status & can::status_fault(i)) ? 1 : 0);
  }
  all.emplace_back(16, "DriveLocked", (s.status & can::kStatusDriveLocked) ? 1 : 0);
  all.emplace_back(16, "ClockSynced", (s.status & can::kStatusClockSynced) ? 1 : 0);
  for (std::size_t c = 0; c < can::kSampleChannels; ++c) {
    all.emplace_back(18 + 2 * c, channel_name(c), s.counts[c]);
  }
  all.emplace_back(60, "Crc", crc);
  std::vector<std::pair<std::string, double>> out;
  for (const auto& [off, name, value] : all) {
    if (off >= from && off < to) out.emplace_back(name, value);
  }
  return out;
}

std::uint32_t crc_of(const can::Frame& f) {
  return static_cast<std::uint32_t>(f.data[60]) | (static_cast<std::uint32_t>(f.data[61]) << 8) |
         (static_cast<std::uint32_t>(f.data[62]) << 16) | (static_cast<std::uint32_t>(f.data[63]) << 24);
}

void add_sample(std::vector<Entry>& out, std::uint16_t cluster, const can::SamplePayload& s) {
  const can::Frame fd = can::make_sample_frame(cluster, s);
  can::SamplePayload d;
  if (can::decode_sample_payload(cluster, fd.payload(), d) != can::Reject::kNone) std::abort();
  const std::uint32_t crc = crc_of(fd);
  out.push_back({fd, "sample", sample_signals(d, 0, 64, crc)});
  const auto seg = can::make_sample_segments(cluster, s);
  for (std::size_t k = 0; k < seg.size(); ++k) {
    // In a segment the DBC signals sit at offset - 8k; names are the same.
    out.push_back({seg[k], "segment", sample_signals(d, 8 * k, 8 * k + 8, crc)});
  }
}

void add_rate_state(std::vector<Entry>& out, std::uint8_t node, const can::RateState& s) {
  const can::Frame f = can::make_rate_state(node, s);
  can::RateState d;
  if (can::decode_rate_state(f, d) != can::Reject::kNone) std::abort();
  std::vector<std::pair<std::string, double>> sig{
      {"Version", d.version}, {"Quality", static_cast<double>(d.quality)},
      {"ClustersFused", d.clusters_fused}, {"ClustersConfigured", d.clusters_configured},
      {"Counter", d.counter}, {"Flags", d.flags}, {"Timestamp", d.timestamp_us},
      {"Crc", crc_of(f)}};
  const char* axes[3] = {"P", "Q", "R"};
  for (std::size_t j = 0; j < 3; ++j) {
    sig.emplace_back(axes[j], d.w[j]);
    sig.emplace_back(std::string(axes[j]) + "Dot", d.alpha[j]);
    sig.emplace_back(std::string("Sigma") + axes[j], d.w_sigma[j]);
    sig.emplace_back(std::string("Sigma") + axes[j] + "Dot", d.alpha_sigma[j]);
  }
  out.push_back({f, "rate-state", sig});
}

void add_roll_state(std::vector<Entry>& out, std::uint8_t node, const can::RollState& s) {
  const can::Frame f = can::make_roll_state(node, s);
  can::RollState d;
  if (can::decode_roll_state(f, d) != can::Reject::kNone) std::abort();
  out.push_back({f, "roll-state",
                 {{"Version", d.version}, {"Quality", static_cast<double>(d.quality)},
                  {"Counter", d.counter}, {"Flags", d.flags}, {"Reserved", 0},
                  {"Timestamp", d.timestamp_us}, {"SigmaRoll", d.roll_sigma},
                  {"Roll", d.roll}, {"RollWrapped", d.roll_wrapped}, {"Crc", crc_of(f)}}});
}

void add_health(std::vector<Entry>& out, std::uint8_t node, const can::Health& h) {
  const can::Frame f = can::make_health(node, h);
  can::Health d;
  if (can::decode_health(f, d) != can::Reject::kNone) std::abort();
  std::vector<std::pair<std::string, double>> sig{
      {"Version", d.version}, {"DaemonState", static_cast<double>(d.state)},
      {"Counter", d.counter}, {"ClustersConfigured", d.clusters_configured},
      {"FirstIndex", d.first_index}, {"Reserved", 0},
      {"FramesReceived", d.frames_received}, {"FramesRejected", d.frames_rejected},
      {"SamplesMissing", d.samples_missing}, {"EstimatesPublished", d.estimates_published},
      {"Crc", crc_of(f)}};
  for (std::size_t i = 0; i < can::kHealthEntries; ++i) {
    const std::string e = "E" + std::to_string(i) + "_";
    sig.emplace_back(e + "ClusterId", d.entries[i].cluster_id);
    sig.emplace_back(e + "State", static_cast<double>(d.entries[i].state));
    sig.emplace_back(e + "Problems", d.entries[i].problem_mask);
  }
  out.push_back({f, "health", sig});
}

void add_canas(std::vector<Entry>& out, std::uint16_t id, const char* name, std::uint8_t node,
               std::uint8_t code, float value) {
  const can::Frame f = can::make_canas_float(id, node, code, value);
  can::CanasMessage m;
  if (can::decode_canas_float(f, m) != can::Reject::kNone) std::abort();
  out.push_back({f, "canaerospace",
                 {{"NodeId", m.node_id}, {"DataType", m.data_type}, {"ServiceCode", m.service_code},
                  {"MessageCode", m.message_code}, {name, m.value}}});
}

std::vector<Entry> make_entries() {
  std::vector<Entry> out;
  std::mt19937 rng(2024);
  for (std::uint16_t cluster = 1; cluster <= 4; ++cluster) {
    for (int n = 0; n < 6; ++n) {
      can::SamplePayload s;
      s.counter = static_cast<std::uint16_t>(rng());
      s.timestamp_us = static_cast<std::uint32_t>(rng());
      s.status = static_cast<std::uint16_t>(rng());
      for (auto& p : s.phase) p = static_cast<std::uint32_t>(rng()) & can::kPhaseMask;
      for (auto& c : s.counts) c = static_cast<std::int16_t>(static_cast<std::uint16_t>(rng()));
      if (n == 0) {  // extremes
        s.phase = {0, can::kPhaseMask, 1u << 23};
        s.status = 0xFFFF;
        s.counter = 0xFFFF;
        s.timestamp_us = 0xFFFFFFFFu;
        for (std::size_t c = 0; c < s.counts.size(); ++c) {
          s.counts[c] = static_cast<std::int16_t>(c % 3 == 0 ? -32768 : (c % 3 == 1 ? 32767 : -1));
        }
      }
      if (n == 1) {
        s.status = 0;
        s.counts = {};
      }
      add_sample(out, cluster, s);
    }
  }
  for (std::uint8_t node = 1; node <= 2; ++node) {
    std::uniform_real_distribution<float> u(-50.0F, 50.0F);
    for (int n = 0; n < 5; ++n) {
      can::RateState s;
      s.quality = static_cast<gyroless::Quality>(n % 3);
      s.clusters_fused = static_cast<std::uint8_t>(n);
      s.clusters_configured = 4;
      s.counter = static_cast<std::uint16_t>(rng());
      s.flags = static_cast<std::uint16_t>(rng());
      s.timestamp_us = static_cast<std::uint32_t>(rng());
      for (std::size_t j = 0; j < 3; ++j) {
        s.w[j] = u(rng);
        s.alpha[j] = 100.0F * u(rng);
        s.w_sigma[j] = std::abs(u(rng)) * 1e-3F;
        s.alpha_sigma[j] = std::abs(u(rng));
      }
      if (n == 2) s.w = {std::numeric_limits<float>::quiet_NaN(), 0.0F, -0.0F};
      add_rate_state(out, node, s);
    }
    for (int n = 0; n < 5; ++n) {
      gyroless::Estimate e;
      e.t = static_cast<double>(rng() % 100000) * 1e-3;
      e.quality = static_cast<gyroless::Quality>(n % 3);
      e.flags = static_cast<std::uint32_t>(rng());
      // Many turns (float64 keeps them), negative, tiny, and NaN (invalid estimate).
      const double rolls[5] = {6.0e6 + 0.123456789, -42.5, 1e-9, 3.0, 0.0};
      can::RollValue r{rolls[n], 1e-3 * (n + 1)};
      add_roll_state(out, node, can::roll_state_from(e, r, static_cast<std::uint16_t>(rng())));
    }
    for (const int page : {0, 9, 18}) {
      const auto first = static_cast<std::uint8_t>(page);
      can::Health h;
      h.state = static_cast<can::DaemonState>(first % 5);
      h.clusters_configured = 20;
      h.first_index = first;
      h.frames_received = static_cast<std::uint32_t>(rng());
      h.frames_rejected = static_cast<std::uint32_t>(rng());
      h.samples_missing = static_cast<std::uint32_t>(rng());
      h.estimates_published = static_cast<std::uint32_t>(rng());
      for (std::size_t i = 0; i < h.entry_count(); ++i) {
        h.entries[i].cluster_id = static_cast<std::uint16_t>(rng());
        h.entries[i].state = static_cast<can::ClusterState>(rng() % 6);
        h.entries[i].problem_mask = static_cast<std::uint8_t>(rng() & 0x7F);
      }
      add_health(out, node, h);
    }
  }
  const std::pair<std::uint16_t, const char*> canas[] = {
      {303, "BodyPitchRate"}, {304, "BodyRollRate"}, {305, "BodyYawRate"},
      {1800, "BodyPitchAccel"}, {1801, "BodyRollAccel"}, {1802, "BodyYawAccel"},
      {312, "BodyRollAngle"}};
  const float values[] = {0.0F, 1.0F, -1.5F, 123.456F, -98765.4F, 1e-7F};
  std::uint8_t code = 250;  // wraps past 255
  for (const auto& [id, name] : canas) {
    for (const float v : values) add_canas(out, id, name, 1, code++, v);
  }
  return out;
}

int emit(const char* json_path, const char* log_path) {
  const std::vector<Entry> entries = make_entries();
  std::FILE* log = std::fopen(log_path, "w");
  if (log == nullptr) return 2;
  can::CandumpWriter writer(log);
  std::ofstream json(json_path);
  json << "[\n";
  std::uint64_t t = 1700000000000000u;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const Entry& e = entries[i];
    t += 250 + i % 7;
    if (!writer.write(t, i % 2 ? "can0" : "vcan1", e.frame)) return 3;
    json << "{\"kind\":\"" << e.kind << "\",\"id\":" << e.frame.id
         << ",\"extended\":" << (e.frame.extended ? "true" : "false")
         << ",\"fd\":" << (e.frame.fd ? "true" : "false")
         << ",\"brs\":" << ((e.frame.fd_flags & can::kFdFlagBrs) ? "true" : "false")
         << ",\"timestamp_us\":" << t << ",\"iface\":\"" << (i % 2 ? "can0" : "vcan1")
         << "\",\"data\":\"" << hex(e.frame) << "\",\"signals\":{";
    for (std::size_t k = 0; k < e.signals.size(); ++k) {
      json << (k ? "," : "") << '"' << e.signals[k].first << "\":" << num(e.signals[k].second);
    }
    json << "}}" << (i + 1 < entries.size() ? ",\n" : "\n");
  }
  json << "]\n";
  std::fclose(log);
  return json.good() ? 0 : 4;
}

int parse(const char* log_path, const char* json_path) {
  std::ifstream in(log_path);
  if (!in) return 2;
  can::CandumpReader reader(in, log_path);
  std::ofstream json(json_path);
  json << "{\"records\":[\n";
  can::LogRecord r;
  std::string err;
  std::vector<std::string> errors;
  bool first = true;
  for (;;) {
    const auto st = reader.next(r, err);
    if (st == can::CandumpReader::Status::kEnd) break;
    if (st == can::CandumpReader::Status::kReadError) return 3;
    if (st == can::CandumpReader::Status::kBadLine) {
      errors.push_back(err);
      continue;
    }
    json << (first ? "" : ",\n") << "{\"timestamp_us\":" << r.timestamp_us << ",\"iface\":\""
         << r.interface() << "\",\"id\":" << r.frame.id
         << ",\"extended\":" << (r.frame.extended ? "true" : "false")
         << ",\"fd\":" << (r.frame.fd ? "true" : "false")
         << ",\"remote\":" << (r.frame.remote ? "true" : "false")
         << ",\"fd_flags\":" << static_cast<int>(r.frame.fd_flags) << ",\"data\":\""
         << hex(r.frame) << "\"}";
    first = false;
  }
  json << "\n],\"errors\":[";
  for (std::size_t i = 0; i < errors.size(); ++i) json << (i ? "," : "") << '"' << errors[i] << '"';
  json << "]}\n";
  return json.good() ? 0 : 4;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::string(argv[1]) == "emit") return emit(argv[2], argv[3]);
  if (argc == 4 && std::string(argv[1]) == "parse") return parse(argv[2], argv[3]);
  std::fprintf(stderr, "usage: %s emit FRAMES.json FRAMES.log | parse LOG PARSED.json\n", argv[0]);
  return 64;
}
