// `gyroless-hil replay`: plays a candump log onto a CAN interface with accurate pacing
// (docs/hil.md, "gyroless-hil replay").
#pragma once

#include "gyroless/hil/pacing.hpp"

#include <memory>
#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace gyroless::hil {

struct ReplayOptions {
  std::string log_path;
  std::string iface{"vcan0"};
  double speed{1.0};
  double retry_budget_ms{20.0};
  double start_delay_s{0.0};
  std::string json_path;      // empty: none
  std::string sent_log_path;  // empty: none; else the frames sent, stamped with CLOCK_REALTIME
  bool progress{false};
};

/// The log, read into memory. Bad lines are reported (file:line: reason) and skipped.
struct LoadedLog {
  std::vector<PacedFrame> frames;
  std::uint64_t bad_lines{0};
  bool read_error{false};
  bool open_error{false};
};
LoadedLog load_log(const std::string& path);

/// Opens a CAN_RAW socket on `iface` (gyroless::socketcan) as a FrameSink. Throws
/// std::runtime_error naming the interface and the failing call.
std::unique_ptr<FrameSink> open_can_sink(const std::string& iface);

struct ReplayOutcome {
  PacingStats stats;
  std::uint64_t bad_lines{0};
  int exit_code{0};
};

/// Loads, plays and reports (log lines, JSON, sent log). `actions` are run at their log times.
ReplayOutcome replay_log(const ReplayOptions& options, std::vector<PacedAction> actions = {});

/// One line: "replay: 1000 frames in 0.250 s (log 0.250 s, speed 1): sent 1000, dropped 0,
/// errors 0; lateness max 80 us, p99 60 us, mean 20 us".
std::string format_replay_summary(const PacingStats& s, double speed);
std::string format_replay_json(const PacingStats& s, const ReplayOptions& o,
                               std::uint64_t bad_lines);

CLI::App* add_replay_command(CLI::App& app, ReplayOptions& options);
int run_replay(const ReplayOptions& options);

}  // namespace gyroless::hil
