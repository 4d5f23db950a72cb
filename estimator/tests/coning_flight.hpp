// The coning-rocket flight of the filter's tests (filter_test.cpp, filter_events_test.cpp):
// an analytic motion (truth exact), per-sample ML of one or more clusters on 50 mg white
// noise, the forward filter and the smoother over it, and the error statistics the issue's
// acceptance is stated in.
#pragma once

#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <memory>
#include <cstdlib>
#include <numbers>
#include <random>
#include <span>
#include <utility>
#include <vector>

namespace gyroless::test {

inline constexpr double kRate = 2000.0;      // samples per second, at sin(omega t) = 0 of the 1 kHz drive
inline constexpr double kNoise = 0.49033;    // 50 mg

/// smoothstep S(u) = 3u^2 - 2u^3 on [0, 1] and its derivative in u.
inline double smooth(double u) { return u <= 0.0 ? 0.0 : (u >= 1.0 ? 1.0 : u * u * (3.0 - 2.0 * u)); }
inline double smooth_rate(double u) { return u <= 0.0 || u >= 1.0 ? 0.0 : 6.0 * u * (1.0 - u); }

/// The shape of a change from 0 to 1 over u in [0, 1]: the smoothstep (constant snap between
/// its ends), a constant rate of change, a raised cosine (1 - cos(pi u)) / 2, whose crackle
/// pi^4 / 2 is sustained through the change, or the minimum-jerk quintic 10u^3 - 15u^4 + 6u^5
/// (no jerk step at its ends; its crackle 720u - 360 reaches 360).
enum class Shape { kSmoothstep, kLinear, kRaisedCosine, kQuintic };
inline double shaped(Shape s, double u) {
  if (u <= 0.0) return 0.0;
  if (u >= 1.0) return 1.0;
  switch (s) {
    case Shape::kLinear: return u;
    case Shape::kRaisedCosine: return 0.5 * (1.0 - std::cos(std::numbers::pi * u));
    case Shape::kQuintic: return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    case Shape::kSmoothstep: break;
  }
  return smooth(u);
}
inline double shaped_rate(Shape s, double u) {
  if (u <= 0.0 || u >= 1.0) return 0.0;
  switch (s) {
    case Shape::kLinear: return 1.0;
    case Shape::kRaisedCosine: return 0.5 * std::numbers::pi * std::sin(std::numbers::pi * u);
    case Shape::kQuintic: return 30.0 * u * u * (1.0 - u) * (1.0 - u);
    case Shape::kSmoothstep: break;
  }
  return smooth_rate(u);
}

/// A coning rocket: p decays from p0, two damped coning modes in q + i r (by default 5 Hz,
/// 3 rad/s and -8 Hz, 2 rad/s: the flight), optionally a spin-up (30 -> 94 rad/s in
/// 10 ms by default) and a kick (6 rad/s on q over 15 ms by default). w and alpha are exact
/// (alpha = dw/dt analytically).
struct Flight {
  struct Mode {
    double amplitude_radps, frequency_hz, damping_per_s, phase_rad;
  };
  double p0{94.0}, tau{4.0};
  std::array<Mode, 2> modes{{{3.0, 5.0, 2.0, 0.3}, {2.0, -8.0, 3.0, 1.1}}};
  bool events{false};
  Shape spin_up_shape{Shape::kSmoothstep};
  Shape kick_shape{Shape::kSmoothstep};
  double spin_up_t{0.2}, spin_up_s{0.010};
  double spin_from{30.0}, spin_to{94.0};  // p before and after the spin-up (rad/s)
  double kick_t{0.35}, kick_s{0.015};
  int kick_axis{1};                        // 1: q (pitch), 2: r (yaw); nothing else
  double kick_radps{6.0};

  void at(double t, Vec3& w, Vec3& alpha) const {
    double p = p0 * std::exp(-t / tau), pd = -p / tau;
    if (events) {  // spin_from until the spin-up, spin_to after it
      const double u = (t - spin_up_t) / spin_up_s, dp = spin_to - spin_from;
      p = spin_from + dp * shaped(spin_up_shape, u);
      pd = dp * shaped_rate(spin_up_shape, u) / spin_up_s;
    }
    const std::complex<double> i(0.0, 1.0);
    std::complex<double> z = 0.0, zd = 0.0;
    for (const Mode& m : modes) {
      const std::complex<double> s(-m.damping_per_s, 2.0 * std::numbers::pi * m.frequency_hz);
      const std::complex<double> zm = m.amplitude_radps * std::exp(s * t + i * m.phase_rad);
      z += zm;
      zd += s * zm;
    }
    w = Vec3(p, z.real(), z.imag());
    alpha = Vec3(pd, zd.real(), zd.imag());
    if (events) {
      if (kick_axis != 1 && kick_axis != 2) std::abort();  // a test's mistake, not a flight
      const double u = (t - kick_t) / kick_s;
      w[kick_axis] += kick_radps * shaped(kick_shape, u);
      alpha[kick_axis] += kick_radps * shaped_rate(kick_shape, u) / kick_s;
    }
  }
  double roll(double t) const { return p0 * tau * (1.0 - std::exp(-t / tau)); }  // no events
  /// The ends of each event's window for its statistics: 5 ms after the event (its start is
  /// spin_up_t, kick_t).
  double spin_up_window_end() const { return spin_up_t + spin_up_s + 0.005; }
  double kick_window_end() const { return kick_t + kick_s + 0.005; }
};

struct Flown {
  std::vector<double> t;
  std::vector<Vec6> truth;
  std::vector<Estimate> per_sample;  // ML of each sample (fused over the clusters)
};

/// The sensors of a flight: by default calibrated (50 mg white noise alone) and estimated by
/// ML. With static errors, every cluster's sensors get their own, drawn once per flight from
/// `errors` (with a generator of their own: the noise is the same as without them).
struct Sensors {
  SensorUncertainty errors{kNoise, 0.0, 0.0, 0.0, 0.0};
  bool gls{false};  // the error-aware estimator, which assumes `errors`
  /// GLS: its static part exact on one sample in this many per phase (1: every sample).
  int static_refresh_samples{EstimatorOptions{}.static_refresh_samples};
};

/// Per-sample ML of `clusters` independent clusters (same motion, their own f0 and noise),
/// information-fused, samples k = 0 .. n-1 at kRate. Each cluster has its own streaming
/// estimator (make_estimator), as in the daemon, with the static part the filter needs.
inline Flown fly(const Flight& flight, int clusters, std::size_t n, std::uint64_t seed,
                 const Sensors& sensors = Sensors{}) {
  const ClusterGeometry g;
  EstimatorOptions o;
  o.sensor = sensors.errors;
  o.sensor.noise_mps2 = kNoise;
  o.static_covariance = true;
  o.static_refresh_samples = sensors.static_refresh_samples;
  std::vector<std::unique_ptr<ClusterEstimator>> estimators;
  for (int c = 0; c < clusters; ++c) estimators.push_back(make_estimator(sensors.gls ? Method::kGLS : Method::kML, g, o));
  std::mt19937_64 rng(seed);
  std::mt19937_64 static_rng(seed ^ 0x5eed5eedULL);
  std::vector<StaticErrors> statics;
  const bool with_static = sensors.errors.scale_sigma > 0.0 || sensors.errors.cross_axis_sigma > 0.0 ||
                           sensors.errors.bias_sigma_mps2 > 0.0;
  for (int c = 0; c < clusters && with_static; ++c) statics.push_back(StaticErrors::draw(static_rng, o.sensor));
  Fuser fuser(static_cast<std::size_t>(clusters), FusionOptions{});
  std::vector<Estimate> per(static_cast<std::size_t>(clusters));
  bool rejected[4] = {};
  Flown run;
  Vec3 hint = Vec3::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) / kRate;
    Vec3 w, alpha;
    flight.at(t, w, alpha);
    for (int c = 0; c < clusters; ++c) {
      ClusterSample s = test::exact_sample(g, t, Vec3(5.0 * c, -9.81, 30.0), w, alpha);
      if (with_static) s.y = statics[static_cast<std::size_t>(c)].apply(s.y);
      test::add_white_noise(s.y, rng, kNoise);
      per[static_cast<std::size_t>(c)] = estimators[static_cast<std::size_t>(c)]->update(s, k > 0 ? &hint : nullptr);
    }
    const Estimate e = clusters == 1 ? per[0]
                                     : fuser.fuse(per, std::span<bool>(rejected, static_cast<std::size_t>(clusters)), clusters);
    if (e.usable()) hint = e.w;
    Vec6 x;
    x << w, alpha;
    run.t.push_back(t);
    run.truth.push_back(x);
    run.per_sample.push_back(e);
  }
  return run;
}

inline FilterOptions defaults(FilterMode mode) {
  FilterOptions f;
  f.mode = mode;
  return f;
}

inline std::vector<FilteredEstimate> forward(const std::vector<Estimate>& in, const FilterOptions& f) {
  RateFilter filter(f);
  std::vector<FilteredEstimate> out;
  for (const Estimate& e : in) out.push_back(filter.update(e));
  return out;
}

inline std::vector<FilteredEstimate> smoothed(const std::vector<Estimate>& in, const FilterOptions& f) {
  RtsSmoother s(f);
  for (const Estimate& e : in) s.add(e);
  return s.smooth();
}

inline std::vector<Estimate> estimates_of(const std::vector<FilteredEstimate>& v) {
  std::vector<Estimate> out;
  for (const FilteredEstimate& f : v) out.push_back(f.estimate);
  return out;
}

/// fn(k, e) for every sample k with t in [from, to): e = (w, alpha) of est[k] minus the truth.
/// Returns how many samples that was.
template <typename Fn>
int for_each_error(const Flown& run, const std::vector<Estimate>& est, double from, double to, Fn&& fn) {
  int n = 0;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    if (run.t[k] < from || run.t[k] >= to) continue;
    Vec6 x;
    x << est[k].w, est[k].alpha;
    fn(k, Vec6(x - run.truth[k]));
    ++n;
  }
  return n;
}

/// RMS error per component over samples with t in [from, to).
inline Vec6 rms(const Flown& run, const std::vector<Estimate>& est, double from, double to) {
  Vec6 sq = Vec6::Zero();
  const int n = for_each_error(run, est, from, to, [&](std::size_t, const Vec6& e) { sq += e.cwiseAbs2(); });
  return (sq / n).cwiseSqrt();
}

/// Per component, over flights: the mean and the worst of a filter's RMS over a window as a
/// ratio to per-sample ML's there.
struct Ratios {
  Vec6 mean{Vec6::Zero()};
  Vec6 worst{Vec6::Zero()};
};
struct WindowRatios {
  Ratios forward, smoothed;  // smoothed stays zero unless asked for
};

/// `flight` flown `seeds` times (seeds first, first + 1, ...) with `clusters` clusters: forward's
/// (and with `smoother` the smoother's) ratios over each window [from, to).
inline std::vector<WindowRatios> window_ratios(const Flight& flight, int clusters, int seeds, std::uint64_t first,
                                               const std::vector<std::pair<double, double>>& windows,
                                               bool smoother) {
  std::vector<WindowRatios> out(windows.size());
  for (int seed = 0; seed < seeds; ++seed) {
    const Flown run = fly(flight, clusters, 1000, first + static_cast<std::uint64_t>(seed));
    const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
    std::vector<Estimate> smo;
    if (smoother) smo = estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)));
    for (std::size_t w = 0; w < windows.size(); ++w) {
      const auto [from, to] = windows[w];
      const Vec6 base = rms(run, run.per_sample, from, to);
      const auto add = [&](Ratios& r, const std::vector<Estimate>& est) {
        const Vec6 ratio = rms(run, est, from, to).cwiseQuotient(base);
        r.mean += ratio / seeds;
        r.worst = r.worst.cwiseMax(ratio);
      };
      add(out[w].forward, fwd);
      if (smoother) add(out[w].smoothed, smo);
    }
  }
  return out;
}

/// Normalised errors e / sigma over [from, to): their RMS per component and the share within 1.
inline void expect_honest(const Flown& run, const std::vector<Estimate>& est, double from, double to,
                          const char* what) {
  Vec6 z2 = Vec6::Zero();
  Vec6 within = Vec6::Zero();
  const int n = for_each_error(run, est, from, to, [&](std::size_t k, const Vec6& e) {
    const Vec6 z = e.cwiseQuotient(est[k].cov.diagonal().cwiseSqrt());
    z2 += z.cwiseAbs2();
    within += (z.cwiseAbs().array() < 1.0).cast<double>().matrix();
  });
  for (int c = 0; c < 6; ++c) {
    const double spread = std::sqrt(z2[c] / n);
    EXPECT_GT(spread, 0.5) << what << " component " << c;
    EXPECT_LT(spread, 1.25) << what << " component " << c;
    EXPECT_GE(within[c] / n, 0.60) << what << " component " << c;
  }
}

}  // namespace gyroless::test
