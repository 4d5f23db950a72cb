// `gyroless-hil run`: a hardware-in-the-loop run over a (virtual) CAN bus, end to end
// (docs/hil.md, "gyroless-hil run").
#pragma once

#include "gyroless/hil/compare.hpp"
#include "gyroless/hil/fault.hpp"

#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace gyroless::hil {

struct RunOptions {
  std::string sim_dir;     // simulate's output: samples.log, config.toml, truth.csv, expect.toml
  std::string out_dir;
  std::string iface{"vcan0"};
  double speed{1.0};
  std::string gyrolessd;   // empty: the build tree's, else PATH
  std::string with_vcan;   // empty: the source tree's hil/vm/with-vcan
  int vcan_timeout_s{600};
  bool offline{false};     // no bus: gyrolessd --replay samples.log --output capture.log
  bool no_vm{false};       // never re-exec through with-vcan (the bus must exist)
  bool progress{false};
  bool plots{true};
  std::uint8_t node_id{1};
  double health_period_s{0.01};  // written into the run's config: counters near the end
  double deadline_s{0.0};        // > 0: the run config's [can] deadline_s (else the scenario's)
  double stale_timeout_s{0.0};   // > 0: the run config's [can] stale_timeout_s
  /// "off" or "forward": the run config's [filter] mode (empty: the scenario's). With the
  /// filter on, the per-sample estimates of the same samples (gyrolessd --replay with the
  /// filter off) are the report's and plots' baseline.
  std::string filter;
  std::vector<std::string> argv;  // the command line, for the re-exec through with-vcan
};

/// One line of the scenario check table.
struct CheckResult {
  std::string what;
  std::string detail;
  bool passed{true};
  bool skipped{false};
};

/// What `run` saw, for the checks.
struct RunObservation {
  std::vector<MatchedRow> rows;          // estimates (all qualities) with the truth
  std::vector<int> clusters_fused;       // per row
  std::vector<std::uint32_t> flags;      // per row (sensor-isolated is bit 11)
  std::vector<std::pair<std::string, std::uint64_t>> rejected_by_kind;  // from the daemon log
  bool have_rejected_by_kind{false};
  std::optional<std::uint64_t> rejected_total;  // the last health frame's
  std::optional<std::uint64_t> samples_missing;  // counted by the daemon (its log)
  bool live{false};                       // over a bus (link actions happened)
  int daemon_exit{0};
  std::uint64_t capture_overflow{0};
};

/// Checks the expectation against what was seen.
std::vector<CheckResult> check_expectation(const Expectation& e, const RunObservation& o);

/// Counts "rejected frame: KIND (" in a daemon log, by kind.
std::vector<std::pair<std::string, std::uint64_t>> count_rejections(const std::string& log_path,
                                                                    bool* found);

/// Frames the live daemon sent ("final counters: ... out N frames"), nullopt without the line.
std::optional<std::uint64_t> count_frames_out(const std::string& log_path);

/// Samples the daemon counted as lost (counter gaps), from its log: the live daemon's last
/// "final counters: ... N missing," line, else the replay's "candump: ... N lost (counter
/// gaps)" summary. nullopt when the log has neither.
std::optional<std::uint64_t> count_missing(const std::string& log_path);

CLI::App* add_run_command(CLI::App& app, RunOptions& options);
int run_run(const RunOptions& options);

}  // namespace gyroless::hil
