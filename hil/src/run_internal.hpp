// The parts of `gyroless-hil run` (run_command.cpp: the command, its offline run, the checks
// and the report; run_live.cpp: the run over a CAN bus). Internal to gyroless::hil.
#pragma once

#include "gyroless/hil/fault.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/pacing.hpp"
#include "gyroless/hil/run.hpp"

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>

namespace gyroless::hil::run_detail {

/// A failed run, with its exit code (exit_codes.hpp).
struct RunFailure : std::runtime_error {
  RunFailure(int c, const std::string& m) : std::runtime_error(m), code(c) {}
  int code;
};

inline void write_text(const std::filesystem::path& p, const std::string& text) {
  AtomicFile f(p);
  f.write(text);
  f.commit();
}

/// What a live run is given: the scenario and where its files go.
struct LiveRunFiles {
  std::filesystem::path sim;           // simulate's directory: samples.log, ...
  std::filesystem::path out;           // the run's directory (replay.json, sent.log)
  std::filesystem::path config;        // the run's config.toml
  std::filesystem::path capture_path;  // capture.log, written here
  std::filesystem::path daemon_log;    // the daemon's stderr
  std::string gyrolessd;
};

/// The run over the bus o.iface: starts gyrolessd --config on it, waits until it is ready,
/// replays samples.log with the scenario's link actions while capturing the daemon's output
/// frames, stops the daemon with SIGTERM once its last outputs are in, and writes the capture.
/// Fills what it saw into obs, the report's bus and latency lines into extras, and the
/// replay's pacing into replay_stats. Throws RunFailure.
void run_live(const RunOptions& o, const LiveRunFiles& files, const Expectation& expect,
              RunObservation& obs, ReportExtras& extras, std::optional<PacingStats>& replay_stats);

}  // namespace gyroless::hil::run_detail
