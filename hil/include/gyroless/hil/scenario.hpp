// Scenarios of `gyroless-hil simulate`: options -> trajectory, clusters and error model.
#pragma once

#include "gyroless/hil/fault.hpp"
#include "gyroless/sim/cluster_layout.hpp"
#include "gyroless/sim/error_model.hpp"
#include "gyroless/sim/trajectory.hpp"

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::hil {

enum class ScenarioKind { kRocket, kRocketMonteCarlo, kSpinTable, kStatic };
std::optional<ScenarioKind> parse_scenario(std::string_view name) noexcept;
const char* to_string(ScenarioKind k) noexcept;  // "rocket", "rocket-mc", "spin-table", "static"

/// Everything the simulate command can be told (SI inside; degrees only where named _deg).
struct SimulateOptions {
  ScenarioKind scenario{ScenarioKind::kRocket};
  int clusters{2};
  std::uint64_t seed{1};
  std::uint64_t trial{0};
  std::optional<double> duration_s;     // default: per scenario (default_duration)
  double rate_hz{2000.0};
  sim::ErrorSwitches errors{sim::ErrorSwitches::paper()};
  std::string out_dir;
  // Error magnitudes (sim::ErrorModel defaults unless set).
  std::optional<double> noise_mps2, scale_sigma, cross_axis_sigma, bias_sigma_mps2, range_mps2;
  std::optional<int> adc_bits;
  std::optional<double> adc_range_v;          // ADC full span, V (default 10 = +-5 V)
  std::optional<double> sensitivity_v_per_g;  // nominal sensitivity, V/g (default 0.2)
  std::string can_iface{"vcan0"};             // interface name written into samples.log
  // Scenario details.
  double tilt_deg{0.0};                    // spin table: spin axis from the vertical
  std::vector<double> offset_m{0, 0, 0};   // spin table: reference point from the axis
  std::vector<double> attitude_deg{0, 0, 0};  // static: roll, pitch, yaw
  FaultOptions fault;                          // --fault and its parameters
};

/// Thrown for option values that are well-formed but unusable (exit code 64).
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// rocket / rocket-mc: 0.25 s (the paper's window); spin-table: its profile (2.9 s); static: 0.1 s.
double default_duration(ScenarioKind k) noexcept;

struct Scenario {
  std::unique_ptr<sim::Trajectory> trajectory;
  std::vector<sim::SimCluster> clusters;
  sim::ErrorModel errors;
  double sensitivity_v_per_g{0.2};  // errors.adc's sensitivity as configured (V/g), exactly
  double duration_s{0.0};
  double rate_hz{0.0};
  std::uint64_t seed{0};
  std::uint64_t trial{0};
  std::string description;  // one line for logs and the config header
};

/// Builds the scenario; throws UsageError for unusable values.
Scenario build_scenario(const SimulateOptions& options);

}  // namespace gyroless::hil
