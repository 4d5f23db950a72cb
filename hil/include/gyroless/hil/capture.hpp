// A captured candump log of gyrolessd's output frames, turned into RATES.csv text for
// `gyroless-hil compare` (docs/hil.md, "Captured candump logs").
//
// Rate-state frames (CAN FD, id rate_state_id(node)) are used when the log has any: each one is
// an estimate at its own sensor timestamp, with sigmas, clusters fused, quality and flags. A log
// without rate-state frames falls back to the CANaerospace FLOAT messages (deg/s, deg/s^2): the
// six messages that share a candump timestamp form one estimate at that time, so this fallback
// only suits logs whose timestamps are sample time (gyrolessd --replay --output OUT.log).
// Roll-state frames (the forward filter's) add the columns roll,sigma_roll to the rate-state
// rows, as in the filter's RATES.csv: each goes to the rate-state frame just before it with
// the same counter and timestamp (nan on rows without one).
// Health frames give the daemon's own counters (the last one seen is kept).
#pragma once

#include "gyroless/can/output.hpp"

#include <cstdint>
#include <functional>
#include <istream>
#include <optional>
#include <string>
#include <vector>

namespace gyroless::hil {

struct CaptureSettings {
  std::uint8_t node_id{1};   // the daemon's [can] node_id
  can::CanasIds canas{};     // the daemon's CANaerospace identifiers
};

struct CaptureResult {
  std::string rates_csv;          // header + one row per estimate, in time order
  bool used_rate_state{false};    // else CANaerospace
  bool roll_columns{false};       // rates_csv ends in roll,sigma_roll (roll-state frames seen)
  std::uint64_t lines{0};         // candump lines read (good ones)
  std::uint64_t bad_lines{0};     // lines that are not candump lines
  std::uint64_t rate_state_frames{0};
  std::uint64_t canas_frames{0};
  std::uint64_t health_frames{0};
  std::uint64_t roll_state_frames{0};
  std::uint64_t roll_state_unpaired{0};  // ... not right after their rate-state frame
  std::uint64_t other_frames{0};   // sample frames and foreign frames (not ours to judge)
  std::uint64_t bad_frames{0};     // rate-state / roll-state / health / CANaerospace ids that fail to decode
  std::uint64_t out_of_order{0};   // rate-state frames older than the previous one (dropped)
  std::uint64_t counter_gaps{0};   // rate-state frames lost, by their counter
  std::optional<can::Health> last_health;
  std::vector<int> clusters_fused;  // per rate-state row of rates_csv
  std::vector<std::uint32_t> flags; // ... and its quality flags
  double first_log_s{0.0};         // candump timestamps of the first and last output frame
  double last_log_s{0.0};
  bool read_error{false};
};

using CaptureMessageSink = std::function<void(const std::string&)>;

/// Reads the whole log. Bad lines and undecodable frames are reported as "file:line: reason"
/// and counted; everything good is kept.
CaptureResult read_capture(std::istream& in, const std::string& name,
                           const CaptureSettings& settings, const CaptureMessageSink& on_error = {});

/// `gyroless-hil decode`: prints read_capture()'s RATES.csv of `path` to stdout. Exit 0, 65 bad
/// lines or frames (the good ones are printed), 66 cannot open, 74 read error.
int run_decode(const std::string& path, int node_id);

/// True when `path` names a candump log: it ends in ".log", or its first byte is '('.
bool looks_like_candump(const std::string& path);

}  // namespace gyroless::hil
