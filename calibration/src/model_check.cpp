#include "model_check.hpp"

#include "gyroless/core/chi2.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <map>

namespace gyroless::calibration {
namespace {

const char* const kSensorNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
const char kAxis[3] = {'x', 'y', 'z'};

struct Failure {
  double log_p;  // log10 of the tail probability (sorting; -inf below 1e-300)
  std::string text;
};

std::string p_text(double p) { return p < 1e-300 ? std::string("< 1e-300") : fmt::format("{:.1e}", p); }

}  // namespace

ModelCheck check_model(const TestPlan& plan, const std::vector<BlockResidual>& blocks,
                       std::size_t parameters, double level) {
  ModelCheck out;
  // Per (sensor, axis): sums over the segments, and where the largest share came from.
  struct Channel {
    double chi2{0.0};
    int dof{0};
    double worst{-1.0};
    std::size_t worst_segment{0};
  };
  std::array<std::array<Channel, 3>, kSensors> channel{};
  struct Block {
    double chi2{0.0};
    int dof{0};
    std::size_t segment{0};
    int sensor{0};
  };
  std::vector<Block> per_block;
  per_block.reserve(blocks.size());
  double noise_sum = 0.0;
  int noise_n = 0;
  for (const BlockResidual& b : blocks) {
    if (b.rank <= 0) continue;
    Block pb;
    pb.segment = b.segment;
    pb.sensor = b.sensor;
    const double free_samples = static_cast<double>(b.samples) - b.rank;
    for (int a = 0; a < 3; ++a) {
      // The channel's noise variance (plan units), from the residual outside the basis.
      const double var = free_samples > 0.0 ? std::max(b.perp[a], 0.0) / free_samples : 1.0;
      if (!(var > 0.0)) continue;
      noise_sum += var;
      ++noise_n;
      double t = 0.0;
      for (int k = 0; k < b.rank; ++k) t += b.r[static_cast<std::size_t>(a * kMaxBasis + k)] *
                                            b.r[static_cast<std::size_t>(a * kMaxBasis + k)];
      t /= var;
      Channel& c = channel[static_cast<std::size_t>(b.sensor)][static_cast<std::size_t>(a)];
      c.chi2 += t;
      c.dof += b.rank;
      if (t - b.rank > c.worst) {
        c.worst = t - b.rank;
        c.worst_segment = b.segment;
      }
      pb.chi2 += t;
      pb.dof += b.rank;
    }
    out.harmonic_chi2 += pb.chi2;
    out.harmonic_dof += pb.dof;
    per_block.push_back(pb);
  }
  out.harmonic_dof -= static_cast<double>(parameters);
  out.noise_ratio = noise_n > 0 ? std::sqrt(noise_sum / noise_n) : 1.0;
  if (out.harmonic_dof >= 1.0)
    out.p_value = chi2_sf(static_cast<int>(out.harmonic_dof), out.harmonic_chi2);

  int tests = 0;
  for (const auto& sensor : channel)
    for (const Channel& c : sensor) tests += c.dof > 0 ? 1 : 0;
  tests += static_cast<int>(per_block.size());
  out.tests = tests;
  if (tests == 0) return out;
  const double alpha = level / tests;
  std::vector<Failure> failures;
  for (int i = 0; i < kSensors; ++i)
    for (int a = 0; a < 3; ++a) {
      const Channel& c = channel[static_cast<std::size_t>(i)][static_cast<std::size_t>(a)];
      if (c.dof == 0) continue;
      const double p = chi2_sf(c.dof, c.chi2);
      if (p >= alpha) continue;
      failures.push_back({p > 0.0 ? std::log10(p) : -400.0,
                          fmt::format("{} {}: chi2 {:.1f} on {} dof (p {}), most in {}",
                                      kSensorNames[i], kAxis[a], c.chi2, c.dof, p_text(p),
                                      plan.describe_segment(c.worst_segment))});
    }
  for (const Block& b : per_block) {
    const double p = chi2_sf(b.dof, b.chi2);
    if (p >= alpha) continue;
    failures.push_back({p > 0.0 ? std::log10(p) : -400.0,
                        fmt::format("{} in {}: chi2 {:.1f} on {} dof (p {})",
                                    kSensorNames[b.sensor], plan.describe_segment(b.segment),
                                    b.chi2, b.dof, p_text(p))});
  }
  std::stable_sort(failures.begin(), failures.end(),
                   [](const Failure& x, const Failure& y) { return x.log_p < y.log_p; });
  for (Failure& f : failures) out.failures.push_back(std::move(f.text));
  return out;
}

}  // namespace gyroless::calibration
