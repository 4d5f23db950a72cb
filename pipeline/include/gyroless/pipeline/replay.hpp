// Offline replay: SAMPLES.csv or a candump log -> Pipeline -> RATES.csv or a candump log
// (docs/file-formats.md).
//
// The input is a candump log when its name ends in ".log" or its first line starts with '(':
// every frame goes through can::SampleIntake (the [can] checks), and good samples reach the
// pipeline with the phase and time stamp their frame carries. Rejected frames are bad rows
// ("file:line: cluster N: rejected frame: bad-crc (...)"), counted by kind. Otherwise it is a
// SAMPLES.csv, whose phase is computed from the configuration. The output is a candump log of
// the output frames (can_log.hpp) when its name ends in ".log", otherwise RATES.csv.
//
// Runs as fast as the machine allows. Bad rows (malformed, wrong column count, NaN/Inf,
// unknown cluster, time going backwards, duplicate (cluster, t)) are reported as
// "file:line: reason" and skipped; every good row is still processed. The output is written to
// "<output>.partial" and renamed to `output` only when the whole input was processed without
// any error; otherwise it stays "<output>.partial".
//
// [filter] mode = "forward": the pipeline's filtered estimates, and RATES.csv gains the roll
// and sigma_roll columns. "smoother": the fused estimates go through RtsSmoother's forward pass
// as they come, and RATES.csv is written after its backward pass, at the end (about 2.9 kB of
// memory per instant: 5.8 MB per second of a 2 kHz recording); a candump output is refused
// (kCannotCreateOutput), as its frames would have no bus timing.
#pragma once

#include "gyroless/can/intake.hpp"
#include "gyroless/config/config.hpp"
#include "gyroless/pipeline/pipeline.hpp"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace gyroless {

enum class ReplayStatus {
  kOk,                  // every row good, output renamed to its final name
  kBadData,             // bad rows (or a bad header): output left as .partial
  kCannotOpenInput,     // the samples file could not be opened: no output
  kReadError,           // reading the samples file failed part-way: output left as .partial
  kCannotCreateOutput,  // the .partial file could not be created
  kWriteError,          // writing / renaming the output failed: output left as .partial
};
const char* to_string(ReplayStatus s) noexcept;

struct ReplayOptions {
  /// Bad rows reported individually (through on_error and in ReplayResult::errors); beyond
  /// this, bad rows are only counted.
  std::size_t max_error_messages{100};
  /// Called for each reported bad row with "file:line: reason", as it is found.
  std::function<void(const std::string&)> on_error;
  /// Called for each sensor fault state change (describe_fdir_event's text, and whether it is
  /// a warning), once per change, in sample-time order.
  std::function<void(const std::string&, bool warning)> on_event;
};

struct ReplayResult {
  ReplayStatus status{ReplayStatus::kOk};
  std::string message;              // why, for the statuses other than kOk / kBadData
  std::vector<std::string> errors;  // the reported bad rows (at most max_error_messages)
  std::uint64_t bad_rows{0};        // all bad rows, reported or not
  std::uint64_t lines{0};           // lines read, header included
  std::uint64_t rows{0};            // good rows (samples) pushed into the pipeline
  std::uint64_t outputs{0};         // RATES.csv rows (or estimates in the output log) written
  std::uint64_t warming_up{0};      // instants with no row: every estimator still warming up
  std::filesystem::path written;    // the file the output is in (final or .partial), or empty
  PipelineCounters counters;
  std::vector<ClusterCounters> clusters;
  // candump input only:
  bool candump_input{false};
  std::uint64_t bad_lines{0};       // lines the candump reader rejected
  can::IntakeCounters intake;       // frames, ignored, samples, missing, rejections by kind
  std::vector<can::ClusterIntakeCounters> intake_clusters;
  // candump output only:
  bool candump_output{false};
  std::uint64_t frames_written{0};  // output log lines
  std::uint64_t health_frames{0};
  double elapsed_s{0.0};            // wall time of the replay
};

/// True when `path` names a candump log: it ends in ".log", or its first byte is '('.
bool is_candump_log(const std::filesystem::path& path);

ReplayResult replay(const Config& config, const std::filesystem::path& samples,
                    const std::filesystem::path& output, const ReplayOptions& options = {});

}  // namespace gyroless
