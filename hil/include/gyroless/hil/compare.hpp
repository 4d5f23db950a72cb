// `gyroless-hil compare`: rate estimates (RATES.csv) against the true motion (truth.csv), with
// error statistics per axis and per time window, a Markdown report, a JSON summary and
// acceptance thresholds (docs/hil.md).
#pragma once

#include "gyroless/hil/exit_codes.hpp"

#include <array>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <istream>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace CLI {
class App;
}

namespace gyroless::hil {

/// The six compared quantities, in file column order (after t).
inline constexpr std::size_t kAxes = 6;
inline constexpr std::array<std::string_view, kAxes> kAxisNames = {"p",    "q",    "r",
                                                                   "pdot", "qdot", "rdot"};
inline constexpr std::array<std::string_view, kAxes> kAxisUnits = {
    "rad/s", "rad/s", "rad/s", "rad/s²", "rad/s²", "rad/s²"};
/// Index of an axis name ("p" .. "rdot"), or nullopt.
std::optional<std::size_t> axis_index(std::string_view name) noexcept;

struct CompareSettings {
  double window_s{0.05};  // width of the per-window RMS table, s; windows start at k * window_s
  /// Sign errors are only counted where |truth| > max(3 sigma, sign_floor) (sigma when the
  /// RATES.csv has it), in the axis's unit.
  double sign_floor{1e-3};
  /// Estimates within this of the truth's first or last time count as inside its span (RATES.csv
  /// prints t to 9 decimals).
  double time_tolerance_s{1e-9};
};

/// Error statistics of one axis: error = estimate - truth, over the usable (quality 0 or 1)
/// estimates inside the truth's span.
struct AxisStats {
  std::uint64_t count{0};
  double sum{0.0};      // sum of errors
  double sum_sq{0.0};   // sum of squared errors
  double sum_abs{0.0};  // sum of |error|
  double max_abs{std::numeric_limits<double>::quiet_NaN()};
  double max_abs_t{std::numeric_limits<double>::quiet_NaN()};  // t of the first maximum
  std::uint64_t sign_checked{0};  // rows where |truth| > max(3 sigma, floor)
  std::uint64_t sign_errors{0};   // ... of which estimate and truth have opposite signs
  std::uint64_t sigma_count{0};   // rows with a finite sigma
  std::array<std::uint64_t, 3> within{};  // ... of which |error| <= 1, 2, 3 sigma

  void add(double error, double truth, double sigma, double t, double sign_floor) noexcept;
  double rms() const noexcept;   // NaN when count == 0
  double bias() const noexcept;  // mean error
  double mae() const noexcept;   // mean |error|
  /// Fraction of |error| <= k sigma, k = 1, 2, 3; NaN without sigma.
  double coverage(int k) const noexcept;
};

/// One time window [index * width, (index + 1) * width).
struct WindowStats {
  std::int64_t index{0};
  std::uint64_t rows{0};     // estimates inside the truth's span, any quality
  std::uint64_t invalid{0};  // ... of which invalid (quality 2)
  std::uint64_t count{0};    // ... of which usable (the RMS is over these)
  std::array<double, kAxes> sum_sq{};
  double rms(std::size_t axis) const noexcept;  // NaN when count == 0
};

struct InputSummary {
  std::string name;
  std::uint64_t rows{0};      // good data rows
  std::uint64_t bad_rows{0};  // rejected data rows
  double t_first{std::numeric_limits<double>::quiet_NaN()};
  double t_last{std::numeric_limits<double>::quiet_NaN()};
};

/// Estimates outside the truth's span (excluded from every statistic).
struct OutOfSpan {
  std::uint64_t count{0};
  double t_first{std::numeric_limits<double>::quiet_NaN()};
  double t_last{std::numeric_limits<double>::quiet_NaN()};
};

struct CompareResult {
  CompareSettings settings;
  InputSummary truth;
  InputSummary rates;
  bool has_sigma{false};    // RATES.csv has all six sigma_* columns
  bool has_quality{false};  // RATES.csv has a quality column
  // Good RATES.csv rows by quality. Without a quality column a row is good unless one of its
  // six values is nan, in which case it is invalid.
  std::array<std::uint64_t, 3> quality{};  // good, degraded, invalid
  bool has_flags{false};                   // RATES.csv has a flags column
  /// Rows whose flags carry sensor-isolated (bit 11: FDIR left a sensor of a contributing
  /// cluster out), any quality, and the first and last t of such a row.
  OutOfSpan sensor_isolated;
  std::uint64_t matched{0};                // rows inside the truth's span, any quality
  OutOfSpan before;                        // estimates before the truth's first t
  OutOfSpan after;                         // estimates after its last t
  std::array<AxisStats, kAxes> axes;
  std::vector<WindowStats> windows;  // in time order; only windows that hold an estimate
  /// A bad header, or a read error: nothing could be compared.
  bool fatal{false};
  bool read_error{false};  // the fatal problem was a read error (not a bad header)
  std::string fatal_error;

  std::uint64_t bad_rows() const noexcept { return truth.bad_rows + rates.bad_rows; }
};

/// Called with each rejected row's message ("file:line: reason") and each fatal problem.
using CompareMessageSink = std::function<void(const std::string&)>;

/// Called for each estimate inside the truth's span: its t, the six estimated values (NaN for an
/// invalid row), the truth at t, and whether the row was usable.
using MatchSink = std::function<void(double t, std::span<const double> estimate,
                                     std::span<const double> truth, bool usable)>;

/// Streams both files once, matching each estimate to the truth at its t by linear
/// interpolation between the bracketing truth rows. Never throws for bad input.
CompareResult compare_streams(std::istream& truth, std::string truth_name, std::istream& rates,
                              std::string rates_name, const CompareSettings& settings,
                              const CompareMessageSink& on_error = {},
                              const MatchSink& on_match = {});

/// An acceptance threshold: the axis's RMS error must not exceed max_rms.
struct Threshold {
  std::size_t axis{0};
  double max_rms{0.0};
};
/// Parses "p=0.5,q=0.3,...": each axis at most once, each value a finite number >= 0. Returns
/// nullopt and sets *error on a bad list.
std::optional<std::vector<Threshold>> parse_thresholds(std::string_view spec,
                                                       std::string* error = nullptr);

struct AcceptanceFailure {
  std::size_t axis{0};
  double rms{0.0};  // NaN when the axis had no usable estimate
  double max_rms{0.0};
};
/// The thresholds that fail: RMS above the limit, or no usable estimate to judge by.
std::vector<AcceptanceFailure> check_acceptance(const CompareResult& result,
                                                std::span<const Threshold> thresholds);

/// The exit code for a finished comparison: 74 read error, 65 bad header or rows, 1 acceptance
/// failed, else 0.
int compare_exit_code(const CompareResult& result,
                      std::span<const AcceptanceFailure> failures) noexcept;

/// A second estimate stream of the same flight, compared with the same truth and shown beside
/// the first: e.g. the per-sample estimates when the first is the motion-model filter's.
struct SideBySide {
  std::string label{"estimated"};         // what the compared stream (--rates) is
  std::string baseline_label{"baseline"};  // what the baseline (--baseline) is
  CompareResult baseline;
  /// RMS of the compared stream / RMS of the baseline, per axis (NaN where either has none).
  double ratio(const CompareResult& compared, std::size_t axis) const noexcept;
};

/// More for the report: plots (title, path relative to the report) and the bus and daemon
/// figures of a HIL run or a captured log (label, value), each list its own section.
struct ReportExtras {
  std::vector<std::pair<std::string, std::string>> plots;
  std::vector<std::pair<std::string, std::string>> bus;
  std::vector<std::pair<std::string, std::string>> latency;
  std::vector<std::string> notes;  // paragraphs after the bus table
  std::optional<SideBySide> side_by_side;  // a baseline: its section after the errors per axis
};

/// Readable Markdown report (numbers "%.4g").
std::string format_report(const CompareResult& result, std::span<const Threshold> thresholds,
                          std::span<const AcceptanceFailure> failures,
                          const ReportExtras* extras = nullptr);
/// Machine-readable JSON summary (numbers as shortest round-trip text, NaN as null).
/// With `side`, a "baseline" object (its label, file, usable count, and per axis its RMS and
/// the ratio).
std::string format_json(const CompareResult& result, std::span<const Threshold> thresholds,
                        std::span<const AcceptanceFailure> failures,
                        const SideBySide* side = nullptr);
/// A short plain-text summary for the terminal.
/// With `side`, one more line per axis: both RMS and their ratio.
std::string format_summary(const CompareResult& result, std::span<const Threshold> thresholds,
                           std::span<const AcceptanceFailure> failures,
                           const SideBySide* side = nullptr);

/// One estimate and the truth at its time, for plotting.
struct MatchedRow {
  double t{0.0};
  std::array<double, kAxes> estimate{};  // NaN for an invalid estimate
  std::array<double, kAxes> truth{};
};

/// Long names for titles: "roll rate p", ..., "yaw acceleration ṙ".
extern const std::array<std::string_view, kAxes> kAxisTitles;

/// Writes DIR/estimate_vs_truth.dat and one PNG per axis, DIR/{p,q,r,pdot,qdot,rdot}.png
/// (estimated and true value against time: the paper's Figures 3-8), and adds them to
/// extras.plots with paths relative to `report_dir`. `label` goes into the titles. Returns ""
/// on success, else what went wrong (no plots then).
/// With baseline rows (and extras.side_by_side for the labels), each plot shows the baseline
/// too, matched to the rows by t.
std::string write_rate_plots(const std::string& dir, std::span<const MatchedRow> rows,
                             const std::string& label, const std::string& report_dir,
                             ReportExtras& extras,
                             std::span<const MatchedRow> baseline_rows = {});

/// Everything the compare command can be told.
struct CompareOptions {
  std::string truth_path;
  std::string rates_path;
  std::string report_path;  // empty: no report
  std::string json_path;    // empty: no JSON
  CompareSettings settings;
  std::vector<Threshold> thresholds;
  std::string plots_dir;     // empty: no plots; else PNGs of estimate vs truth (Figures 3-8)
  /// empty: none; else a second estimate stream (RATES.csv or candump log) of the same flight,
  /// compared with the same truth and shown side by side (report, JSON, summary, plots)
  std::string baseline_path;
  std::string label{"estimated"};          // names of the two streams in the side-by-side
  std::string baseline_label{"baseline"};  // section and the plots' legends
  std::uint8_t node_id{1};   // a candump --rates: the daemon's node id
  ReportExtras extras;       // more sections for the report (gyroless-hil run fills them)
};

/// Adds the `compare` subcommand to app; its options fill `options`. Returns the subcommand.
CLI::App* add_compare_command(CLI::App& app, CompareOptions& options);

/// Runs a comparison: reads both files, writes the report and JSON atomically, prints the
/// summary to `out`, logs through spdlog. Returns the exit code (docs/hil.md).
int run_compare(const CompareOptions& options, std::FILE* out = stdout);

}  // namespace gyroless::hil
