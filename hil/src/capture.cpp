#include "gyroless/hil/capture.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/hil/output.hpp"

#include <spdlog/fmt/fmt.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <utility>
#include <vector>

namespace gyroless::hil {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

void append_value(std::string& out, double v) {
  out += ',';
  if (std::isnan(v)) {
    out += "nan";
  } else if (std::isinf(v)) {
    out += v > 0 ? "inf" : "-inf";
  } else {
    append_number(out, v);
  }
}

}  // namespace

int run_decode(const std::string& path, int node_id) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "decode: cannot open %s\n", path.c_str());
    return 66;
  }
  CaptureSettings s;
  s.node_id = static_cast<std::uint8_t>(node_id);
  const CaptureResult r = read_capture(in, path, s, [](const std::string& m) {
    std::fprintf(stderr, "decode: %s\n", m.c_str());
  });
  std::fputs(r.rates_csv.c_str(), stdout);
  if (r.read_error) return 74;
  return r.bad_lines + r.bad_frames > 0 ? 65 : 0;
}

bool looks_like_candump(const std::string& path) {
  if (path.size() >= 4 && path.compare(path.size() - 4, 4, ".log") == 0) return true;
  std::ifstream in(path, std::ios::binary);
  return in && in.peek() == '(';
}

CaptureResult read_capture(std::istream& in, const std::string& name,
                           const CaptureSettings& settings, const CaptureMessageSink& on_error) {
  CaptureResult r;
  const auto report = [&](const std::string& m) {
    if (on_error) on_error(m);
  };
  std::vector<std::string> rs_rows;  // rows from rate-state frames (no newline yet)
  // The roll-state frame that followed each row's rate-state frame (same counter and time).
  std::vector<std::optional<std::pair<double, double>>> rs_roll;
  std::string canas_rows;  // rows from CANaerospace groups
  const std::array<std::uint16_t, 6> ids = settings.canas.in_order();

  // Rate state: unwrap the 32-bit microsecond timestamp; drop frames that go back in time.
  std::uint64_t high = 0;
  std::optional<std::uint32_t> last_ts;
  std::optional<std::uint16_t> last_counter;
  std::uint64_t last_us = 0;
  bool have_rs = false;

  // CANaerospace: the group of messages sharing a timestamp.
  std::uint64_t group_ts = 0;
  bool group_open = false;
  std::array<double, 6> group{};
  std::array<bool, 6> seen{};
  const auto flush_group = [&]() {
    if (!group_open) return;
    bool all = true;
    for (bool s : seen) all = all && s;
    if (all) {
      append_time(canas_rows, static_cast<double>(group_ts) * 1e-6);
      for (double v : group) append_value(canas_rows, v);
      canas_rows += '\n';
    }
    group_open = false;
    seen = {};
  };

  can::CandumpReader reader(in, name);
  can::LogRecord rec;
  std::string error;
  bool first_output = true;
  for (bool more = true; more;) {
    switch (reader.next(rec, error)) {
      case can::CandumpReader::Status::kBadLine:
        ++r.bad_lines;
        report(error);
        continue;
      case can::CandumpReader::Status::kReadError:
        r.read_error = true;
        report(error);
        more = false;
        continue;
      case can::CandumpReader::Status::kEnd: more = false; continue;
      case can::CandumpReader::Status::kRecord: break;
    }
    ++r.lines;
    const can::Frame& f = rec.frame;
    const can::IdInfo info = can::classify(f);
    const std::string where = fmt::format("{}:{}: ", name, reader.line());
    const auto note_output = [&]() {
      const double s = static_cast<double>(rec.timestamp_us) * 1e-6;
      if (first_output) r.first_log_s = s;
      first_output = false;
      r.last_log_s = s;
    };
    if (info.type == can::FrameType::kRateState && info.source == settings.node_id) {
      can::RateState s;
      const can::Reject why = can::decode_rate_state(f, s);
      if (why != can::Reject::kNone) {
        ++r.bad_frames;
        report(where + "rate-state frame rejected: " + can::to_string(why));
        continue;
      }
      note_output();
      if (last_ts && s.timestamp_us < *last_ts && *last_ts - s.timestamp_us > 0x80000000u)
        high += 1ull << 32;  // wrapped
      const std::uint64_t us = high + s.timestamp_us;
      if (have_rs && us < last_us) {
        ++r.out_of_order;
        report(where + fmt::format("rate-state frame at t = {} us is older than the previous "
                                   "one ({} us): dropped",
                                   us, last_us));
        continue;
      }
      if (last_counter) {
        const auto gap = static_cast<std::uint16_t>(s.counter - *last_counter);
        if (gap > 1) r.counter_gaps += gap - 1u;
      }
      last_counter = s.counter;
      last_ts = s.timestamp_us;
      last_us = us;
      have_rs = true;
      ++r.rate_state_frames;
      r.clusters_fused.push_back(s.clusters_fused);
      r.flags.push_back(s.flags);
      std::string row;
      append_time(row, static_cast<double>(us) * 1e-6);
      for (float v : s.w) append_value(row, v);
      for (float v : s.alpha) append_value(row, v);
      for (float v : s.w_sigma) append_value(row, v);
      for (float v : s.alpha_sigma) append_value(row, v);
      row += fmt::format(",{},{},{}", s.clusters_fused, static_cast<int>(s.quality), s.flags);
      rs_rows.push_back(std::move(row));
      rs_roll.emplace_back();
      continue;
    }
    if (info.type == can::FrameType::kRollState && info.source == settings.node_id) {
      can::RollState s;
      const can::Reject why = can::decode_roll_state(f, s);
      if (why != can::Reject::kNone) {
        ++r.bad_frames;
        report(where + "roll-state frame rejected: " + can::to_string(why));
        continue;
      }
      note_output();
      ++r.roll_state_frames;
      // It belongs to the rate-state frame just before it (same counter and time); one
      // without (rate_state = false, or its rate state lost) has no row to go to.
      if (!rs_roll.empty() && !rs_roll.back() && last_counter == s.counter &&
          last_ts == s.timestamp_us) {
        rs_roll.back() = std::make_pair(s.roll, static_cast<double>(s.roll_sigma));
      } else {
        ++r.roll_state_unpaired;
      }
      continue;
    }
    if (info.type == can::FrameType::kHealth && info.source == settings.node_id) {
      can::Health h;
      const can::Reject why = can::decode_health(f, h);
      if (why != can::Reject::kNone) {
        ++r.bad_frames;
        report(where + "health frame rejected: " + can::to_string(why));
        continue;
      }
      ++r.health_frames;
      if (!r.last_health || h.first_index == 0 || h.frames_received >= r.last_health->frames_received)
        r.last_health = h;
      continue;
    }
    if (!f.extended && !f.fd && !f.error && !f.remote) {
      std::size_t axis = ids.size();
      for (std::size_t i = 0; i < ids.size(); ++i)
        if (ids[i] != 0 && ids[i] == f.id) axis = i;
      if (axis < ids.size()) {
        can::CanasMessage m;
        const can::Reject why = can::decode_canas_float(f, m);
        if (why != can::Reject::kNone || m.node_id != settings.node_id) {
          ++r.bad_frames;
          report(where + "CANaerospace message rejected: " +
                 (why != can::Reject::kNone ? std::string(can::to_string(why))
                                            : fmt::format("node id {} is not the daemon's {}",
                                                          m.node_id, settings.node_id)));
          continue;
        }
        note_output();
        ++r.canas_frames;
        if (group_open && rec.timestamp_us != group_ts) flush_group();
        if (!group_open) {
          group_open = true;
          group_ts = rec.timestamp_us;
        }
        group[axis] = static_cast<double>(m.value) * kDegToRad;
        seen[axis] = true;
        continue;
      }
    }
    ++r.other_frames;
  }
  flush_group();

  if (r.rate_state_frames > 0) {
    r.used_rate_state = true;
    const bool roll = r.roll_state_frames > r.roll_state_unpaired;  // some went to a row
    r.roll_columns = roll;
    r.rates_csv =
        "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,"
        "clusters,quality,flags";
    r.rates_csv += roll ? ",roll,sigma_roll\n" : "\n";
    for (std::size_t i = 0; i < rs_rows.size(); ++i) {
      r.rates_csv += rs_rows[i];
      if (roll) {
        const double nan = std::nan("");
        append_value(r.rates_csv, rs_roll[i] ? rs_roll[i]->first : nan);
        append_value(r.rates_csv, rs_roll[i] ? rs_roll[i]->second : nan);
      }
      r.rates_csv += '\n';
    }
  } else {
    r.rates_csv = "t,p,q,r,pdot,qdot,rdot\n";
    r.rates_csv += canas_rows;
  }
  return r;
}

}  // namespace gyroless::hil
