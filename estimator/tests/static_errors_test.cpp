// The static part of an estimate's covariance (Estimate::cov_static) and what the filter makes
// of it (docs/estimators.md, "Static and white errors"). The sensors' scale factor, cross-axis
// and bias errors are the same from one sample to the next: a filter that took them for white
// noise would average them away on paper and report a sigma they do not have.
#include "coning_flight.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <memory>
#include <array>
#include <cmath>
#include <cstdio>
#include <vector>

namespace gyroless {
namespace {

using test::exact_sample;

const Vec3& kF0 = test::kRocketF0;
const Vec3& kW = test::kRocketW;
const Vec3& kAlpha = test::kRocketAlpha;

/// The estimate of sample i of the rocket state from sensors with fresh static errors drawn
/// from o.sensor and no noise (GLS or ML).
Estimate with_fresh_static_errors(const ClusterGeometry& g, const EstimatorOptions& o,
                                  std::mt19937_64& rng, int i, bool gls) {
  ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
  s.y = test::StaticErrors::draw(rng, o.sensor).apply(s.y);
  return estimate_ml(g, s, o, gls, gls ? nullptr : &kW);
}

/// RMS of e / sigma per component over `n` draws, sigma from `cov_of(estimate)`.
template <typename Draw, typename CovOf>
Vec6 normalised_spread(int n, Draw&& draw, CovOf&& cov_of) {
  Vec6 z2 = Vec6::Zero();
  for (int i = 0; i < n; ++i) {
    const Estimate e = draw(i);
    EXPECT_TRUE(e.usable()) << describe_flags(e.flags);
    Vec6 err;
    err << e.w - kW, e.alpha - kAlpha;
    z2 += err.cwiseAbs2().cwiseQuotient(Mat6(cov_of(e)).diagonal());
  }
  return (z2 / n).cwiseSqrt();
}

TEST(StaticErrors, GlsSplitsItsCovarianceIntoStaticAndUncorrelatedParts) {
  // GLS weighs the paper's errors (3 % scale, 1 % cross-axis, 50 mg noise). Its covariance is
  // the sum of two parts; each must describe the errors of its own source alone: white noise
  // alone (perfect sensors) for cov - cov_static, fresh static errors alone (no noise) for
  // cov_static. At 94 rad/s the static part dominates (the spin axis most).
  ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.bias_sigma_mps2 = 0.05;
  o.static_covariance = true;
  std::mt19937_64 rng(2027);
  const int n = 2000;
  const Vec6 white = normalised_spread(
      n,
      [&](int i) {
        ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
        test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
        return estimate_ml(g, s, o, true, nullptr);
      },
      [](const Estimate& e) { return e.cov - e.cov_static; });
  const Vec6 fixed = normalised_spread(
      n, [&](int i) { return with_fresh_static_errors(g, o, rng, i, true); },
      [](const Estimate& e) { return e.cov_static; });
  std::printf("e/sigma RMS, white part %.3f %.3f %.3f | %.3f %.3f %.3f, static part %.3f %.3f %.3f | "
              "%.3f %.3f %.3f\n",
              white[0], white[1], white[2], white[3], white[4], white[5], fixed[0], fixed[1], fixed[2],
              fixed[3], fixed[4], fixed[5]);
  for (int c = 0; c < 6; ++c) {
    // Gaussian noise, linear to first order: the standard error of the spread is
    // 1/sqrt(2n) = 1.6 %; 5 of them.
    EXPECT_NEAR(white[c], 1.0, 0.08) << "white, component " << c;
    // The static errors enter through the signal and the weights are evaluated at the
    // erroneous measurements, both second-order effects: 5 standard errors and 2 % for them.
    EXPECT_NEAR(fixed[c], 1.0, 0.10) << "static, component " << c;
  }
  const Estimate e = estimate_ml(g, exact_sample(g, 0.0, kF0, kW, kAlpha), o, true, nullptr);
  EXPECT_GT(e.cov_static(0, 0), 10.0 * (e.cov - e.cov_static)(0, 0)) << "spin axis";
}

TEST(StaticErrors, MlCountsTheBiasShareOfItsVarianceAsStatic) {
  // ML's weights are isotropic: its static part is the bias's share of the white variance,
  // and biases alone (no noise) must make errors of that size.
  ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  o.sensor.bias_sigma_mps2 = 0.3;
  o.static_covariance = true;
  std::mt19937_64 rng(31);
  const int n = 2000;
  const Vec6 spread = normalised_spread(
      n, [&](int i) { return with_fresh_static_errors(g, o, rng, i, false); },
      [](const Estimate& e) { return e.cov_static; });
  for (int c = 0; c < 6; ++c) EXPECT_NEAR(spread[c], 1.0, 0.08) << "component " << c;  // 5 x 1.6 %
  const Estimate e = estimate_ml(g, exact_sample(g, 0.0, kF0, kW, kAlpha), o, false, &kW);
  const double share = 0.09 / o.sensor.white_variance();
  EXPECT_NEAR(e.cov_static(0, 0) / e.cov(0, 0), share, 1e-12);
  o.sensor.bias_sigma_mps2 = 0.0;
  EXPECT_TRUE(estimate_ml(g, exact_sample(g, 0.0, kF0, kW, kAlpha), o, false, &kW).cov_static.isZero(0.0));
}

TEST(StaticErrors, ItIsComputedOnlyWhenAsked) {
  // Without the filter nothing reads it: it must cost nothing, so it is not computed.
  ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.bias_sigma_mps2 = 0.3;
  const ClusterSample s = exact_sample(g, 0.0, kF0, kW, kAlpha);
  for (const Method m : {Method::kML, Method::kGLS}) {
    EXPECT_TRUE(make_estimator(m, g, o)->update(s, &kW).cov_static.isZero(0.0)) << to_string(m);
    o.static_covariance = true;
    EXPECT_FALSE(make_estimator(m, g, o)->update(s, &kW).cov_static.isZero(0.0)) << to_string(m);
    o.static_covariance = false;
  }
  // The other methods report none, asked or not.
  o.static_covariance = true;
  for (const Method m : {Method::kFixedOnly, Method::kClosedForm}) {
    EXPECT_TRUE(make_estimator(m, g, o)->update(s, &kW).cov_static.isZero(0.0)) << to_string(m);
  }
}

/// A GLS stream that carries its static part between exact samples, against one that computes
/// it exactly on every sample, over the same n samples (sample(k, rng) gives sample k and the
/// rate to hint with), on uncalibrated sensors: how many were exact, and the largest relative
/// error of a carried static variance, at the 95th percentile and at worst.
struct CarryComparison {
  int exact{0};
  double p95{0.0}, largest{0.0};
};
template <typename SampleAt>
CarryComparison compare_carry(int n, std::uint64_t seed, SampleAt&& sample) {
  ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.03;
  o.sensor.cross_axis_sigma = 0.01;
  o.static_covariance = true;
  EstimatorOptions exact_o = o;
  exact_o.static_refresh_samples = 1;
  auto carried = make_estimator(Method::kGLS, g, o);
  auto exact = make_estimator(Method::kGLS, g, exact_o);
  std::mt19937_64 rng(seed);
  const test::StaticErrors errors = test::StaticErrors::draw(rng, o.sensor);
  CarryComparison out;
  std::vector<double> rel;
  for (int k = 0; k < n; ++k) {
    Vec3 w;
    ClusterSample s = sample(g, k, w);
    s.y = errors.apply(s.y);
    test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
    const Estimate a = carried->update(s, &w);
    const Estimate b = exact->update(s, &w);
    EXPECT_TRUE(a.usable() && b.usable()) << "sample " << k;
    EXPECT_EQ(a.w, b.w) << "sample " << k << ": only the static part may differ";
    EXPECT_EQ(a.cov, b.cov) << "sample " << k << ": only the static part may differ";
    if (!(a.usable() && b.usable()) || a.w != b.w || a.cov != b.cov) return out;
    out.exact += a.static_exact;
    double worst = 0.0;
    for (int c = 0; c < 6; ++c)
      worst = std::max(worst, std::abs(a.cov_static(c, c) / b.cov_static(c, c) - 1.0));
    rel.push_back(worst);
  }
  std::sort(rel.begin(), rel.end());
  out.p95 = rel[static_cast<std::size_t>(0.95 * n)];
  out.largest = rel.back();
  return out;
}

TEST(StaticErrors, AStreamCarriesTheStaticPartBetweenExactSamples) {
  // GLS over a stream computes the split exactly on one sample in static_refresh_samples per
  // vibration phase, or sooner when the state has moved, and carries its white part to the
  // others (static_share.hpp). Against the exact split on every sample, on uncalibrated sensors
  // (where the static part is most of the covariance), on the coning flight and on the same
  // with its spin-up and kick: the carried static diagonal stays within the state test's
  // tolerance (10 % of the forces' scale) on 95 % of the samples and within twice that
  // everywhere, and the amortisation does happen: on the steady flight about 1 sample in 16 is
  // exact (the cost of the split is a sixteenth), with the events fewer than 1 in 8.
  for (const bool events : {false, true}) {
    test::Flight flight;
    flight.events = events;
    const int n = 1000;
    const CarryComparison r = compare_carry(n, 44, [&](const ClusterGeometry& g, int k, Vec3& w) {
      const double t = k / test::kRate;
      Vec3 alpha;
      flight.at(t, w, alpha);
      return exact_sample(g, t, Vec3(0.0, -9.81, 30.0), w, alpha);
    });
    std::printf("%s: exact on %d of %d samples; carried static diagonal vs exact: 95 %% within "
                "%.4f, worst %.4f\n",
                events ? "spin-up and kick" : "coning", r.exact, n, r.p95, r.largest);
    EXPECT_LT(r.exact, events ? n / 8 : n / 12) << "events " << events;
    EXPECT_LT(r.p95, 0.10) << "events " << events;
    EXPECT_LT(r.largest, 0.20) << "events " << events;
  }
}

TEST(StaticErrors, TheCarryFollowsEachFitsOwnStateAtAnySampleRate) {
  // The carry is decided on the sample's own fit (f0, alpha, w), not on the previous sample's,
  // so it holds where samples are too far apart for GLS's one-pass prior (here 125 sample sets
  // per second, 8 ms apart: every fit is two-pass). A body turning at a constant rate,
  // uncalibrated sensors, gravity turning in the body frame (f0 rotates at w): about 1 sample
  // in 16 is exact. Then the same with a motor lighting at 1 s, its thrust rising to 10 g in
  // 0.2 s: the static variances grow with |f0|^2, and the test on f0 recomputes the split while
  // it does. Either way the carried variances stay within the state test's tolerance (10 %) on
  // 95 % of the samples and within twice that everywhere (without the test on f0 the thrust's
  // rise would be carried over: 28 % off at worst, here).
  const Vec3 turn(1.0, -0.5, 2.0);
  const Vec3 gravity(0.0, 0.0, -9.81);
  const double rate = 125.0;
  int exact_steady = 0;
  for (const bool thrust : {false, true}) {
    const int n = 500;
    const CarryComparison r = compare_carry(n, 46, [&](const ClusterGeometry& g, int k, Vec3& w) {
      const double t = k / rate;
      w = turn;
      // Body frame: an inertial vector seen from a body turning at w is rotated by -w t.
      Vec3 f0 = Eigen::AngleAxisd(-turn.norm() * t, turn.normalized()) * gravity;
      if (thrust) f0.x() += 98.1 * std::clamp((t - 1.0) / 0.2, 0.0, 1.0);
      return exact_sample(g, t, f0, turn, Vec3::Zero());
    });
    std::printf("%s, %.0f samples/s: exact on %d of %d samples; carried static diagonal vs "
                "exact: 95 %% within %.4f, worst %.4f\n",
                thrust ? "turning, motor lit" : "turning", rate, r.exact, n, r.p95, r.largest);
    EXPECT_LT(r.p95, 0.10) << "thrust " << thrust;
    EXPECT_LT(r.largest, 0.20) << "thrust " << thrust;
    if (!thrust) {
      exact_steady = r.exact;
      EXPECT_LT(r.exact, n / 10);
    } else {
      EXPECT_GT(r.exact, exact_steady) << "the thrust's rise must recompute the split";
      EXPECT_LT(r.exact, n / 5);
    }
  }
}

TEST(StaticErrors, InformationFusionCarriesItsStaticPartBetweenExactInputs) {
  // The fused static part cov (sum_k I_k S_k I_k) cov costs more than the fusion itself; over
  // a stream the Fuser computes it where an input's static part is exact and carries its white
  // part in between. Against that sandwich of the inputs it was given, on every sample of two
  // uncalibrated clusters (the second mounted upside down) on the coning flight with its
  // spin-up and kick: a slot is carried while every fused variance stays within 2 % of its
  // own, so the carried variances are within that on 95 % of the samples and within 10 %
  // everywhere; and it is computed on few of them (the clusters' exact samples, 1 in 16 per
  // phase and cluster, and the events).
  ClusterGeometry g;
  test::Flight flight;
  flight.events = true;
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.03;
  o.sensor.cross_axis_sigma = 0.01;
  o.static_covariance = true;
  std::array<Mount, 2> mounts;
  mounts[1].body_from_cluster = Eigen::AngleAxisd(std::numbers::pi, Vec3::UnitZ()).toRotationMatrix();
  std::array<std::unique_ptr<ClusterEstimator>, 2> est = {make_estimator(Method::kGLS, g, o),
                                                          make_estimator(Method::kGLS, g, o)};
  std::mt19937_64 rng(45);
  const std::array<test::StaticErrors, 2> errors = {test::StaticErrors::draw(rng, o.sensor),
                                                    test::StaticErrors::draw(rng, o.sensor)};
  Fuser fuser(2, FusionOptions{});
  std::vector<double> rel;
  int exact = 0;
  const int n = 1000;
  for (int k = 0; k < n; ++k) {
    const double t = k / test::kRate;
    Vec3 w, alpha;
    flight.at(t, w, alpha);
    std::array<Estimate, 2> body;
    for (std::size_t c = 0; c < 2; ++c) {
      const Mat3 r = mounts[c].body_from_cluster;
      ClusterSample s = exact_sample(g, t, Vec3(0.0, -9.81, 30.0), r.transpose() * w, r.transpose() * alpha);
      s.y = errors[c].apply(s.y);
      test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
      const Vec3 hint = r.transpose() * w;
      body[c] = to_body(est[c]->update(s, &hint), mounts[c]);
      ASSERT_TRUE(body[c].usable()) << "sample " << k;
    }
    bool rejected[2] = {};
    const Estimate f = fuser.fuse(body, rejected, 2);
    ASSERT_TRUE(f.usable() && f.clusters == 2) << "sample " << k;
    exact += f.static_exact;
    Mat6 sum = Mat6::Zero();
    for (const Estimate& b : body) {
      const Mat6 info = b.cov.inverse();
      sum += info * b.cov_static * info;
    }
    const Mat6 reference = f.cov * sum * f.cov;
    double worst = 0.0;
    for (int c = 0; c < 6; ++c)
      worst = std::max(worst, std::abs(f.cov_static(c, c) / reference(c, c) - 1.0));
    rel.push_back(worst);
  }
  std::sort(rel.begin(), rel.end());
  const double p95 = rel[static_cast<std::size_t>(0.95 * n)], largest = rel.back();
  std::printf("fused exactly on %d of %d samples; carried fused static diagonal vs the inputs' "
              "sandwich: 95 %% within %.4f, worst %.4f\n", exact, n, p95, largest);
  EXPECT_LT(exact, n / 4);
  EXPECT_LT(p95, 0.02);
  EXPECT_LT(largest, 0.10);
}

// ---- the filter on uncalibrated sensors ------------------------------------------------------

/// The paper's errors (3 % scale, 1 % cross-axis) on sensors that were never calibrated, a
/// fresh set per flight, estimated by GLS, which knows their distribution.
test::Sensors uncalibrated() {
  test::Sensors s;
  s.errors.scale_sigma = 0.03;
  s.errors.cross_axis_sigma = 0.01;
  s.gls = true;
  return s;
}

TEST(StaticErrors, TheFilterIsHonestOnUncalibratedSensorsWithGls) {
  // Every flight has its own static errors, so within a flight the errors are correlated;
  // across 24 flights e / sigma must still have unit spread. Fused as white noise (cov_static
  // zeroed), the static errors made the filter's sigma too small: e / sigma RMS 1.8-2.8 on q
  // and r, 7-11 on p. The spread's standard error here is that of few independent draws per
  // flight: the band, 0.5-1.25, holds it. The static errors are far above the noise
  // here and contradict the motion model (their alpha is not the derivative of their rate),
  // so the filter opens and follows the per-sample estimates, and says so. The thinnest margin
  // is the smoothed r-dot's e / sigma, 0.51-0.56 (its sigma has the whole static part, and
  // the static alpha error's loop takes a little of the error out before the filter opens
  // the axis for good; filter.cpp, kBiasOpenShare).
  const test::Flight flight;
  for (const int clusters : {1, 2}) {
    Vec6 z2f = Vec6::Zero(), z2s = Vec6::Zero();
    int n = 0, opened = 0, flown = 0;
    for (std::uint64_t seed = 900; seed < 924; ++seed) {
      const test::Flown run = test::fly(flight, clusters, 1000, seed, uncalibrated());
      flown += static_cast<int>(run.t.size());
      const auto ff = test::forward(run.per_sample, test::defaults(FilterMode::kForward));
      for (const FilteredEstimate& f : ff) opened += f.inflation > 1.0;
      const auto fwd = test::estimates_of(ff);
      const auto smo = test::estimates_of(test::smoothed(run.per_sample, test::defaults(FilterMode::kSmoother)));
      n += test::for_each_error(run, fwd, 0.1, 0.5, [&](std::size_t k, const Vec6& e) {
        z2f += e.cwiseAbs2().cwiseQuotient(fwd[k].cov.diagonal());
      });
      test::for_each_error(run, smo, 0.1, 0.5, [&](std::size_t k, const Vec6& e) {
        z2s += e.cwiseAbs2().cwiseQuotient(smo[k].cov.diagonal());
      });
    }
    const Vec6 fwd_spread = (z2f / n).cwiseSqrt(), smo_spread = (z2s / n).cwiseSqrt();
    std::printf("%d cluster(s): opened on %.1f %% of the steps; e/sigma RMS forward %.2f %.2f %.2f | %.2f %.2f %.2f, smoother "
                "%.2f %.2f %.2f | %.2f %.2f %.2f\n",
                clusters, 100.0 * opened / flown, fwd_spread[0], fwd_spread[1], fwd_spread[2], fwd_spread[3], fwd_spread[4],
                fwd_spread[5], smo_spread[0], smo_spread[1], smo_spread[2], smo_spread[3], smo_spread[4],
                smo_spread[5]);
    // And it says so: opened on more than half of the steps is what the daemon warns about
    // (pipeline's FilterActivity).
    EXPECT_GT(opened, flown / 2) << clusters << " clusters";
    for (int c = 0; c < 6; ++c) {
      EXPECT_GT(fwd_spread[c], 0.5) << clusters << " clusters, forward, component " << c;
      EXPECT_LT(fwd_spread[c], 1.25) << clusters << " clusters, forward, component " << c;
      EXPECT_GT(smo_spread[c], 0.5) << clusters << " clusters, smoother, component " << c;
      EXPECT_LT(smo_spread[c], 1.25) << clusters << " clusters, smoother, component " << c;
    }
  }
}

TEST(StaticErrors, OnCalibratedSensorsTheFilterStillFiltersAndStaysHonest) {
  // After calibration GLS assumes the fit's residual uncertainty (calibration_file.cpp,
  // residual_uncertainty): here 1e-4 scale and cross-axis. The static part is then small
  // against the noise: the filter keeps its gain on alpha (the 0.55), never makes a
  // rate worse than per-sample (p's static error is the floor it cannot filter: 0.77-0.80
  // there on the worst flight, 0.86-0.88 without the loop that takes alpha's static error out,
  // static_bias_test.cpp), opens rarely, and its sigma is honest. Fused as white noise (cov_static zeroed),
  // p's e / sigma was 1.27-1.45 here.
  test::Sensors sensors;
  sensors.errors.scale_sigma = 1e-4;
  sensors.errors.cross_axis_sigma = 1e-4;
  sensors.gls = true;
  const test::Flight flight;
  for (const int clusters : {1, 2}) {
    int opened = 0, flown = 0, n = 0;
    Vec6 worst = Vec6::Zero(), z2 = Vec6::Zero();
    for (std::uint64_t seed = 900; seed < 912; ++seed) {
      const test::Flown run = test::fly(flight, clusters, 1000, seed, sensors);
      flown += static_cast<int>(run.t.size());
      const auto ff = test::forward(run.per_sample, test::defaults(FilterMode::kForward));
      for (const FilteredEstimate& f : ff) opened += f.inflation > 1.0;
      const auto fwd = test::estimates_of(ff);
      worst = worst.cwiseMax(
          test::rms(run, fwd, 0.1, 0.5).cwiseQuotient(test::rms(run, run.per_sample, 0.1, 0.5)));
      n += test::for_each_error(run, fwd, 0.1, 0.5, [&](std::size_t k, const Vec6& e) {
        z2 += e.cwiseAbs2().cwiseQuotient(fwd[k].cov.diagonal());
      });
    }
    const Vec6 spread = (z2 / n).cwiseSqrt();
    std::printf("%d cluster(s): opened on %.1f %% of the steps; worst forward / per-sample %.2f %.2f "
                "%.2f | %.2f %.2f %.2f; e/sigma RMS %.2f %.2f %.2f | %.2f %.2f %.2f\n",
                clusters, 100.0 * opened / flown, worst[0], worst[1], worst[2], worst[3], worst[4],
                worst[5], spread[0], spread[1], spread[2], spread[3], spread[4], spread[5]);
    EXPECT_LT(opened, flown / 20) << clusters << " clusters";
    for (int c = 0; c < 6; ++c) {
      EXPECT_LT(worst[c], c < 3 ? 1.0 : 0.55) << clusters << " clusters, component " << c;
      EXPECT_GT(spread[c], 0.5) << clusters << " clusters, component " << c;
      EXPECT_LT(spread[c], 1.25) << clusters << " clusters, component " << c;
    }
  }
}

TEST(StaticErrors, TheRollAngleCarriesTheStaticRateErrorIntoItsSigma) {
  // A static error of p integrates into the roll angle coherently, growing like t, not like
  // sqrt(t). Over 2 s of flight on uncalibrated sensors, the roll angle's error (0.3-2.2 rad)
  // stays within 3 sigma on every flight; taken for white noise, sigma was 0.02 rad.
  test::Flight flight;
  flight.modes[0].amplitude_radps = 1.0;
  flight.modes[1].amplitude_radps = 0.5;
  const std::size_t n = 4000;
  for (std::uint64_t seed = 70; seed < 78; ++seed) {
    const test::Flown run = test::fly(flight, 1, n, seed, uncalibrated());
    const auto fwd = test::forward(run.per_sample, test::defaults(FilterMode::kForward));
    const double t = run.t.back();
    const double err = fwd.back().roll_rad - flight.roll(t);
    std::printf("seed %llu: roll error %.4f rad, sigma %.4f rad\n", static_cast<unsigned long long>(seed),
                err, fwd.back().roll_sigma_rad);
    EXPECT_LT(std::abs(err), 3.0 * fwd.back().roll_sigma_rad) << "seed " << seed;
  }
}

}  // namespace
}  // namespace gyroless
