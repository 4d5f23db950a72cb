// `gyroless-hil compare`: the command line and the files around compare_streams().
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/compare.hpp"
#include "gyroless/fileio/guard.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/plot.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

namespace gyroless::hil {
namespace {

constexpr const char* kFooter = R"(
Exit codes:
  0   the comparison ran; every --max-rms limit holds (or none was given)
  1   acceptance failed: an --max-rms limit was exceeded (or its axis had no usable estimate)
  64  usage error (bad option or value)
  65  bad input: a bad header, or bad rows (reported as file:line and skipped; the report is
      still written from every good row)
  66  an input file cannot be opened
  73  the report or the JSON summary cannot be written
  74  reading an input failed part-way
  70  internal error
See docs/hil.md.)";

/// Logs the first kShown bad rows, then only counts them.
class ErrorLog {
 public:
  static constexpr std::size_t kShown = 100;
  void operator()(const std::string& m) {
    if (n_++ < kShown) spdlog::error("{}", m);
  }
  std::size_t hidden() const noexcept { return n_ > kShown ? n_ - kShown : 0; }

 private:
  std::size_t n_{0};
};

bool open_input(std::ifstream& in, const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    spdlog::error("compare: cannot open {}: is a directory", path);
    return false;
  }
  in.open(path, std::ios::binary);
  if (!in.is_open()) {
    spdlog::error("compare: cannot open {}: {}", path,
                  std::error_code(errno, std::generic_category()).message());
    return false;
  }
  fileio::register_input(path);  // no report or plot may replace it
  return true;
}

void write_atomically(const std::string& path, const std::string& text) {
  AtomicFile f(path);
  f.write(text);
  f.commit();
  spdlog::info("compare: wrote {}", path);
}

/// One estimate stream: a RATES.csv read as it is, or a candump log's output frames decoded
/// into RATES.csv text.
struct Estimates {
  std::ifstream file;
  std::istringstream captured;
  std::istream* in{nullptr};
  bool capture_bad{false};  // the log had bad lines or frames
};

/// Decodes `e.file` when `path` is a candump log (its figures go into `bus` when non-null).
/// Returns kExitOk, or kExitIo when reading failed.
int decode_estimates(const std::string& path, std::uint8_t node_id, ErrorLog& log,
                     std::vector<std::pair<std::string, std::string>>* bus, Estimates& e) {
  e.in = &e.file;
  if (!looks_like_candump(path)) return kExitOk;
  CaptureSettings cs;
  cs.node_id = node_id;
  const CaptureResult cap = read_capture(e.file, path, cs, [&log](const std::string& m) { log(m); });
  if (cap.read_error) return kExitIo;
  e.capture_bad = cap.bad_lines + cap.bad_frames > 0;
  spdlog::info("compare: {}: {} lines, {} rate-state, {} CANaerospace, {} health, {} other "
               "frames; {} bad lines, {} bad frames",
               path, cap.lines, cap.rate_state_frames, cap.canas_frames, cap.health_frames,
               cap.other_frames, cap.bad_lines, cap.bad_frames);
  if (cap.rate_state_frames == 0 && cap.canas_frames == 0)
    spdlog::warn("compare: {} holds no output frame of node {}", path, node_id);
  if (bus != nullptr) {
    bus->emplace_back("estimates from",
                      cap.used_rate_state
                          ? fmt::format("{} rate-state frames", cap.rate_state_frames)
                          : fmt::format("{} CANaerospace messages", cap.canas_frames));
    if (cap.used_rate_state)
      bus->emplace_back("rate-state frames lost (counter gaps) / out of order",
                        fmt::format("{} / {}", cap.counter_gaps, cap.out_of_order));
    bus->emplace_back("undecodable lines / output frames",
                      fmt::format("{} / {}", cap.bad_lines, cap.bad_frames));
    if (cap.last_health) {
      const can::Health& h = *cap.last_health;
      bus->emplace_back("daemon: frames received (last health frame)",
                        std::to_string(h.frames_received));
      bus->emplace_back("daemon: frames rejected", std::to_string(h.frames_rejected));
      bus->emplace_back("daemon: samples missing", std::to_string(h.samples_missing));
      bus->emplace_back("daemon: estimates published", std::to_string(h.estimates_published));
    }
  }
  e.captured.str(cap.rates_csv);
  e.in = &e.captured;
  return kExitOk;
}

/// The estimates' matched rows (NaN for an unusable one), for the plots.
MatchSink collect_rows(std::vector<MatchedRow>& rows) {
  return [&rows](double t, std::span<const double> e, std::span<const double> tr, bool usable) {
    MatchedRow m;
    m.t = t;
    for (std::size_t i = 0; i < kAxes; ++i) {
      m.estimate[i] = usable ? e[i] : std::nan("");
      m.truth[i] = tr[i];
    }
    rows.push_back(m);
  };
}

std::string relative_to(const std::string& path, const std::string& dir) {
  std::error_code ec;
  const auto rel = std::filesystem::relative(path, dir.empty() ? "." : dir, ec);
  return ec || rel.empty() ? path : rel.string();
}

}  // namespace

const std::array<std::string_view, kAxes> kAxisTitles = {
    "roll rate p",          "pitch rate q",          "yaw rate r",
    "roll acceleration ṗ", "pitch acceleration q̇", "yaw acceleration ṙ"};

std::string write_rate_plots(const std::string& dir, std::span<const MatchedRow> rows,
                             const std::string& label, const std::string& report_dir,
                             ReportExtras& extras, std::span<const MatchedRow> baseline_rows) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return "cannot create " + dir + ": " + ec.message();
  const std::filesystem::path d(dir);
  const std::filesystem::path data = d / "estimate_vs_truth.dat";
  const bool with_baseline = !baseline_rows.empty();
  const std::string name = extras.side_by_side ? extras.side_by_side->label : "estimated";
  const std::string base_name =
      extras.side_by_side ? extras.side_by_side->baseline_label : "baseline";
  try {
    AtomicFile f(data);
    std::string buf = "# t p q r pdot qdot rdot (estimate) p q r pdot qdot rdot (truth)";
    buf += with_baseline ? " p q r pdot qdot rdot (baseline at the same t, nan where none) "
                           "p q r pdot qdot rdot (estimate - truth) p q r pdot qdot rdot "
                           "(baseline - truth)\n"
                         : "\n";
    std::size_t b = 0;  // both streams are in time order: walk the baseline along
    const auto put = [&buf](double v) {
      buf += ' ';
      if (std::isfinite(v)) append_number(buf, v); else buf += "nan";
    };
    for (const MatchedRow& m : rows) {
      append_number(buf, m.t);
      for (double v : m.estimate) put(v);
      for (double v : m.truth) put(v);
      if (with_baseline) {
        while (b < baseline_rows.size() && baseline_rows[b].t < m.t - 1e-9) ++b;
        const bool same = b < baseline_rows.size() && std::abs(baseline_rows[b].t - m.t) <= 1e-9;
        std::array<double, kAxes> base;
        for (std::size_t i = 0; i < kAxes; ++i)
          base[i] = same ? baseline_rows[b].estimate[i] : std::nan("");
        for (double v : base) put(v);
        for (std::size_t i = 0; i < kAxes; ++i) put(m.estimate[i] - m.truth[i]);
        for (std::size_t i = 0; i < kAxes; ++i) put(base[i] - m.truth[i]);
      }
      buf += '\n';
      if (buf.size() > (1u << 16)) {
        f.write(buf);
        buf.clear();
      }
    }
    f.write(buf);
    f.commit();
  } catch (const OutputError& e) {
    return e.what();
  }
  std::vector<PlotSpec> specs;
  for (std::size_t i = 0; i < kAxes; ++i) {
    PlotSpec s;
    s.png = d / (std::string(kAxisNames[i]) + ".png");
    s.title = with_baseline ? fmt::format("{}: {} and {} vs true ({})", kAxisTitles[i], name,
                                          base_name, label)
                            : fmt::format("{}: estimated vs true ({})", kAxisTitles[i], label);
    s.xlabel = "time (s)";
    s.ylabel = fmt::format("{} ({})", kAxisNames[i], kAxisUnits[i]);
    s.data = data.string();
    s.series.push_back({"true", static_cast<int>(8 + i), "", "lines lw 2 lc rgb '#000000'"});
    if (with_baseline)
      s.series.push_back({base_name, static_cast<int>(14 + i), "", "lines lc rgb '#1f77b4'"});
    s.series.push_back({with_baseline ? name : "estimated", static_cast<int>(2 + i), "",
                        "lines lc rgb '#d62728'"});
    specs.push_back(std::move(s));
  }
  // With a baseline the errors, which the values' scale hides: both streams' error per axis.
  for (std::size_t i = 0; with_baseline && i < kAxes; ++i) {
    PlotSpec s;
    s.png = d / (std::string(kAxisNames[i]) + "_error.png");
    s.title = fmt::format("{}: error of {} and of {} ({})", kAxisTitles[i], name, base_name,
                          label);
    s.xlabel = "time (s)";
    s.ylabel = fmt::format("error of {} ({})", kAxisNames[i], kAxisUnits[i]);
    s.data = data.string();
    s.series.push_back({base_name, static_cast<int>(26 + i), "", "lines lc rgb '#1f77b4'"});
    s.series.push_back({name, static_cast<int>(20 + i), "", "lines lw 2 lc rgb '#d62728'"});
    specs.push_back(std::move(s));
  }
  const std::string err = render_plots(specs, d / "estimate_vs_truth.gp");
  if (!err.empty()) return err;
  for (std::size_t i = 0; i < kAxes; ++i)
    extras.plots.emplace_back(
        with_baseline ? fmt::format("{}: {} and {} vs true", kAxisTitles[i], name, base_name)
                      : fmt::format("{}: estimated vs true", kAxisTitles[i]),
        relative_to(specs[i].png.string(), report_dir));
  for (std::size_t i = kAxes; i < specs.size(); ++i)
    extras.plots.emplace_back(fmt::format("{}: error of {} and of {}", kAxisTitles[i - kAxes],
                                          name, base_name),
                              relative_to(specs[i].png.string(), report_dir));
  return {};
}

CLI::App* add_compare_command(CLI::App& app, CompareOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "compare",
      "Compare rate estimates (RATES.csv) with the true motion (truth.csv): error statistics "
      "per axis and per time window, a Markdown report, a JSON summary, acceptance limits");
  cmd->footer(kFooter);
  cmd->add_option("--truth", o.truth_path, "The true motion: t,p,q,r,pdot,qdot,rdot")
      ->required()
      ->type_name("truth.csv");
  cmd->add_option("--rates", o.rates_path,
                  "The estimates: RATES.csv as gyrolessd writes it (header starting "
                  "t,p,q,r,pdot,qdot,rdot; sigma_*, clusters, quality, flags optional), or a "
                  "candump log of the daemon's output frames (name ending in .log or first "
                  "byte '('): its rate-state frames, else its CANaerospace messages")
      ->required()
      ->type_name("RATES.csv|OUT.log");
  cmd->add_option("--node-id", o.node_id,
                  "With a candump --rates: the daemon's [can] node_id (rate-state, health ids)")
      ->check(CLI::Range(1, 255))
      ->default_val(1);
  cmd->add_option("--plots", o.plots_dir,
                  "Write PNG plots of estimate vs truth (one per axis) and their data here; "
                  "the report links them")
      ->type_name("DIR");
  cmd->add_option("--baseline", o.baseline_path,
                  "A second estimate stream of the same flight, in either --rates format (e.g. "
                  "the per-sample output when --rates is the filter's): compared with the same "
                  "truth and shown side by side in the report, the JSON, the summary and the "
                  "plots, with the ratio of the RMS errors per axis")
      ->type_name("RATES.csv|OUT.log");
  cmd->add_option("--label", o.label, "With --baseline: the name of --rates in the side by side")
      ->type_name("NAME")
      ->capture_default_str();
  cmd->add_option("--baseline-label", o.baseline_label,
                  "With --baseline: the name of the baseline in the side by side")
      ->type_name("NAME")
      ->capture_default_str();
  cmd->add_option("--window", o.settings.window_s,
                  "Width of the per-window RMS table in s; windows start at multiples of it")
      ->check(CLI::Validator(
          [](std::string& in) -> std::string {
            double v = 0.0;
            if (!CLI::detail::lexical_cast(in, v) || !std::isfinite(v) || v <= 0.0)
              return "'" + in + "' must be a number > 0";
            return {};
          },
          "SEC"))
      ->type_name("SEC")
      ->default_val(0.05);
  cmd->add_option("--sign-floor", o.settings.sign_floor,
                  "Sign errors are counted only where |truth| > max(3 sigma, this), in the "
                  "axis's unit")
      ->check(CLI::Validator(
          [](std::string& in) -> std::string {
            double v = 0.0;
            if (!CLI::detail::lexical_cast(in, v) || !std::isfinite(v) || v < 0.0)
              return "'" + in + "' must be a number >= 0";
            return {};
          },
          "X"))
      ->type_name("X")
      ->default_val(1e-3);
  cmd->add_option("--report", o.report_path, "Write the Markdown report here (atomically)")
      ->type_name("report.md");
  cmd->add_option("--json", o.json_path, "Write the JSON summary here (atomically)")
      ->type_name("summary.json");
  cmd->add_option_function<std::string>(
         "--max-rms",
         [&o](const std::string& s) {
           std::string why;
           auto t = parse_thresholds(s, &why);
           if (!t) throw CLI::ValidationError("--max-rms", why);
           o.thresholds = std::move(*t);
         },
         "Acceptance limits on the RMS error, axis=value,... with axes p,q,r (rad/s) and "
         "pdot,qdot,rdot (rad/s^2), e.g. p=0.5,q=0.3; exit 1 if one is exceeded")
      ->type_name("LIST");
  return cmd;
}

int run_compare(const CompareOptions& o, std::FILE* out) {
  try {
    std::ifstream truth;
    Estimates rates, baseline;
    const bool with_baseline = !o.baseline_path.empty();
    if (!open_input(truth, o.truth_path) || !open_input(rates.file, o.rates_path) ||
        (with_baseline && !open_input(baseline.file, o.baseline_path)))
      return kExitNoInput;
    // No output may replace an input or a special file: all of them are checked before
    // anything is written.
    for (const std::string& p : {o.report_path, o.json_path}) {
      if (p.empty()) continue;
      if (const std::string why = fileio::output_problem(p); !why.empty()) {
        spdlog::error("compare: {}", why);
        return kExitCantCreate;
      }
    }

    ErrorLog log;
    ReportExtras extras = o.extras;
    if (decode_estimates(o.rates_path, o.node_id, log, &extras.bus, rates) != kExitOk ||
        (with_baseline &&
         decode_estimates(o.baseline_path, o.node_id, log, nullptr, baseline) != kExitOk))
      return kExitIo;
    const bool capture_bad = rates.capture_bad || baseline.capture_bad;
    std::vector<MatchedRow> matched, baseline_matched;
    const bool plots = !o.plots_dir.empty();
    CompareResult r = compare_streams(truth, o.truth_path, *rates.in, o.rates_path, o.settings,
                                      [&log](const std::string& m) { log(m); },
                                      plots ? collect_rows(matched) : MatchSink{});
    if (with_baseline && !r.fatal) {
      // The truth once more, from its start, for the baseline.
      std::ifstream truth_again;
      if (!open_input(truth_again, o.truth_path)) return kExitNoInput;
      SideBySide side;
      side.label = o.label;
      side.baseline_label = o.baseline_label;
      // The truth's bad rows were reported with --rates: only the baseline's are new here.
      const std::string truth_prefix = o.truth_path + ":";
      side.baseline = compare_streams(
          truth_again, o.truth_path, *baseline.in, o.baseline_path, o.settings,
          [&log, &truth_prefix](const std::string& m) {
            if (m.rfind(truth_prefix, 0) != 0) log(m);
          },
          plots ? collect_rows(baseline_matched) : MatchSink{});
      if (side.baseline.fatal) {
        spdlog::error("compare: the baseline {}: nothing compared, no report written",
                      o.baseline_path);
        return compare_exit_code(side.baseline, {});
      }
      if (side.baseline.rates.bad_rows > 0)
        spdlog::error("compare: {} bad rows of the baseline {} skipped",
                      side.baseline.rates.bad_rows, o.baseline_path);
      extras.side_by_side = std::move(side);
    }
    if (log.hidden() > 0)
      spdlog::error("compare: {} more bad rows not shown", log.hidden());
    if (r.fatal) {
      spdlog::error("compare: nothing compared, no report written");
      return compare_exit_code(r, {});
    }
    if (r.bad_rows() > 0)
      spdlog::error("compare: {} bad rows skipped ({} in {}, {} in {})", r.bad_rows(),
                    r.truth.bad_rows, r.truth.name, r.rates.bad_rows, r.rates.name);
    if (r.before.count > 0)
      spdlog::warn("compare: {} estimates before the truth's first t = {:.9g} s excluded "
                   "(t = {:.9g} ... {:.9g} s)",
                   r.before.count, r.truth.t_first, r.before.t_first, r.before.t_last);
    if (r.after.count > 0)
      spdlog::warn("compare: {} estimates after the truth's last t = {:.9g} s excluded "
                   "(t = {:.9g} ... {:.9g} s)",
                   r.after.count, r.truth.t_last, r.after.t_first, r.after.t_last);

    if (plots) {
      const std::string report_dir =
          std::filesystem::path(o.report_path).parent_path().string();
      const std::string err = write_rate_plots(o.plots_dir, matched, o.rates_path, report_dir,
                                               extras, baseline_matched);
      if (err.empty())
        spdlog::info("compare: wrote {} plots into {}", baseline_matched.empty() ? kAxes : 2 * kAxes,
                     o.plots_dir);
      else
        spdlog::error("compare: plots: {}", err);
    }
    const std::vector<AcceptanceFailure> failures = check_acceptance(r, o.thresholds);
    const SideBySide* side = extras.side_by_side ? &*extras.side_by_side : nullptr;
    int rc = compare_exit_code(r, failures);
    // Bad input (65) outranks a failed acceptance (1), as for --rates' own bad rows.
    const bool baseline_bad = side != nullptr && side->baseline.rates.bad_rows > 0;
    if ((baseline_bad || capture_bad) && (rc == kExitOk || rc == kExitAcceptance))
      rc = kExitDataErr;
    bool report_written = false;
    try {
      if (!o.report_path.empty()) {
        write_atomically(o.report_path, format_report(r, o.thresholds, failures, &extras));
        report_written = true;
      }
      if (!o.json_path.empty())
        write_atomically(o.json_path, format_json(r, o.thresholds, failures, side));
    } catch (const OutputError& e) {
      spdlog::error("compare: {}", e.what());
      rc = kExitCantCreate;
    }
    std::string text = format_summary(r, o.thresholds, failures, side);
    if (report_written) text += "report: " + o.report_path + "\n";
    std::fputs(text.c_str(), out);
    std::fflush(out);
    return rc;
  } catch (const std::exception& e) {
    spdlog::error("compare: internal error: {}", e.what());
    return kExitSoftware;
  }
}

}  // namespace gyroless::hil
