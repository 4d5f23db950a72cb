// `gyroless-hil compare`: the command line and the files around compare_streams().
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/compare.hpp"
#include "gyroless/fileio/guard.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/plot.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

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
                             ReportExtras& extras) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return "cannot create " + dir + ": " + ec.message();
  const std::filesystem::path d(dir);
  const std::filesystem::path data = d / "estimate_vs_truth.dat";
  try {
    AtomicFile f(data);
    std::string buf = "# t p q r pdot qdot rdot (estimate) p q r pdot qdot rdot (truth)\n";
    for (const MatchedRow& m : rows) {
      append_number(buf, m.t);
      for (double v : m.estimate) {
        buf += ' ';
        if (std::isfinite(v)) append_number(buf, v); else buf += "nan";
      }
      for (double v : m.truth) {
        buf += ' ';
        append_number(buf, v);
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
    s.title = fmt::format("{}: estimated vs true ({})", kAxisTitles[i], label);
    s.xlabel = "time (s)";
    s.ylabel = fmt::format("{} ({})", kAxisNames[i], kAxisUnits[i]);
    s.data = data.string();
    s.series.push_back({"true", static_cast<int>(8 + i), "", "lines lw 2 lc rgb '#000000'"});
    s.series.push_back({"estimated", static_cast<int>(2 + i), "", "lines lc rgb '#d62728'"});
    specs.push_back(std::move(s));
  }
  const std::string err = render_plots(specs, d / "estimate_vs_truth.gp");
  if (!err.empty()) return err;
  for (std::size_t i = 0; i < kAxes; ++i)
    extras.plots.emplace_back(fmt::format("{}: estimated vs true", kAxisTitles[i]),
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
    std::ifstream rates;
    if (!open_input(truth, o.truth_path) || !open_input(rates, o.rates_path)) return kExitNoInput;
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
    std::istringstream captured;
    std::istream* rates_in = &rates;
    bool capture_bad = false;
    if (looks_like_candump(o.rates_path)) {
      CaptureSettings cs;
      cs.node_id = o.node_id;
      const CaptureResult cap =
          read_capture(rates, o.rates_path, cs, [&log](const std::string& m) { log(m); });
      if (cap.read_error) return kExitIo;
      capture_bad = cap.bad_lines + cap.bad_frames > 0;
      spdlog::info("compare: {}: {} lines, {} rate-state, {} CANaerospace, {} health, {} other "
                   "frames; {} bad lines, {} bad frames",
                   o.rates_path, cap.lines, cap.rate_state_frames, cap.canas_frames,
                   cap.health_frames, cap.other_frames, cap.bad_lines, cap.bad_frames);
      if (cap.rate_state_frames == 0 && cap.canas_frames == 0)
        spdlog::warn("compare: {} holds no output frame of node {}", o.rates_path, o.node_id);
      extras.bus.emplace_back("estimates from",
                              cap.used_rate_state
                                  ? fmt::format("{} rate-state frames", cap.rate_state_frames)
                                  : fmt::format("{} CANaerospace messages", cap.canas_frames));
      if (cap.used_rate_state)
        extras.bus.emplace_back("rate-state frames lost (counter gaps) / out of order",
                                fmt::format("{} / {}", cap.counter_gaps, cap.out_of_order));
      extras.bus.emplace_back("undecodable lines / output frames",
                              fmt::format("{} / {}", cap.bad_lines, cap.bad_frames));
      if (cap.last_health) {
        const can::Health& h = *cap.last_health;
        extras.bus.emplace_back("daemon: frames received (last health frame)",
                                std::to_string(h.frames_received));
        extras.bus.emplace_back("daemon: frames rejected", std::to_string(h.frames_rejected));
        extras.bus.emplace_back("daemon: samples missing", std::to_string(h.samples_missing));
        extras.bus.emplace_back("daemon: estimates published",
                                std::to_string(h.estimates_published));
      }
      captured.str(cap.rates_csv);
      rates_in = &captured;
    }
    std::vector<MatchedRow> matched;
    const bool plots = !o.plots_dir.empty();
    const MatchSink on_match = [&](double t, std::span<const double> e,
                                   std::span<const double> tr, bool usable) {
      MatchedRow m;
      m.t = t;
      for (std::size_t i = 0; i < kAxes; ++i) {
        m.estimate[i] = usable ? e[i] : std::nan("");
        m.truth[i] = tr[i];
      }
      matched.push_back(m);
    };
    CompareResult r = compare_streams(truth, o.truth_path, *rates_in, o.rates_path, o.settings,
                                      [&log](const std::string& m) { log(m); },
                                      plots ? on_match : MatchSink{});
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
                                               extras);
      if (err.empty())
        spdlog::info("compare: wrote {} plots into {}", kAxes, o.plots_dir);
      else
        spdlog::error("compare: plots: {}", err);
    }
    const std::vector<AcceptanceFailure> failures = check_acceptance(r, o.thresholds);
    int rc = compare_exit_code(r, failures);
    if (capture_bad && rc == kExitOk) rc = kExitDataErr;
    bool report_written = false;
    try {
      if (!o.report_path.empty()) {
        write_atomically(o.report_path, format_report(r, o.thresholds, failures, &extras));
        report_written = true;
      }
      if (!o.json_path.empty())
        write_atomically(o.json_path, format_json(r, o.thresholds, failures));
    } catch (const OutputError& e) {
      spdlog::error("compare: {}", e.what());
      rc = kExitCantCreate;
    }
    std::string text = format_summary(r, o.thresholds, failures);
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
