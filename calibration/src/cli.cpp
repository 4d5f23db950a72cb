#include "gyroless/calibration/cli.hpp"

#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/sha256.hpp"
#include "gyroless/calibration/simulate.hpp"
#include "gyroless/fileio/atomic_file.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

#ifndef GYROLESS_VERSION
#define GYROLESS_VERSION "0"
#endif

namespace gyroless::calibration {
namespace {

struct IoError : std::runtime_error {
  int code;
  IoError(int c, const std::string& s) : std::runtime_error(s), code(c) {}
};

/// Writes `text` to `path` atomically (fileio::AtomicFile: never a partial file, never over
/// an input such as the recording or the plan, never over a special file).
void write_atomic(const std::filesystem::path& path, const std::string& text) {
  try {
    fileio::AtomicFile f(path);
    f.write(text);
    f.commit();
  } catch (const fileio::WriteError& e) {
    throw IoError(e.kind() == fileio::WriteError::Kind::kWrite ? kCalExitIoErr : kCalExitCantCreate,
                  e.what());
  }
}

int exit_for(CalibrationError::Kind k) {
  switch (k) {
    case CalibrationError::Kind::kPlan: return kCalExitConfig;
    case CalibrationError::Kind::kInput: return kCalExitNoInput;
    case CalibrationError::Kind::kFile: return kCalExitConfig;
    case CalibrationError::Kind::kData:
    case CalibrationError::Kind::kUnobservable:
    case CalibrationError::Kind::kSolve:
    case CalibrationError::Kind::kModel: return kCalExitDataErr;
  }
  return kCalExitSoftware;
}

struct CalOptions {
  std::string recording, plan, output, report;
  int cluster{-1};
};

struct SimOptions {
  std::string out;
  std::uint64_t seed{1};
  int cluster{1};
  double segment_s{2.0};
  double gap_s{0.2};
  double rate_hz{2000.0};
  std::vector<double> rates{12.0, 25.0};
  double tilt_deg{90.0};
  int mounts{3};
  bool encoder{false};
  std::string errors{"paper,bias"};
  std::string iface{"can0"};
  // What a real table gives (docs/calibration.md, "Simulated recordings").
  double rate_error{0.0};
  std::vector<double> f0_misalignment_mrad{0.0, 0.0, 0.0};
  std::vector<double> spacing_error_mm{0.0, 0.0, 0.0};
  double vibration_sigma{0.0};
};

int run_calibrate(const CalOptions& o) {
  const TestPlan plan = parse_plan(o.plan);
  if (o.cluster != plan.cluster_id)
    throw CalibrationError(CalibrationError::Kind::kPlan,
                           fmt::format("{}:1: the plan is for cluster {}, --cluster says {}",
                                       plan.file, plan.cluster_id, o.cluster));
  spdlog::info("gyroless-cal: cluster {}: plan {} ({} mounts, {} segments), recording {}",
               plan.cluster_id, plan.file, plan.mounts.size(), plan.segments.size(), o.recording);
  const Recording rec = read_recording(o.recording, plan);
  // Every output is checked against the inputs (now registered) before the fit: none of them
  // is written when one of them may not be.
  for (const std::string& out : {o.output, o.report}) {
    if (out.empty()) continue;
    try {
      fileio::check_output(out);
    } catch (const fileio::WriteError& e) {
      throw IoError(kCalExitCantCreate, e.what());
    }
  }
  for (const std::string& w : rec.report.warnings) spdlog::warn("{}", w);
  spdlog::info("gyroless-cal: {} frames of cluster {}, {} samples in segments, SHA-256 {}",
               rec.report.frames_of_cluster, plan.cluster_id,
               rec.report.accepted - rec.report.outside_segments, rec.report.sha256);
  SolveOptions so;
  so.progress = [](int it, double cost, double grad) {
    spdlog::info("gyroless-cal: iteration {:3d}: cost {:.6e}, max |gradient| {:.3e}", it, cost, grad);
  };
  const CalibrationResult r = calibrate(plan, rec.segments, so, statistics_source(plan, rec));
  for (const std::string& w : r.warnings) spdlog::warn("{}", w);
  CalibrationFileInfo info;
  info.recording = std::filesystem::path(o.recording).filename().string();
  info.recording_sha256 = rec.report.sha256;
  info.plan = std::filesystem::path(o.plan).filename().string();
  info.plan_sha256 = plan.sha256;
  info.created_utc = utc_now();
  info.tool_version = GYROLESS_VERSION;
  write_atomic(o.output, format_calibration_file(r, info));
  spdlog::info("gyroless-cal: chi2/dof {:.4f}, model check {:.3f} on {:.0f} dof (p {:.2g}), "
               "{} iterations in {} pass(es) ({}); wrote {}", r.chi2_per_dof(), r.model.ratio(),
               r.model.harmonic_dof, r.model.p_value, r.iterations, r.passes, r.termination,
               o.output);
  if (!o.report.empty()) {
    write_atomic(o.report, format_report(plan, rec.report, r));
    spdlog::info("gyroless-cal: wrote {}", o.report);
  }
  return kCalExitOk;
}

int run_simulate(const SimOptions& o) {
  std::string bad;
  const auto errors = sim::parse_error_switches(o.errors, &bad);
  if (!errors) {
    spdlog::error("simulate: --errors: unknown error source '{}'", bad);
    return kCalExitUsage;
  }
  StandardPlanOptions po;
  po.cluster_id = static_cast<std::uint16_t>(o.cluster);
  po.segment_s = o.segment_s;
  po.gap_s = o.gap_s;
  po.rates_radps = o.rates;
  po.tilt_rad = o.tilt_deg * kPi / 180.0;
  po.mounts = o.mounts;
  // Write the plan and read it back, so every segment carries its real file line.
  const std::filesystem::path dir(o.out);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    spdlog::error("simulate: cannot create {}", dir.string());
    return kCalExitCantCreate;
  }
  const std::string plan_text = format_plan(standard_plan(po));
  const TestPlan plan = parse_plan_text(plan_text, (dir / "plan.toml").string());
  const sim::ErrorModel model = sim::ErrorModel::with(*errors);
  TruthOptions to;
  to.vibration_sigma = o.vibration_sigma;
  for (int a = 0; a < 3; ++a) {
    to.f0_misalignment_rad[a] = 1e-3 * o.f0_misalignment_mrad[static_cast<std::size_t>(a)];
    to.spacing_error_m[a] = 1e-3 * o.spacing_error_mm[static_cast<std::size_t>(a)];
  }
  const TableTruth truth = draw_table_truth(plan, model, o.seed, 0, to);
  TableSimOptions so;
  so.rate_error = o.rate_error;
  so.rate_hz = o.rate_hz;
  so.seed = o.seed;
  so.encoder = o.encoder;
  so.iface = o.iface;
  spdlog::info("simulate: cluster {}, {} segments, {:.1f} s at {} Hz, errors {}, seed {}",
               plan.cluster_id, plan.segments.size(), plan.segments.back().end_s, o.rate_hz,
               errors->describe(), o.seed);
  const std::string log = simulate_recording(plan, truth, so);
  write_atomic(dir / "table.log", log);
  write_atomic(dir / "plan.toml", plan_text);
  write_atomic(dir / "truth.toml", format_truth(truth, plan));
  spdlog::info("simulate: wrote {}/table.log, plan.toml, truth.toml", dir.string());
  return kCalExitOk;
}

}  // namespace

int gyroless_cal_main(int argc, char** argv) {
  spdlog::set_default_logger(spdlog::stderr_color_mt("gyroless-cal"));
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  CLI::App app{"gyroless-cal: spin-table calibration of a gyroless accelerometer cluster "
               "(docs/calibration.md)",
               "gyroless-cal"};
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "Only log warnings and errors");
  CalOptions co;
  app.add_option("--recording", co.recording, "candump log of the table run (candump -l)");
  app.add_option("--plan", co.plan, "Test plan (TOML): mounts and segments");
  app.add_option("--cluster", co.cluster, "Cluster id to calibrate (must match the plan)")
      ->check(CLI::Range(0, 65535));
  app.add_option("--output", co.output, "Calibration file to write (cluster-ID.cal.toml)");
  app.add_option("--report", co.report, "Fit report to write (Markdown)");
  SimOptions so;
  CLI::App* sim_cmd = app.add_subcommand(
      "simulate", "Write a simulated table recording (table.log), its plan (plan.toml) and the "
                  "true errors (truth.toml) into --out");
  sim_cmd->add_option("--out", so.out, "Output directory (created if missing)")->required();
  sim_cmd->add_option("--seed", so.seed, "Seed of the sensor errors, noise and table angles")
      ->default_val(1);
  sim_cmd->add_option("--cluster", so.cluster, "Cluster id")->check(CLI::Range(0, 65535))->default_val(1);
  sim_cmd->add_option("--segment-s", so.segment_s, "Duration of every segment, s")
      ->check(CLI::PositiveNumber)->default_val(2.0);
  sim_cmd->add_option("--gap-s", so.gap_s, "Gap between segments (ramps, re-mounting), s")
      ->check(CLI::NonNegativeNumber)->default_val(0.2);
  sim_cmd->add_option("--rate-hz", so.rate_hz, "Sample rate, Hz")->check(CLI::PositiveNumber)->default_val(2000.0);
  sim_cmd->add_option("--rates-rad-s", so.rates, "Table rates; each is run both ways")
      ->delimiter(',')->default_str("12,25");
  sim_cmd->add_option("--tilt-deg", so.tilt_deg, "Table axis from the vertical, deg (90: horizontal)")
      ->default_val(90.0);
  sim_cmd->add_option("--mounts", so.mounts, "Mounts: 1 (+x), 2 (+x, +y) or 3 (+x, +y, +z)")
      ->check(CLI::Range(1, 3))->default_val(3);
  sim_cmd->add_flag("--encoder", so.encoder, "Also write table-encoder frames");
  sim_cmd->add_option("--errors", so.errors, "Error sources (gyroless-hil simulate's list)")
      ->default_val("paper,bias");
  sim_cmd->add_option("--can-iface", so.iface, "Interface name in the log")->default_val("can0");
  sim_cmd->add_option("--rate-error", so.rate_error,
                      "The table turns at plan rate x (1 + this): a plan that is not the table")
      ->check(CLI::Range(-0.5, 0.5))->default_val(0.0);
  sim_cmd->add_option("--f0-misalignment-mrad", so.f0_misalignment_mrad,
                      "F0's misalignment about x,y,z, mrad (F0 is not symmetric)")
      ->delimiter(',')->expected(3)->default_str("0,0,0");
  sim_cmd->add_option("--spacing-error-mm", so.spacing_error_mm,
                      "True F0->Fj spacing minus the plan's, x,y,z, mm (a lever arm not as drawn)")
      ->delimiter(',')->expected(3)->default_str("0,0,0");
  sim_cmd->add_option("--vibration-sigma", so.vibration_sigma,
                      "True vibration amplitude x frequency factors drawn as 1 + N(0, this^2)")
      ->check(CLI::NonNegativeNumber)->default_val(0.0);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? kCalExitOk : kCalExitUsage;
  }
  if (quiet) spdlog::set_level(spdlog::level::warn);
  try {
    if (*sim_cmd) return run_simulate(so);
    std::string missing;
    if (co.recording.empty()) missing += " --recording";
    if (co.plan.empty()) missing += " --plan";
    if (co.cluster < 0) missing += " --cluster";
    if (co.output.empty()) missing += " --output";
    if (!missing.empty()) {
      spdlog::error("gyroless-cal: missing{} (see --help)", missing);
      return kCalExitUsage;
    }
    return run_calibrate(co);
  } catch (const CalibrationError& e) {
    spdlog::error("gyroless-cal: {}", e.what());
    return exit_for(e.kind());
  } catch (const IoError& e) {
    spdlog::error("gyroless-cal: {}", e.what());
    return e.code;
  } catch (const std::exception& e) {
    spdlog::error("gyroless-cal: internal error: {}", e.what());
    return kCalExitSoftware;
  }
}

}  // namespace gyroless::calibration
