#include "gyroless/hil/study.hpp"

#include "gyroless/hil/exit_codes.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/plot.hpp"
#include "gyroless/hil/process.hpp"
#include "gyroless/hil/progress.hpp"
#include "gyroless/hil/simulate.hpp"
#include "gyroless/sim/error_model.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

namespace gyroless::hil {
namespace {

namespace fs = std::filesystem;

struct Failure : std::runtime_error {
  Failure(int c, const std::string& m) : std::runtime_error(m), code(c) {}
  int code;
};

// Runs one trial and adds its errors to `c`; sum_abs/sum_sq/sum_truth/count are per axis.
struct Accumulator {
  std::vector<std::array<double, kAxes>> sum_abs_t;
  std::vector<std::uint64_t> count_t;
  std::array<double, kAxes> sum_abs{}, sum_sq{}, sum_truth{};
  std::uint64_t count{0};
};

void run_trial(const StudyOptions& o, const std::string& gyrolessd, const std::string& errors,
               const std::string& filter, int clusters, int trial, const fs::path& dir,
               Accumulator& acc) {
  SimulateOptions so;
  so.scenario = ScenarioKind::kRocketMonteCarlo;
  so.clusters = clusters;
  so.seed = o.seed;
  so.trial = static_cast<std::uint64_t>(trial);
  so.duration_s = o.duration_s;
  so.rate_hz = o.rate_hz;
  so.errors = *sim::parse_error_switches(errors);
  so.out_dir = (dir / "sim").string();
  const auto level = spdlog::get_level();
  // Only errors: samples.log (unused here) saturates at the default 12-bit ADC, and the study
  // replays samples.csv, whose values are not clipped.
  spdlog::set_level(spdlog::level::err);
  const int rc = run_simulate(so);
  spdlog::set_level(level);
  if (rc != kExitOk) throw Failure(rc, fmt::format("simulate failed (exit {}) in {}", rc, so.out_dir));
  if (filter != "off") {
    std::ofstream cfg(dir / "sim" / "config.toml", std::ios::app);
    cfg << "\n[filter]\nmode = \"" << filter << "\"\n";
    if (!cfg) throw Failure(kExitCantCreate, "cannot write " + (dir / "sim" / "config.toml").string());
  }
  const fs::path rates = dir / "rates.csv";
  // The daemon's warning about the filter on uncalibrated sensors is the same for every trial
  // of a case: shown for its first trial only.
  const char* level_name = filter != "off" && trial > 0 ? "error" : "warn";
  const int drc = run_process({gyrolessd, "--log-level", level_name, "--config",
                               (dir / "sim" / "config.toml").string(), "--replay",
                               (dir / "sim" / "samples.csv").string(), "--output",
                               rates.string()});
  if (drc != 0)
    throw Failure(kExitSoftware, fmt::format("{} --replay failed (exit {}) in {}", gyrolessd, drc,
                                             dir.string()));
  std::ifstream truth(dir / "sim" / "truth.csv");
  std::ifstream est(rates);
  CompareSettings cs;
  const MatchSink sink = [&](double t, std::span<const double> e, std::span<const double> tr,
                             bool usable) {
    if (!usable) return;
    const auto k = static_cast<std::size_t>(std::llround(t * o.rate_hz));
    if (k >= acc.count_t.size()) return;
    ++acc.count_t[k];
    ++acc.count;
    for (std::size_t i = 0; i < kAxes; ++i) {
      const double err = std::abs(e[i] - tr[i]);
      acc.sum_abs_t[k][i] += err;
      acc.sum_abs[i] += err;
      acc.sum_sq[i] += err * err;
      acc.sum_truth[i] += std::abs(tr[i]);
    }
  };
  const CompareResult r = compare_streams(truth, (dir / "sim" / "truth.csv").string(), est,
                                          rates.string(), cs, {}, sink);
  if (r.fatal || r.bad_rows() > 0)
    throw Failure(kExitDataErr, "cannot compare " + rates.string() + ": " + r.fatal_error);
}

StudyCase run_case(const StudyOptions& o, const std::string& gyrolessd, std::string key,
                   std::string label, const std::string& errors, const std::string& filter,
                   int clusters, Progress& progress, std::size_t& step, std::size_t steps) {
  if (filter != "off") {
    key += "_" + filter;
    label += ", " + filter + (filter == "smoother" ? "" : " filter");
  }
  const std::size_t n = static_cast<std::size_t>(std::llround(o.duration_s * o.rate_hz));
  Accumulator acc;
  acc.sum_abs_t.assign(n + 1, {});
  acc.count_t.assign(n + 1, 0);
  const fs::path base = fs::path(o.out_dir) / "trials" / key;
  for (int t = 0; t < o.trials; ++t) {
    ++step;
    progress.update(fmt::format("study: {}: trial {}/{} ({} of {} runs)", label, t + 1, o.trials,
                                step, steps));
    const fs::path dir = o.keep ? base / fmt::format("trial{}", t) : base;
    run_trial(o, gyrolessd, errors, filter, clusters, t, dir, acc);
  }
  if (!o.keep) {
    std::error_code ec;
    fs::remove_all(base, ec);
  }
  StudyCase c;
  c.key = key;
  c.label = label;
  c.errors = errors;
  c.filter = filter;
  c.clusters = clusters;
  c.trials = o.trials;
  c.estimates = acc.count;
  for (std::size_t i = 0; i < kAxes; ++i) {
    const double cnt = static_cast<double>(acc.count);
    c.mae[i] = acc.count ? acc.sum_abs[i] / cnt : std::nan("");
    c.rms[i] = acc.count ? std::sqrt(acc.sum_sq[i] / cnt) : std::nan("");
    c.mean_abs_truth[i] = acc.count ? acc.sum_truth[i] / cnt : std::nan("");
  }
  for (std::size_t k = 0; k < acc.count_t.size(); ++k) {
    if (acc.count_t[k] == 0) continue;
    c.t.push_back(static_cast<double>(k) / o.rate_hz);
    std::array<double, kAxes> m{};
    for (std::size_t i = 0; i < kAxes; ++i)
      m[i] = acc.sum_abs_t[k][i] / static_cast<double>(acc.count_t[k]);
    c.mae_t.push_back(m);
  }
  spdlog::info("study: {}: {} trials, {} estimates, mean |error| p {:.4g} q {:.4g} r {:.4g} "
               "rad/s, pdot {:.4g} qdot {:.4g} rdot {:.4g} rad/s^2",
               label, o.trials, c.estimates, c.mae[0], c.mae[1], c.mae[2], c.mae[3], c.mae[4],
               c.mae[5]);
  return c;
}

void write_data(const fs::path& path, const StudyCase& c) {
  AtomicFile f(path);
  std::string buf = "# t mean|error| p q r pdot qdot rdot over " + std::to_string(c.trials) +
                    " trials: " + c.label + "\n";
  for (std::size_t k = 0; k < c.t.size(); ++k) {
    append_number(buf, c.t[k]);
    for (double v : c.mae_t[k]) {
      buf += ' ';
      append_number(buf, v);
    }
    buf += '\n';
  }
  f.write(buf);
  f.commit();
}

std::string json_num(double x) {
  if (!std::isfinite(x)) return "null";
  std::string s;
  append_number(s, x);
  return s;
}

std::string json_case(const StudyCase& c) {
  std::string o = fmt::format("    {{\"key\": \"{}\", \"label\": \"{}\", \"clusters\": {}, "
                              "\"errors\": \"{}\", \"filter\": \"{}\", \"trials\": {}, "
                              "\"estimates\": {}",
                              c.key, c.label, c.clusters, c.errors, c.filter, c.trials,
                              c.estimates);
  const auto obj = [&](const char* name, const std::array<double, kAxes>& v) {
    o += fmt::format(", \"{}\": {{", name);
    for (std::size_t i = 0; i < kAxes; ++i)
      o += fmt::format("{}\"{}\": {}", i ? ", " : "", kAxisNames[i], json_num(v[i]));
    o += "}";
  };
  obj("mean_abs_error", c.mae);
  obj("rms_error", c.rms);
  obj("mean_abs_truth", c.mean_abs_truth);
  o += "}";
  return o;
}

std::vector<PlotSpec> case_plots(const fs::path& dir, const std::string& prefix,
                                 const std::vector<StudyCase>& cases, const std::string& what,
                                 int trials) {
  std::vector<PlotSpec> specs;
  for (std::size_t i = 0; i < kAxes; ++i) {
    PlotSpec s;
    s.png = dir / fmt::format("{}_{}.png", prefix, kAxisNames[i]);
    s.title = fmt::format("{}: mean absolute error, {} ({} trials)", kAxisTitles[i], what,
                          trials);
    s.xlabel = "time (s)";
    s.ylabel = fmt::format("mean |error| of {} ({})", kAxisNames[i], kAxisUnits[i]);
    s.log_y = true;
    for (const StudyCase& c : cases)
      s.series.push_back({c.label, static_cast<int>(2 + i),
                          (dir / fmt::format("{}_{}.dat", prefix, c.key)).string(), "lines"});
    specs.push_back(std::move(s));
  }
  return specs;
}

std::string table(const std::vector<StudyCase>& cases, const char* first) {
  std::string o = fmt::format("| {} |", first);
  for (std::size_t i = 0; i < kAxes; ++i) o += fmt::format(" {} ({}) |", kAxisNames[i], kAxisUnits[i]);
  o += "\n| --- |";
  for (std::size_t i = 0; i < kAxes; ++i) o += " --- |";
  o += '\n';
  for (const StudyCase& c : cases) {
    o += "| " + c.label + " |";
    for (std::size_t i = 0; i < kAxes; ++i) o += fmt::format(" {:.4g} |", c.mae[i]);
    o += '\n';
  }
  return o;
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t c = s.find(',', start);
    out.push_back(s.substr(start, c - start));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  return out;
}

}  // namespace

std::string source_errors(const std::string& name) {
  if (name == "vibration") return "amplitude,frequency,phase";
  if (name == "adc") return "quantization";
  if (name == "scale" || name == "cross-axis" || name == "bias" || name == "noise" ||
      name == "quantization" || name == "amplitude" || name == "frequency" ||
      name == "phase" || name == "timing")
    return name;
  return {};
}

std::string source_label(const std::string& name) {
  if (name == "scale") return "scale factor";
  if (name == "cross-axis") return "cross-axis";
  if (name == "bias") return "bias";
  if (name == "noise") return "noise";
  if (name == "quantization" || name == "adc") return "ADC";
  if (name == "vibration") return "vibration (amplitude, frequency, phase)";
  return name;
}

CLI::App* add_study_command(CLI::App& app, StudyOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "study",
      "The paper's Monte Carlo figures offline: mean |error| against time for several cluster "
      "counts (Figures 9-14) and per error source for 2 clusters (Figures 15-20), each over "
      "--trials dispersed rocket flights run through gyrolessd --replay");
  cmd->footer("\nWrites DIR/study.md, DIR/study.json, DIR/mc_*.png, DIR/breakdown_*.png and "
              "their .dat files. Exit codes: 0 done, 64 usage, 65/70 a step failed, 73/74 "
              "cannot write. See docs/hil.md.");
  cmd->add_option("--out", o.out_dir, "Output directory")->required();
  cmd->add_option_function<std::string>(
         "--clusters",
         [&o](const std::string& s) {
           o.clusters.clear();
           for (const std::string& x : split(s)) {
             int v = 0;
             if (!CLI::detail::lexical_cast(x, v) || v < 1 || v > 65535)
               throw CLI::ValidationError("--clusters", "'" + x + "' is not 1..65535");
             o.clusters.push_back(v);
           }
         },
         "Cluster counts of the Monte Carlo figures (default 2,10,100,500)")
      ->type_name("LIST");
  cmd->add_option("--trials", o.trials, "Monte Carlo trials per configuration")
      ->check(CLI::Range(1, 10000))
      ->default_val(20);
  cmd->add_option("--breakdown-clusters", o.breakdown_clusters,
                  "Clusters of the error breakdown")
      ->check(CLI::Range(1, 65535))
      ->default_val(2);
  cmd->add_option_function<std::string>(
         "--sources",
         [&o](const std::string& s) {
           o.sources = split(s);
           for (const std::string& x : o.sources)
             if (source_errors(x).empty())
               throw CLI::ValidationError("--sources", "unknown error source '" + x + "'");
         },
         "Error sources of the breakdown (default scale,cross-axis,bias,noise,quantization,"
         "vibration; vibration = amplitude,frequency,phase)")
      ->type_name("LIST");
  cmd->add_flag("!--no-monte-carlo", o.monte_carlo, "Skip the cluster-count figures");
  cmd->add_flag("!--no-breakdown", o.breakdown, "Skip the error breakdown");
  cmd->add_flag("!--no-plots", o.plots, "Write the tables and data only");
  cmd->add_option("--seed", o.seed, "Run seed")->default_val(1);
  cmd->add_option("--duration", o.duration_s, "Flight time per trial, s")
      ->check(CLI::PositiveNumber)
      ->default_val(0.25);
  cmd->add_option("--rate", o.rate_hz, "Sample rate, Hz")
      ->check(CLI::PositiveNumber)
      ->default_val(2000.0);
  cmd->add_option("--gyrolessd", o.gyrolessd,
                  "The daemon to replay through (default: the build tree's, else PATH)");
  cmd->add_flag("--progress", o.progress, "Show progress on stderr even when not a terminal");
  cmd->add_flag("--keep", o.keep, "Keep every trial's files under DIR/trials");
  cmd->add_option_function<std::string>(
         "--filters",
         [&o](const std::string& s) {
           o.filters.clear();
           for (const std::string& x : split(s)) {
             if (x != "off" && x != "forward" && x != "smoother")
               throw CLI::ValidationError("--filters",
                                          "'" + x + "' is not off, forward or smoother");
             if (std::find(o.filters.begin(), o.filters.end(), x) != o.filters.end())
               throw CLI::ValidationError("--filters", "'" + x + "' is listed twice");
             o.filters.push_back(x);
           }
         },
         "[filter] modes to run every configuration with, side by side in the tables and "
         "plots (default off: per-sample only; e.g. off,forward,smoother)")
      ->type_name("LIST");
  return cmd;
}

int run_study(const StudyOptions& o) {
  const std::string gyrolessd =
      o.gyrolessd.empty() ? find_tool("daemon/gyrolessd", "gyrolessd") : o.gyrolessd;
  const fs::path out(o.out_dir);
  try {
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw OutputError(OutputError::Kind::kCreate, "cannot create " + out.string() + ": " + ec.message());
    Progress progress(o.progress);
    const std::size_t steps =
        static_cast<std::size_t>(o.trials) *
        ((o.monte_carlo ? o.clusters.size() : 0) + (o.breakdown ? o.sources.size() : 0)) *
        o.filters.size();
    std::size_t step = 0;
    std::vector<StudyCase> mc, bd;
    if (o.monte_carlo)
      for (int m : o.clusters)
        for (const std::string& f : o.filters)
          mc.push_back(run_case(o, gyrolessd, fmt::format("m{}", m),
                                fmt::format("{} clusters", m), "paper", f, m, progress, step,
                                steps));
    if (o.breakdown)
      for (const std::string& s : o.sources)
        for (const std::string& f : o.filters)
          bd.push_back(run_case(o, gyrolessd, s, source_label(s), source_errors(s), f,
                                o.breakdown_clusters, progress, step, steps));
    progress.done();

    std::vector<PlotSpec> specs;
    for (const StudyCase& c : mc) write_data(out / fmt::format("mc_{}.dat", c.key), c);
    for (const StudyCase& c : bd) write_data(out / fmt::format("breakdown_{}.dat", c.key), c);
    if (!mc.empty()) {
      auto s = case_plots(out, "mc", mc, "paper errors, by cluster count", o.trials);
      specs.insert(specs.end(), s.begin(), s.end());
    }
    if (!bd.empty()) {
      auto s = case_plots(out, "breakdown", bd,
                          fmt::format("{} clusters, each error source alone", o.breakdown_clusters),
                          o.trials);
      specs.insert(specs.end(), s.begin(), s.end());
    }
    std::string plot_error;
    if (o.plots && !specs.empty()) plot_error = render_plots(specs, out / "study.gp");
    if (!plot_error.empty()) spdlog::error("study: plots: {}", plot_error);

    std::string md = "# Monte Carlo study: the paper's Figures 9-20\n\nWritten by `gyroless-hil "
                     "study` (docs/hil.md). Each configuration ran " +
                     std::to_string(o.trials) +
                     " dispersed rocket flights (`simulate --scenario rocket-mc --trial k`, seed " +
                     std::to_string(o.seed) +
                     ") through `gyrolessd --replay`; the numbers are the mean absolute error "
                     "over every estimate of every trial.\n\n";
    if (o.filters.size() > 1 || o.filters.front() != "off") {
      md += "Each configuration ran with `[filter] mode` =";
      for (std::size_t k = 0; k < o.filters.size(); ++k)
        md += fmt::format("{} `{}`", k ? "," : "", o.filters[k]);
      md += " on the same flights (rows and curves named after the mode; `off` is the "
            "per-sample estimate). On the paper's errors the sensors are uncalibrated: the "
            "filter cannot average their static errors away, so it follows the per-sample "
            "estimates there and gains nothing (docs/estimators.md, section 7); the noise and "
            "ADC rows of the breakdown show what it adds on white errors.\n\n";
    }
    if (!mc.empty()) {
      md += "## Mean absolute error by cluster count (paper errors)\n\n" +
            table(mc, "clusters") + "\n";
      md += "Mean |truth| over the same estimates (for scale):";
      for (std::size_t i = 0; i < kAxes; ++i)
        md += fmt::format(" {} {:.4g} {}{}", kAxisNames[i], mc.front().mean_abs_truth[i],
                          kAxisUnits[i], i + 1 < kAxes ? "," : ".\n\n");
    }
    if (!bd.empty())
      md += fmt::format("## Error breakdown: {} clusters, each source alone\n\n",
                        o.breakdown_clusters) +
            table(bd, "error source") + "\n";
    if (o.plots && plot_error.empty() && !specs.empty()) {
      md += "## Plots\n\n";
      for (const PlotSpec& s : specs)
        md += fmt::format("- [{}]({})\n", s.title, s.png.filename().string());
    }
    std::string js = "{\n  \"format\": \"gyroless-study 1\",\n  \"trials\": " +
                     std::to_string(o.trials) + ",\n  \"monte_carlo\": [\n";
    for (std::size_t k = 0; k < mc.size(); ++k) js += json_case(mc[k]) + (k + 1 < mc.size() ? ",\n" : "\n");
    js += "  ],\n  \"breakdown\": [\n";
    for (std::size_t k = 0; k < bd.size(); ++k) js += json_case(bd[k]) + (k + 1 < bd.size() ? ",\n" : "\n");
    js += "  ]\n}\n";
    {
      AtomicFile f(out / "study.md");
      f.write(md);
      f.commit();
    }
    {
      AtomicFile f(out / "study.json");
      f.write(js);
      f.commit();
    }
    std::fputs(md.c_str(), stdout);
    spdlog::info("study: wrote {}", (out / "study.md").string());
    return plot_error.empty() ? kExitOk : kExitSoftware;
  } catch (const Failure& e) {
    spdlog::error("study: {}", e.what());
    return e.code;
  } catch (const OutputError& e) {
    spdlog::error("study: {}", e.what());
    return kExitCantCreate;
  } catch (const std::exception& e) {
    spdlog::error("study: {}", e.what());
    return kExitSoftware;
  }
}

}  // namespace gyroless::hil
