// `gyroless-hil study`: the paper's Monte Carlo figures, offline through `gyrolessd --replay`
// (docs/hil.md, "gyroless-hil study"):
//  - mean absolute error against time for several cluster counts over N dispersed rocket
//    trajectories (the paper's Figures 9-14);
//  - the same for 2 clusters with each error source of the sensor model alone (Figures 15-20).
#pragma once

#include "gyroless/hil/compare.hpp"

#include <array>
#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace gyroless::hil {

struct StudyOptions {
  std::string out_dir;
  std::vector<int> clusters{2, 10, 100, 500};
  int trials{20};
  int breakdown_clusters{2};
  std::vector<std::string> sources{"scale", "cross-axis", "bias", "noise", "quantization",
                                   "vibration"};
  bool monte_carlo{true};
  bool breakdown{true};
  std::uint64_t seed{1};
  double duration_s{0.25};
  double rate_hz{2000.0};
  std::string gyrolessd;  // empty: the build tree's, else PATH
  bool progress{false};
  bool plots{true};
  bool keep{false};  // keep each trial's files
  /// [filter] modes each configuration runs with ("off", "forward", "smoother"): one case per
  /// configuration and mode, side by side in the tables and the plots.
  std::vector<std::string> filters{"off"};
};

/// One configuration (a cluster count with the paper's errors, or one error source alone),
/// averaged over the trials.
struct StudyCase {
  std::string label;      // "10 clusters", "scale factor"
  std::string key;        // "m10", "scale"
  int clusters{0};
  std::string errors;     // --errors list
  std::string filter{"off"};  // [filter] mode of its replays
  int trials{0};
  std::array<double, kAxes> mae{};           // mean |error| over every usable estimate
  std::array<double, kAxes> rms{};
  std::array<double, kAxes> mean_abs_truth{};  // mean |truth| over the same estimates
  std::uint64_t estimates{0};
  std::vector<double> t;                        // per sample instant
  std::vector<std::array<double, kAxes>> mae_t; // mean |error| over the trials at t
};

/// The error sources of `--sources`: name -> --errors list ("vibration" = amplitude,
/// frequency, phase; "adc" = quantization). Empty for an unknown name.
std::string source_errors(const std::string& name);
std::string source_label(const std::string& name);

CLI::App* add_study_command(CLI::App& app, StudyOptions& options);
int run_study(const StudyOptions& options);

}  // namespace gyroless::hil
