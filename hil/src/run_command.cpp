// `gyroless-hil run` (docs/hil.md, "gyroless-hil run"): the command line, the run's config,
// the offline run (gyrolessd --replay), the per-sample baseline with the filter on, the
// comparison with the truth, the scenario's checks and the report. The run over a bus is
// run_live.cpp.
#include "gyroless/hil/run.hpp"

#include "run_internal.hpp"

#include "gyroless/fileio/guard.hpp"
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/exit_codes.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/process.hpp"
#include "gyroless/hil/replay.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>
#include <toml++/toml.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#ifndef GYROLESS_SOURCE_DIR
#define GYROLESS_SOURCE_DIR ""
#endif

namespace gyroless::hil {
namespace {

namespace fs = std::filesystem;

using run_detail::RunFailure;
using run_detail::write_text;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw RunFailure(kExitNoInput, "cannot open " + p.string());
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}


/// config.toml for the run: the scenario's, with these keys of `table` set (replaced where the
/// scenario has them, added otherwise; the table is added when it has none).
std::string run_config(const std::string& text, const std::string& table,
                       const std::vector<std::pair<std::string, std::string>>& can_keys) {
  std::istringstream in(text);
  std::string out, line;
  const std::string header = "[" + table + "]";
  bool in_can = false, saw_can = false;
  std::vector<bool> wrote(can_keys.size(), false);
  const auto key_of = [](const std::string& l) { return l.substr(0, l.find_first_of(" =")); };
  const auto finish_can = [&]() {
    if (!in_can) return;
    for (std::size_t i = 0; i < can_keys.size(); ++i)
      if (!wrote[i]) out += can_keys[i].first + " = " + can_keys[i].second + "\n";
    in_can = false;
  };
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '[') {
      finish_can();
      if (line.rfind(header, 0) == 0) in_can = saw_can = true;
    } else if (in_can) {
      bool replaced = false;
      for (std::size_t i = 0; i < can_keys.size() && !replaced; ++i) {
        if (key_of(line) != can_keys[i].first) continue;
        out += can_keys[i].first + " = " + can_keys[i].second + "\n";
        wrote[i] = replaced = true;
      }
      if (replaced) continue;
    }
    out += line + "\n";
  }
  finish_can();
  if (!saw_can) {
    out += "\n" + header + "\n";
    for (const auto& [k, v] : can_keys) out += k + " = " + v + "\n";
  }
  return out;
}

}  // namespace

CLI::App* add_run_command(CLI::App& app, RunOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "run",
      "Hardware-in-the-loop run: bring up vcan (re-running itself through hil/vm/with-vcan "
      "when needed), start gyrolessd --config on it, capture its output frames, replay "
      "--sim DIR's samples.log, stop the daemon with SIGTERM, compare with the truth, check "
      "DIR/expect.toml, write the report and plots");
  cmd->footer(R"(
Exit codes: 0 every check held; 1 a check failed (the report's "Scenario checks" says which);
64 usage; 66 an input is missing; 69 no CAN interface / cannot start a program; 70 internal
error; 73 cannot write the outputs; 74 reading the capture or the truth back failed
part-way; 124/125 with-vcan timed out / failed. See docs/hil.md.)");
  cmd->add_option("--sim", o.sim_dir,
                  "simulate's output directory (samples.log, config.toml, truth.csv, expect.toml)")
      ->required();
  cmd->add_option("--out", o.out_dir, "Where the report, plots and run files go")->required();
  cmd->add_option("--iface", o.iface, "CAN interface (written into the run's config)")
      ->default_val("vcan0");
  cmd->add_option("--speed", o.speed, "Replay speed factor (1 = real time)")
      ->check(CLI::PositiveNumber)
      ->default_val(1.0);
  cmd->add_option("--gyrolessd", o.gyrolessd, "The daemon (default: the build tree's, else PATH)");
  cmd->add_option("--with-vcan", o.with_vcan, "hil/vm/with-vcan to re-run through");
  cmd->add_option("--vcan-timeout", o.vcan_timeout_s, "with-vcan --timeout, s")
      ->default_val(600);
  cmd->add_flag("--offline", o.offline,
                "No bus: gyrolessd --replay samples.log --output capture.log (checks the "
                "scenario without SocketCAN; link actions are skipped)");
  cmd->add_flag("--no-vm", o.no_vm, "Never re-run through with-vcan (the interface must exist)");
  cmd->add_flag("--progress", o.progress, "Show replay progress even when stderr is no terminal");
  cmd->add_flag("!--no-plots", o.plots, "No PNG plots");
  cmd->add_option("--node-id", o.node_id, "The daemon's [can] node_id")
      ->check(CLI::Range(1, 255))
      ->default_val(1);
  cmd->add_option("--health-period", o.health_period_s,
                  "[can] health_period_s of the run's config, s")
      ->check(CLI::PositiveNumber)
      ->default_val(0.01);
  cmd->add_option("--deadline", o.deadline_s,
                  "[can] deadline_s of the run's config, s (default: the scenario's). Tests set "
                  "it far above the stalls of the machine (a QEMU guest stalls for tens of ms), "
                  "so that no set misses it by the machine's timing")
      ->check(CLI::Range(1e-6, 10.0))
      ->type_name("S");
  cmd->add_option("--stale-timeout", o.stale_timeout_s,
                  "[can] stale_timeout_s of the run's config, s (default: the scenario's); "
                  "likewise")
      ->check(CLI::PositiveNumber)
      ->type_name("S");
  cmd->add_option("--filter", o.filter,
                  "[filter] mode of the run's config (default: the scenario's). With the filter "
                  "on, the report and plots show the per-sample estimates of the same samples "
                  "(gyrolessd --replay with the filter off) side by side")
      ->check(CLI::IsMember({"off", "forward"}))
      ->type_name("MODE");
  return cmd;
}

int run_run(const RunOptions& o) {
  try {
    const fs::path sim(o.sim_dir), out(o.out_dir);
    // Inside with-vcan the host's /tmp is not the guest's.
    if (!o.offline && !o.no_vm && std::getenv("GYROLESS_VCAN_RUNNER") == nullptr) {
      std::string wv = o.with_vcan.empty() ? std::string(GYROLESS_SOURCE_DIR) + "/hil/vm/with-vcan"
                                           : o.with_vcan;
      std::vector<std::string> argv = {wv, "--timeout", std::to_string(o.vcan_timeout_s), "--"};
      argv.push_back(self_exe_path().empty() ? o.argv.at(0) : self_exe_path());
      for (std::size_t i = 1; i < o.argv.size(); ++i) argv.push_back(o.argv[i]);
      spdlog::info("run: no bus here yet: re-running through {}", wv);
      Child c = Child::spawn(argv);
      return c.wait();
    }
    for (const char* f : {"samples.log", "config.toml", "truth.csv", "expect.toml"})
      if (!fs::exists(sim / f))
        throw RunFailure(kExitNoInput, fmt::format("{}: missing (run gyroless-hil simulate "
                                                   "--out {} first)", (sim / f).string(),
                                                   sim.string()));
    // No output of the run may replace the scenario it runs (--out = --sim, say).
    for (const char* f : {"samples.log", "config.toml", "truth.csv", "expect.toml", "samples.csv"})
      fileio::register_input(sim / f);
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw RunFailure(kExitCantCreate, "cannot create " + out.string() + ": " + ec.message());
    for (const char* f : {"capture.log", "report.md", "summary.json", "checks.txt", "daemon.log",
                          "replay.json", "per-sample.csv", "per-sample.toml", "per-sample.txt"})
      fs::remove(out / f, ec);
    const Expectation expect = load_expectation((sim / "expect.toml").string());
    const fs::path config = out / "config.toml";
    std::vector<std::pair<std::string, std::string>> keys = {
        {"interface", "\"" + o.iface + "\""}, {"health_period_s", fmt::format("{}", o.health_period_s)}};
    if (o.deadline_s > 0.0) keys.emplace_back("deadline_s", fmt::format("{}", o.deadline_s));
    if (o.stale_timeout_s > 0.0)
      keys.emplace_back("stale_timeout_s", fmt::format("{}", o.stale_timeout_s));
    std::string config_text = run_config(read_text(sim / "config.toml"), "can", keys);
    if (!o.filter.empty())
      config_text = run_config(config_text, "filter", {{"mode", "\"" + o.filter + "\""}});
    write_text(config, config_text);
    // The filter's mode as the daemon will read it (a bad file is its to report).
    std::string filter_mode = "off";
    try {
      filter_mode = toml::parse(config_text)["filter"]["mode"].value_or(std::string("off"));
    } catch (const toml::parse_error&) {
    }
    const std::string gyrolessd =
        o.gyrolessd.empty() ? find_tool("daemon/gyrolessd", "gyrolessd") : o.gyrolessd;
    const fs::path capture_path = out / "capture.log";
    const fs::path daemon_log = out / "daemon.log";
    RunObservation obs;
    ReportExtras extras;
    std::optional<PacingStats> replay_stats;

    if (o.offline) {
      spdlog::info("run: offline: {} --replay {}", gyrolessd, (sim / "samples.log").string());
      const int rc = run_process({gyrolessd, "--config", config.string(), "--replay",
                                  (sim / "samples.log").string(), "--output",
                                  capture_path.string()},
                                 {"/dev/null", "", daemon_log.string()});
      extras.bus.emplace_back("mode", "offline (gyrolessd --replay, no bus)");
      extras.bus.emplace_back("gyrolessd --replay exit status", std::to_string(rc));
      if (rc != 0 && rc != kExitDataErr)
        throw RunFailure(kExitSoftware, fmt::format("gyrolessd --replay exited with {} (see {})",
                                                    rc, daemon_log.string()));
      if (rc == kExitDataErr && fs::exists(capture_path.string() + ".partial"))
        fs::rename(capture_path.string() + ".partial", capture_path, ec);
    } else {
      run_detail::run_live(o, {sim, out, config, capture_path, daemon_log, gyrolessd}, expect, obs,
                           extras, replay_stats);
    }

    // Compare the captured output with the truth.
    bool found = false;
    obs.rejected_by_kind = count_rejections(daemon_log.string(), &found);
    obs.have_rejected_by_kind = found;
    obs.samples_missing = count_missing(daemon_log.string());
    {
      std::ifstream cin(capture_path, std::ios::binary);
      const CaptureResult cap = read_capture(cin, capture_path.string(), {o.node_id, {}});
      obs.clusters_fused = cap.clusters_fused;
      obs.flags = cap.flags;
      if (cap.last_health) obs.rejected_total = cap.last_health->frames_rejected;
    }
    CompareOptions co;
    if (filter_mode != "off") {
      // The per-sample estimates of the same samples, for the side by side: the same
      // configuration with the filter off, through gyrolessd --replay.
      const fs::path base_cfg = out / "per-sample.toml";
      const fs::path base_rates = out / "per-sample.csv";
      write_text(base_cfg, run_config(config_text, "filter", {{"mode", "\"off\""}}));
      spdlog::info("run: the per-sample baseline: {} --replay {} with [filter] mode = \"off\"",
                   gyrolessd, (sim / "samples.log").string());
      const int rc = run_process({gyrolessd, "--config", base_cfg.string(), "--replay",
                                  (sim / "samples.log").string(), "--output", base_rates.string()},
                                 {"/dev/null", "", (out / "per-sample.txt").string()});
      if (rc == kExitDataErr && fs::exists(base_rates.string() + ".partial"))
        fs::rename(base_rates.string() + ".partial", base_rates, ec);
      if ((rc != 0 && rc != kExitDataErr) || !fs::exists(base_rates))
        throw RunFailure(kExitSoftware,
                         fmt::format("the per-sample baseline: gyrolessd --replay exited with {} "
                                     "(see {})",
                                     rc, (out / "per-sample.txt").string()));
      co.baseline_path = base_rates.string();
      co.label = filter_mode + " filter";
      co.baseline_label = "per-sample";
      extras.bus.emplace_back("[filter] mode", filter_mode + " (the baseline: per-sample, " +
                                                   "gyrolessd --replay with the filter off)");
    }
    co.truth_path = (sim / "truth.csv").string();
    co.rates_path = capture_path.string();
    co.report_path = (out / "report.md").string();
    co.json_path = (out / "summary.json").string();
    co.node_id = o.node_id;
    if (o.plots) co.plots_dir = (out / "plots").string();
    {
      std::ifstream truth(co.truth_path), rates(co.rates_path, std::ios::binary);
      const CaptureResult cap = read_capture(rates, co.rates_path, {o.node_id, {}});
      std::istringstream rs(cap.rates_csv);
      compare_streams(truth, co.truth_path, rs, co.rates_path, {}, {},
                      [&](double t, std::span<const double> e, std::span<const double> tr,
                          bool usable) {
                        MatchedRow m;
                        m.t = t;
                        for (std::size_t i = 0; i < kAxes; ++i) {
                          m.estimate[i] = usable ? e[i] : std::nan("");
                          m.truth[i] = tr[i];
                        }
                        obs.rows.push_back(m);
                      });
      // clusters_fused and flags are per rate-state row; keep only rows inside the truth's span.
      if (obs.clusters_fused.size() != obs.rows.size()) {
        std::vector<int> kept;
        std::vector<std::uint32_t> kept_flags;
        std::size_t j = 0;
        std::istringstream again(cap.rates_csv);
        std::string line;
        std::getline(again, line);
        std::size_t i = 0;
        while (std::getline(again, line) && j < obs.rows.size()) {
          const double t = std::strtod(line.c_str(), nullptr);
          if (std::abs(t - obs.rows[j].t) < 1e-9) {
            kept.push_back(i < obs.clusters_fused.size() ? obs.clusters_fused[i] : 0);
            kept_flags.push_back(i < obs.flags.size() ? obs.flags[i] : 0u);
            ++j;
          }
          ++i;
        }
        obs.clusters_fused = kept;
        obs.flags = kept_flags;
      }
    }
    const std::vector<CheckResult> checks = check_expectation(expect, obs);
    bool all = true;
    std::string table = "| check | seen | result |\n| --- | --- | --- |\n";
    std::string text;
    for (const CheckResult& c : checks) {
      all = all && c.passed;
      table += fmt::format("| {} | {} | {} |\n", c.what, c.detail,
                           c.skipped ? "skipped" : (c.passed ? "pass" : "**FAIL**"));
      text += fmt::format("{} {}: {}\n", c.skipped ? "SKIP" : (c.passed ? "ok  " : "FAIL"), c.what,
                          c.detail);
    }
    extras.notes.push_back(fmt::format("## Scenario checks (`{}`, fault `{}`)\n\n{}\n{}",
                                       (sim / "expect.toml").string(), to_string(expect.fault.kind),
                                       table, all ? "**All checks held.**"
                                                  : "**Some checks failed.**"));
    for (const std::string& n : expect.notes) extras.notes.push_back("Note: " + n);
    co.extras = extras;
    std::FILE* null = std::fopen("/dev/null", "w");
    const int crc = run_compare(co, null ? null : stdout);
    if (null) std::fclose(null);
    write_text(out / "checks.txt", text);
    std::fputs(text.c_str(), stdout);
    if (replay_stats) std::printf("%s\n", format_replay_summary(*replay_stats, o.speed).c_str());
    std::printf("run: %s; report %s, plots %s\n", all ? "all checks held" : "CHECKS FAILED",
                (out / "report.md").c_str(), o.plots ? (out / "plots").c_str() : "(none)");
    if (crc == kExitCantCreate || crc == kExitIo) return crc;
    return all ? kExitOk : kExitAcceptance;
  } catch (const RunFailure& e) {
    spdlog::error("run: {}", e.what());
    return e.code;
  } catch (const OutputError& e) {
    spdlog::error("run: {}", e.what());
    return kExitCantCreate;
  } catch (const std::exception& e) {
    spdlog::error("run: {}", e.what());
    return kExitSoftware;
  }
}

}  // namespace gyroless::hil
