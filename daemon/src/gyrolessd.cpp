#include "gyroless/daemon/gyrolessd.hpp"

#include "gyroless/config/config.hpp"
#include "gyroless/pipeline/calibrations.hpp"
#include "gyroless/daemon/journal_sink.hpp"
#include "gyroless/daemon/live.hpp"
#include "filter_log.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <exception>
#include <string_view>
#include <string>

#ifndef GYROLESS_VERSION
#define GYROLESS_VERSION "unknown"
#endif

namespace gyroless {

int exit_code(ReplayStatus status) noexcept {
  switch (status) {
    case ReplayStatus::kOk: return kExitOk;
    case ReplayStatus::kBadData: return kExitDataErr;
    case ReplayStatus::kCannotOpenInput: return kExitNoInput;
    case ReplayStatus::kReadError: return kExitIoErr;
    case ReplayStatus::kCannotCreateOutput: return kExitCantCreate;
    case ReplayStatus::kWriteError: return kExitIoErr;
  }
  return kExitSoftware;
}

namespace {

constexpr const char* kFooter = R"(Modes:
  --replay SAMPLES.csv --output RATES.csv
      Offline replay: runs the estimation pipeline on a SAMPLES.csv file as fast as the
      machine allows and writes one RATES.csv row per sample instant. The output is written
      to RATES.csv.partial and renamed to RATES.csv only if every input row was good.
  --replay RUN.log
      The input may be a candump log (name ending in .log, or first line starting with "("):
      every frame is checked as on the bus ([can] in the configuration); good samples are
      estimated with the drive phase and time stamp of their frame. Every rejected frame or
      bad line is reported as FILE:LINE and counted by kind; good frames are all used.
  --output OUT.log
      An output name ending in .log writes the frames gyrolessd would send (CANaerospace,
      rate state, and a health frame every [can] health_period_s of sample time) as a
      candump log on the [can] output interface, instead of RATES.csv.
  (no --replay)
      Live mode: reads cluster sample frames from the [can] interfaces (SocketCAN, CAN FD,
      kernel filters, error frames, receive-overflow counter) and publishes the CANaerospace,
      rate-state and health frames on the [can] output interface. One event loop; frames of
      one sample counter are fused when every non-stale cluster is in, or after [can]
      deadline_s (degraded); [can] output_every averages outputs; [daemon] applies
      SCHED_FIFO, mlockall and CPU affinity. Under systemd (Type=notify): READY=1 once the
      sockets are bound, STATUS= lines, WATCHDOG=1 from the loop, logs with journal
      priorities. Counters are logged every [daemon] stats_period_s.
      Signals: SIGTERM/SIGINT stop cleanly (exit 0) after a last health frame (stopping);
      SIGHUP reloads the configuration, keeping the running one if the new one is invalid.
      An interface that goes down is reopened when it comes back.
      Test only: --test-stall-after SECONDS stops the event loop after that long (watchdog
      pings stop; the process stays alive until killed). See docs/daemon.md.

Exit codes:
  0 ok, 64 usage error, 65 bad input data (output left as .partial), 66 cannot open input
  or configuration, 69 a CAN interface cannot be opened (live), 70 internal error, 71 the
  event loop cannot be set up (live), 73 cannot create output, 74 I/O error, 77 a [daemon]
  real-time option is not permitted (live), 78 bad configuration (every error is logged as
  FILE:LINE:COLUMN: key: message).

Files: docs/configuration.md, docs/file-formats.md, docs/daemon.md)";

std::shared_ptr<spdlog::logger> make_logger() {
  auto logger = spdlog::get("gyrolessd");
  if (!logger) {
    // The journal's <N> priority prefixes when stderr is the journal, else the terminal sink.
    logger = std::make_shared<spdlog::logger>("gyrolessd", make_log_sink());
    spdlog::register_logger(logger);
  }
  return logger;
}

void log_config(spdlog::logger& log, const Config& cfg) {
  log.info("config {}: method {}, fusion {}, {} cluster(s)", cfg.source, to_string(cfg.method),
           to_string(cfg.fusion.method), cfg.clusters.size());
  for (const auto& c : cfg.clusters) {
    const Vec3 deg = c.orientation_rad * (180.0 / kPi);
    log.debug("  cluster {}: position [{}, {}, {}] m, orientation [{}, {}, {}] deg", c.id,
              c.mount.position_m.x(), c.mount.position_m.y(), c.mount.position_m.z(), deg.x(),
              deg.y(), deg.z());
    if (c.correction) {
      log.info("  cluster {}: calibrated from {}", c.id, c.calibration_file.string());
    }
  }
}

void log_summary(spdlog::logger& log, const ReplayResult& r) {
  const double rate = r.elapsed_s > 0.0 ? static_cast<double>(r.rows) / r.elapsed_s : 0.0;
  log.info("replay: {} lines, {} samples used, {} bad rows; {} outputs ({} good, {} degraded, "
           "{} invalid); {:.3f} s, {:.0f} samples/s",
           r.lines, r.rows, r.bad_rows, r.outputs, r.counters.outputs_good,
           r.counters.outputs_degraded, r.counters.outputs_invalid, r.elapsed_s, rate);
  if (r.warming_up > 0) {
    log.info("replay: {} instants while the estimators warmed up got no row", r.warming_up);
  }
  if (r.counters.filter_fused > 0) {
    log_filter_activity(log, filter_activity(r.counters, PipelineCounters{}), true);
  }
  for (const auto& c : r.clusters) {
    log.info("  cluster {}: {} samples, {} invalid estimates, {} rejected by fusion, missing "
             "from {} instants",
             c.id, c.samples, c.invalid, c.rejected, c.missing);
  }
  if (r.candump_input) {
    const auto& in = r.intake;
    log.info("candump: {} frames ({} ignored, not sample frames), {} samples, {} rejected, "
             "{} lost (counter gaps), {} bad lines",
             in.frames, in.ignored, in.samples, in.rejected_total(), in.missing, r.bad_lines);
    std::string kinds;
    for (std::size_t k = 1; k < can::kRejectKinds; ++k) {
      const std::uint64_t n = in.rejected.counts[k];
      if (n == 0) continue;
      if (!kinds.empty()) kinds += ", ";
      kinds += std::string(can::reject_name(static_cast<can::Reject>(k))) + " " +
               std::to_string(n);
    }
    if (!kinds.empty()) log.warn("candump: rejected frames by kind: {}", kinds);
    for (const auto& c : r.intake_clusters) {
      log.info("  cluster {}: {} frames, {} samples, {} rejected, {} lost", c.id, c.frames,
               c.samples, c.rejected, c.missing);
    }
  }
  if (r.candump_output) {
    log.info("output log: {} frames for {} estimates, {} health frames", r.frames_written,
             r.outputs, r.health_frames);
  }
}

}  // namespace

int gyrolessd_main(int argc, char** argv) {
  CLI::App app{"gyrolessd " GYROLESS_VERSION
               ": angular rate and angular acceleration from clusters of 7 triaxial "
               "accelerometers, without gyroscopes",
               "gyrolessd"};
  app.footer(kFooter);
  std::string config_path;
  std::string replay_path;
  std::string output_path;
  std::string level = "info";
  app.add_option("--config", config_path, "Configuration file (TOML, docs/configuration.md)")
      ->required()
      ->type_name("FILE");
  auto* replay_opt =
      app.add_option("--replay", replay_path,
                     "Replay this SAMPLES.csv or candump log instead of reading CAN")
          ->type_name("SAMPLES.csv|RUN.log");
  auto* output_opt =
      app.add_option("--output", output_path,
                     "Where to write RATES.csv, or the output frames as a candump log if the "
                     "name ends in .log (with --replay)")
          ->type_name("RATES.csv|OUT.log");
  replay_opt->needs(output_opt);
  output_opt->needs(replay_opt);
  app.add_option("--log-level", level, "Log verbosity (default: info)")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->type_name("LEVEL");
  double stall_after = -1.0;
  app.add_option("--test-stall-after", stall_after,
                 "Test only: stop the live event loop after this many seconds")
      ->check(CLI::NonNegativeNumber)
      ->type_name("SECONDS")
      ->group("");  // hidden: documented in the footer and docs/daemon.md
  app.set_version_flag("--version", "gyrolessd " GYROLESS_VERSION);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help / version / the error
    return code == 0 ? kExitOk : kExitUsage;
  }

  auto log = make_logger();
  log->set_level(spdlog::level::from_str(level));

  Config config;
  try {
    config = load_config(config_path);
  } catch (const ConfigError& e) {
    for (const auto& d : e.diagnostics()) log->error("{}", d.to_string());
    if (e.kind() == ConfigError::Kind::kCannotOpen) return kExitNoInput;
    log->error("{}: {} configuration error(s)", config_path, e.diagnostics().size());
    return kExitConfig;
  }
  if (const auto problems = apply_calibrations(config); !problems.empty()) {
    for (const auto& d : problems) log->error("{}", d.to_string());
    log->error("{}: {} calibration file(s) rejected", config_path, problems.size());
    return kExitConfig;
  }
  for (const auto& w : config.warnings) log->warn("{}", w.to_string());
  log_config(*log, config);

  if (replay_path.empty() && config.filter.mode == FilterMode::kSmoother) {
    log->error("{}: [filter] mode = \"smoother\" needs the whole recording before its first "
               "estimate: it runs with --replay only; live, use mode = \"forward\"",
               config_path);
    return kExitConfig;
  }
  if (replay_path.empty()) {
    LiveOptions live;
    live.config_path = config_path;
    live.test_stall_after_s = stall_after;
    try {
      return run_live(config, live, *log);
    } catch (const std::exception& e) {
      log->critical("internal error: {}", e.what());
      return kExitSoftware;
    }
  }

  ReplayOptions options;
  options.on_error = [&](const std::string& m) { log->error("{}", m); };
  options.on_event = [&](const std::string& m, bool warning) {
    if (warning) {
      log->warn("{}", m);
    } else {
      log->info("{}", m);
    }
  };
  ReplayResult result;
  try {
    log->info("replaying {} -> {}", replay_path, output_path);
    result = replay(config, replay_path, output_path, options);
  } catch (const std::exception& e) {
    log->critical("internal error: {}", e.what());
    return kExitSoftware;
  }

  if (result.bad_rows > result.errors.size()) {
    log->error("{}: {} more bad rows not shown ({} in all)", replay_path,
               result.bad_rows - result.errors.size(), result.bad_rows);
  }
  if (!result.message.empty()) log->error("{}", result.message);
  if (result.status == ReplayStatus::kCannotOpenInput ||
      result.status == ReplayStatus::kCannotCreateOutput) {
    return exit_code(result.status);
  }
  log_summary(*log, result);
  if (result.status == ReplayStatus::kOk) {
    log->info("wrote {} ({} rows)", result.written.string(), result.outputs);
  } else {
    log->error("{}: output left as {} ({} rows); it is not a complete result",
               to_string(result.status), result.written.string(), result.outputs);
  }
  return exit_code(result.status);
}

}  // namespace gyroless
