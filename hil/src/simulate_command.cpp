#include "gyroless/hil/simulate.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/hil/fault_bound.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/sim/simulator.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <string>

namespace gyroless::hil {
namespace {

constexpr const char* kErrorsHelp =
    "Comma list of error sources to switch on (union): paper (= noise,scale,cross-axis,"
    "quantization), none, all, noise, bias, scale, cross-axis, quantization, saturation, "
    "amplitude, frequency, phase, timing";

// Number validators with readable messages (CLI11's print the whole double range).
CLI::Validator number_check(bool allow_zero) {
  return CLI::Validator(
      [allow_zero](std::string& in) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(in, v) || !std::isfinite(v))
          return "'" + in + "' is not a number";
        if (v < 0.0 || (!allow_zero && v == 0.0))
          return "'" + in + "' must be " + (allow_zero ? ">= 0" : "> 0");
        return {};
      },
      allow_zero ? "NONNEGATIVE" : "POSITIVE");
}

}  // namespace

CLI::App* add_simulate_command(CLI::App& app, SimulateOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "Simulate accelerometer clusters on a rigid body and write samples.csv, samples.log "
      "(candump log of CAN FD sample frames), truth.csv, config.toml and expect.toml into --out");
  cmd->footer(R"(
Exit codes: 0 written; 64 usage (a bad option or value); 70 internal error; 74 an output
cannot be written. See docs/simulator.md.)");
  cmd->add_option_function<std::string>(
         "--scenario", [&o](const std::string& v) { o.scenario = *parse_scenario(v); },
         "rocket: nominal 6-DOF spinning rocket; rocket-mc: Monte Carlo launch dispersion, "
         "trial --trial; spin-table: rate table profile; static: body at rest")
      ->check(CLI::IsMember({"rocket", "rocket-mc", "spin-table", "static"}))
      ->type_name("KIND")
      ->default_str("rocket");
  cmd->add_option("--clusters", o.clusters,
                  "Number of clusters, laid out as in the paper's Figure 2 (ids 1..M)")
      ->check(CLI::Range(1, 65535))
      ->default_val(2);
  cmd->add_option("--seed", o.seed, "Run seed (every random draw derives from it)")
      ->default_val(1);
  cmd->add_option("--trial", o.trial,
                  "Monte Carlo trial: launch dispersion (rocket-mc) and sensor errors")
      ->default_val(0);
  cmd->add_option_function<double>(
         "--duration", [&o](const double& v) { o.duration_s = v; },
         "Simulated time in s (default: rocket 0.25, spin-table 2.9, static 0.1)")
      ->check(number_check(false));
  cmd->add_option("--rate", o.rate_hz,
                  "Sample rate in Hz; 2000 puts every sample at omega t = k pi for 1 kHz vibration")
      ->check(number_check(false))
      ->default_val(2000.0);
  cmd->add_option_function<std::string>(
         "--errors",
         [&o](const std::string& s) {
           std::string bad;
           const auto e = sim::parse_error_switches(s, &bad);
           if (!e) throw CLI::ValidationError("--errors", "unknown error source '" + bad + "'");
           o.errors = *e;
         },
         kErrorsHelp)
      ->default_str("paper");
  cmd->add_option("--out", o.out_dir, "Output directory (created if missing)")->required();
  cmd->add_option_function<double>("--noise-mps2", [&o](const double& v) { o.noise_mps2 = v; },
                                   "White noise sigma, m/s^2 (default 0.49033 = 50 mg)")
      ->check(number_check(true));
  cmd->add_option_function<double>("--scale-sigma", [&o](const double& v) { o.scale_sigma = v; },
                                   "Scale-factor sigma (default 0.03)")
      ->check(number_check(true));
  cmd->add_option_function<double>(
         "--cross-axis-sigma", [&o](const double& v) { o.cross_axis_sigma = v; },
         "Cross-axis sigma (default 0.01)")
      ->check(number_check(true));
  cmd->add_option_function<double>(
         "--bias-sigma-mps2", [&o](const double& v) { o.bias_sigma_mps2 = v; },
         "Bias sigma, m/s^2 (default 0.196133 = 20 mg)")
      ->check(number_check(true));
  cmd->add_option_function<int>("--adc-bits", [&o](const int& v) { o.adc_bits = v; },
                                "ADC resolution (default 12 bits over +-5 V at 200 mV/g); "
                                "samples.log needs 2..16")
      ->check(CLI::Range(1, 32));
  cmd->add_option_function<double>("--adc-range-v", [&o](const double& v) { o.adc_range_v = v; },
                                   "ADC full span, V (default 10 = +-5 V)")
      ->check(number_check(false));
  cmd->add_option_function<double>(
         "--sensitivity-v-per-g", [&o](const double& v) { o.sensitivity_v_per_g = v; },
         "Accelerometer sensitivity, V/g (default 0.2); with --adc-range-v it sets the ADC "
         "range: +-(range/2)/sensitivity g")
      ->check(number_check(false));
  cmd->add_option("--can-iface", o.can_iface,
                  "Interface name written into samples.log and config.toml [can]")
      ->default_val("vcan0");
  cmd->add_option_function<double>("--range-mps2", [&o](const double& v) { o.range_mps2 = v; },
                                   "Saturation range of every sensor, m/s^2, when saturation "
                                   "is on (default the ADC range, 245.17 = 25 g)")
      ->check(number_check(false));
  std::vector<std::string> fault_names(kFaultNames.begin(), kFaultNames.end());
  std::string fault_list;
  for (const auto& n : fault_names) fault_list += (fault_list.empty() ? "" : ", ") + n;
  cmd->add_option_function<std::string>(
         "--fault", [&o](const std::string& v) { o.fault.kind = *parse_fault(v); },
         "Fault scenario (docs/hil.md): " + fault_list +
             "; expect.toml states the outcome gyroless-hil run checks")
      ->check(CLI::IsMember(fault_names))
      ->type_name("KIND")
      ->default_str("none");
  cmd->add_option("--fault-cluster", o.fault.cluster, "Cluster id the fault hits")
      ->default_val(1);
  cmd->add_option("--fault-sensor", o.fault.sensor,
                  "stuck, bias, noisy, dead, scale, saturated: sensor 0..6 (F0 F1 F2 F3 V1 V2 V3)")
      ->check(CLI::Range(0, 6))
      ->default_val(1);
  cmd->add_option("--fault-axis", o.fault.axis, "bias: the axis, 0 x, 1 y, 2 z")
      ->check(CLI::Range(0, 2))
      ->default_val(1);
  cmd->add_option("--fault-size", o.fault.size,
                  "bias: g (default 2); noisy: noise factor (default 20); scale: factor "
                  "(default 1.3)")
      ->check(number_check(false));
  cmd->add_option("--fault-start", o.fault.start_s, "Fault start, s of flight time")
      ->check(number_check(true))
      ->default_val(0.1);
  cmd->add_option("--fault-end", o.fault.end_s,
                  "Fault end, s (all but stuck, which lasts to the end of the flight)")
      ->check(number_check(true))
      ->default_val(0.15);
  cmd->add_option("--fault-count", o.fault.count,
                  "corrupt / repeat / reorder: frames (pairs) affected, 5 samples apart")
      ->check(CLI::Range(1, 100000))
      ->default_val(10);
  cmd->add_option("--tilt-deg", o.tilt_deg, "spin-table: spin axis tilt from the vertical, deg")
      ->default_val(0.0);
  cmd->add_option("--offset-m", o.offset_m,
                  "spin-table: body reference point from the spin axis, table frame, m (x,y,z)")
      ->expected(3)
      ->delimiter(',');
  cmd->add_option("--attitude-deg", o.attitude_deg,
                  "static: roll,pitch,yaw of the body, deg (z-y-x)")
      ->expected(3)
      ->delimiter(',');
  return cmd;
}

int run_simulate(const SimulateOptions& o) {
  Scenario sc;
  try {
    sc = build_scenario(o);
  } catch (const UsageError& e) {
    spdlog::error("simulate: {}", e.what());
    return kExitUsage;
  }
  if (sc.errors.adc.bits < 2 || sc.errors.adc.bits > 16) {
    spdlog::error("simulate: --adc-bits {}: samples.log carries 16-bit counts, so the ADC must "
                  "have 2..16 bits", sc.errors.adc.bits);
    return kExitUsage;
  }
  {
    can::LogRecord probe;
    if (!probe.set_interface(o.can_iface)) {
      spdlog::error("simulate: --can-iface \"{}\" is not an interface name (1..15 characters, "
                    "no spaces or parentheses)", o.can_iface);
      return kExitUsage;
    }
  }
  const FaultOptions& fault = o.fault;
  std::size_t fault_index = sc.clusters.size();  // index of the faulty cluster
  if (fault.kind != FaultKind::kNone) {
    for (std::size_t c = 0; c < sc.clusters.size(); ++c)
      if (sc.clusters[c].id == fault.cluster) fault_index = c;
    if (fault_index == sc.clusters.size()) {
      spdlog::error("simulate: --fault-cluster {}: no such cluster (ids 1..{})", fault.cluster,
                    sc.clusters.size());
      return kExitUsage;
    }
    if (!(fault.start_s < fault.end_s) || fault.start_s >= sc.duration_s) {
      spdlog::error("simulate: the fault window [{}, {}) s must have start < end and start "
                    "within the flight ({} s)", fault.start_s, fault.end_s, sc.duration_s);
      return kExitUsage;
    }
    if ((fault.kind == FaultKind::kSilent || fault.kind == FaultKind::kSaturated) &&
        sc.clusters.size() < 2) {
      spdlog::error("simulate: --fault {} needs at least 2 clusters (the others carry on)",
                    to_string(fault.kind));
      return kExitUsage;
    }
  }
  CanToml can_toml;
  can_toml.interface = o.can_iface;
  can_toml.adc_bits = sc.errors.adc.bits;
  can_toml.adc_range_v = sc.errors.adc.full_scale_v;
  can_toml.sensitivity_v_per_g = sc.sensitivity_v_per_g;
  const auto start = std::chrono::steady_clock::now();
  const std::size_t n = sim::sample_count(sc.rate_hz, sc.duration_s);
  spdlog::info("simulate: {} | {} clusters, {} samples at {} Hz ({} s), errors {}, seed {}, "
               "trial {}",
               sc.description, sc.clusters.size(), n, sc.rate_hz, sc.duration_s,
               sc.errors.enabled.describe(), sc.seed, sc.trial);
  try {
    const std::filesystem::path dir(o.out_dir);
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec || !std::filesystem::is_directory(dir))
      throw OutputError(OutputError::Kind::kCreate, "cannot create output directory " + dir.string() +
                        (ec ? ": " + ec.message() : std::string()));

    sim::Simulator simulator(*sc.trajectory, sc.clusters, sc.errors, sc.seed, sc.trial);
    AtomicFile samples(dir / "samples.csv");
    AtomicFile truth(dir / "truth.csv");
    AtomicFile log(dir / "samples.log");
    SampleLogEncoder encoder(can_toml);
    std::string log_buf;
    std::string buf;
    buf.reserve(1 << 16);
    buf.append(kSamplesHeader);
    buf += '\n';
    samples.write(buf);
    buf.clear();
    buf.append(kTruthHeader);
    buf += '\n';
    truth.write(buf);

    std::vector<Channels> measured(sc.clusters.size());
    std::vector<can::LogRecord> records;
    LogFaultInjector injector(fault);
    SensorFaultInjector sensor_fault(fault, sc.errors.noise_mps2, sc.seed);
    const double fault_to = fault.kind == FaultKind::kStuck ? sc.duration_s + 1.0 : fault.end_s;
    FaultBound bound(sc.clusters, fault_index, fault, sim::assumed_uncertainty(sc.errors),
                     fault.start_s + kIsolationAllowanceS, fault_to);
    std::uint64_t silent_instants = 0;
    std::string truth_buf;
    std::size_t next_report = 1;
    for (std::size_t k = 0; k < n; ++k) {
      const double t = sim::sample_time(k, sc.rate_hz);
      const sim::BodyState b = simulator.step(t, measured);
      buf.clear();
      log_buf.clear();
      records.clear();
      const bool in_window = t >= fault.start_s && t < fault.end_s;
      if (is_sensor_fault(fault.kind)) {
        sensor_fault.apply(t, measured[fault_index]);
        bound.add(b);
      }
      if (fault.kind == FaultKind::kSaturated && in_window)  // far beyond the ADC's range
        measured[fault_index][3 * fault.sensor] = 4.0 * sc.errors.adc.range_mps2();
      for (std::size_t c = 0; c < measured.size(); ++c) {
        if (fault.kind == FaultKind::kSilent && in_window && c == fault_index) {
          ++silent_instants;
          continue;
        }
        append_sample_row(buf, t, sc.clusters[c].id, measured[c]);
        // The nominal drive phase at the stamp: what the CSV replay computes from config.toml.
        records.push_back(encoder.record(k, t, sc.clusters[c].id,
                                         sc.clusters[c].geometry.phase_at(t), measured[c]));
      }
      injector.apply(t, records);
      for (const can::LogRecord& r : records) append_record(log_buf, r);
      samples.write(buf);
      log.write(log_buf);
      truth_buf.clear();
      append_truth_row(truth_buf, t, b.w_b, b.alpha_b);
      truth.write(truth_buf);
      while (next_report <= 10 && (k + 1) * 10 >= next_report * n) {
        spdlog::info("simulate: {:3d} % ({} / {} samples)", next_report * 10, k + 1, n);
        ++next_report;
      }
    }

    std::vector<std::string> comment = {
        "Written by gyroless-hil simulate (docs/simulator.md).",
        "scenario: " + sc.description,
        fmt::format("seed {}, trial {}, rate {} Hz, duration {} s, {} samples", sc.seed,
                    sc.trial, sc.rate_hz, sc.duration_s, n),
        "errors: " + sc.errors.enabled.describe() +
            "; [sensor] states what an estimator should assume for them."};
    AtomicFile config(dir / "config.toml");
    config.write(
        config_toml(sc.clusters, sim::assumed_uncertainty(sc.errors), comment, &can_toml));

    const Expectation expect = make_expectation(
        to_string(o.scenario), fault, static_cast<int>(sc.clusters.size()), sc.duration_s,
        sc.rate_hz, injector.corrupted(), injector.repeated(), injector.reordered(),
        encoder.saturated_frames(), silent_instants, 0.05,
        is_sensor_fault(fault.kind) ? bound.rms() : std::nullopt);
    AtomicFile expect_file(dir / "expect.toml");
    expect_file.write(expectation_toml(expect));
    expect_file.commit();
    if (fault.kind != FaultKind::kNone)
      spdlog::info("simulate: fault {} on cluster {}: {} corrupted, {} repeated, {} reordered, "
                   "{} burst frames, {} saturated frames",
                   to_string(fault.kind), fault.cluster, injector.corrupted(),
                   injector.repeated(), injector.reordered(), injector.burst_frames(),
                   encoder.saturated_frames());
    samples.commit();
    log.commit();
    truth.commit();
    config.commit();
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    spdlog::info("simulate: wrote {} rows to {} in {:.2f} s", n * sc.clusters.size(),
                 dir.string(), secs);
    if (encoder.saturated_frames() > 0) {
      spdlog::warn("simulate: samples.log: {} of {} frames have a saturated sensor ({} counts "
                   "clipped at the {}-bit ADC's +-{:.4g} m/s^2); the daemon leaves those sensors "
                   "out of their samples ([fdir] on) or rejects the frames ([fdir] off)",
                   encoder.saturated_frames(), encoder.frames(), encoder.clipped_counts(),
                   sc.errors.adc.bits, sc.errors.adc.range_mps2());
    }
  } catch (const OutputError& e) {
    spdlog::error("simulate: {}", e.what());
    return kExitIo;
  } catch (const std::filesystem::filesystem_error& e) {
    spdlog::error("simulate: {}", e.what());
    return kExitIo;
  } catch (const std::exception& e) {
    spdlog::error("simulate: internal error: {}", e.what());
    return kExitSoftware;
  }
  return kExitOk;
}

}  // namespace gyroless::hil
