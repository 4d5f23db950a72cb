// Sensor fault detection, isolation and recovery (docs/estimators.md, "Sensor faults").
// Fixed seeds; every bound from the test statistics' distributions or the Cramer-Rao bound.
#include "gyroless/core/chi2.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include "fdir_tests.hpp"  // internal: the statistics themselves

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

namespace gyroless {
namespace {

using test::exact_sample;

constexpr double kG = 9.80665;
const Vec3 kF0(30.0, -15.0, 20.0);     // thrust and gravity, cluster frame
const Vec3 kW(94.0, 1.2, -0.9);         // the rocket: spin plus small pitch and yaw rates
const Vec3 kAlpha(-20.0, 150.0, -80.0);
constexpr double kSigma = 0.49033;      // 50 mg
constexpr double kRate = 2000.0;        // samples at sin(omega t) = 0 of the 1 kHz drive

EstimatorOptions white_options(bool fdir) {
  EstimatorOptions o;
  o.sensor.noise_mps2 = kSigma;
  o.sensor.scale_sigma = 0.0;        // calibrated sensors: white noise only
  o.sensor.cross_axis_sigma = 0.0;
  o.sensor.adc_lsb_mps2 = 0.0;
  o.fdir.enabled = fdir;
  return o;
}

TEST(Chi2, KnownQuantiles) {
  EXPECT_NEAR(chi2_threshold(1, 0.05), 3.841459, 1e-5);
  EXPECT_NEAR(chi2_threshold(3, 0.05), 7.814728, 1e-5);
  EXPECT_NEAR(chi2_threshold(12, 1e-3), 32.90949, 1e-4);
  // 3 dof in closed form: sf(x) = erfc(sqrt(x/2)) + sqrt(2x/pi) exp(-x/2).
  for (const double x : {0.5, 7.8, 35.4}) {
    const double sf3 = std::erfc(std::sqrt(x / 2)) + std::sqrt(2 * x / 3.141592653589793) * std::exp(-x / 2);
    EXPECT_NEAR(chi2_sf(3, x) / sf3, 1.0, 1e-12) << x;
  }
  EXPECT_NEAR(chi2_sf(3, chi2_threshold(3, 1e-7)) / 1e-7, 1.0, 1e-9);
  EXPECT_NEAR(chi2_sf(2, 10.0), std::exp(-5.0), 1e-14);  // 2 dof: exp(-x/2)
  EXPECT_NEAR(chi2_cdf(4, 3.0) + chi2_sf(4, 3.0), 1.0, 1e-14);
  EXPECT_NEAR(chi2_sf(1, 1e-300), 1.0, 1e-12);
}

/// One sample of the rocket with white noise; `fault` may change it.
ClusterSample rocket_sample(const ClusterGeometry& g, int k, std::mt19937_64& rng) {
  ClusterSample s = exact_sample(g, k / kRate, kF0, kW, kAlpha);
  test::add_white_noise(s.y, rng, kSigma);
  return s;
}

TEST(Fdir, TheSensorTestsHaveTheirStatedLevelOnHealthyData) {
  // At level 1 % the deleted-residual test of each healthy sensor must fire on 1 % of the
  // samples (chi^2, 3 dof), the axis tests likewise (1 dof), the prediction test of a sensor
  // left out likewise: 20 000 samples x 7 sensors, binomial standard error 0.027 %.
  const ClusterGeometry g;
  const EstimatorOptions o = white_options(false);
  std::mt19937_64 rng(11);
  const double t3 = chi2_threshold(3, 0.01), t1 = chi2_threshold(1, 0.01);
  constexpr int kN = 20000;
  int sensor_hits = 0, axis_hits = 0, predicted_hits = 0;
  for (int k = 0; k < kN; ++k) {
    const ClusterSample s = rocket_sample(g, k, rng);
    detail::Vec9 theta;
    const Estimate e = detail::estimate_ml_with_prior(g, s, o, false, nullptr, nullptr, &theta);
    ASSERT_TRUE(e.usable());
    const detail::SensorTests t = detail::sensor_tests(g, s, o.sensor, false, 0, theta);
    ASSERT_TRUE(t.ok);
    for (int i = 0; i < kSensors; ++i) {
      sensor_hits += t.triad[static_cast<std::size_t>(i)] > t3;
      axis_hits += t.axis[static_cast<std::size_t>(i)][k % 3] > t1;
    }
    // V2 left out (its prediction test), refitted from the other six.
    detail::MlRequest req;
    req.excluded = detail::sensor_channels(5);
    req.start = &e.w;
    detail::FitInfo info;
    const Estimate e6 = detail::estimate_ml_masked(g, s, o, false, req, nullptr, &info);
    ASSERT_TRUE(e6.usable());
    const detail::SensorTests t6 = detail::sensor_tests(g, s, o.sensor, false, req.excluded, info.theta);
    predicted_hits += t6.triad[5] > t3;
  }
  const double n7 = 7.0 * kN;
  const double se7 = std::sqrt(0.01 * 0.99 / n7), se1 = std::sqrt(0.01 * 0.99 / kN);
  EXPECT_NEAR(sensor_hits / n7, 0.01, 5 * se7);
  EXPECT_NEAR(axis_hits / n7, 0.01, 5 * se7);
  EXPECT_NEAR(predicted_hits / static_cast<double>(kN), 0.01, 5 * se1);
}

struct Fault {
  std::string name;
  int sensor;                 // the faulty sensor (for the bound and the check)
  std::uint32_t axes;         // the axes an ideal isolation removes
  std::function<void(ClusterSample&, const ClusterSample& at_start, std::mt19937_64&)> apply;
};

std::vector<Fault> acceptance_faults() {
  return {
      {"V1 stuck", 4, 7u,
       [](ClusterSample& s, const ClusterSample& first, std::mt19937_64&) {
         s.y.segment<3>(12) = first.y.segment<3>(12);
       }},
      {"F2 +2 g bias on y", 2, 2u,
       [](ClusterSample& s, const ClusterSample&, std::mt19937_64&) { s.y[7] += 2.0 * kG; }},
      {"V3 noise x20", 6, 7u,
       [](ClusterSample& s, const ClusterSample&, std::mt19937_64& rng) {
         std::normal_distribution<double> n(0.0, kSigma * std::sqrt(399.0));
         for (int c = 18; c < 21; ++c) s.y[c] += n(rng);
       }},
      {"F0 dead", 0, 7u,
       [](ClusterSample& s, const ClusterSample&, std::mt19937_64&) { s.y.segment<3>(0).setZero(); }},
      {"F1 scale x1.3", 1, 7u,
       [](ClusterSample& s, const ClusterSample&, std::mt19937_64&) { s.y.segment<3>(3) *= 1.3; }},
  };
}

struct Outcome {
  Vec3 rms{Vec3::Zero()};      // p q r error after the fault has settled (20 ms)
  Vec3 bound{Vec3::Zero()};    // sqrt of the mean CRB without the faulty sensor's axes
  double flagged{0.0};         // share of those estimates with sensor-isolated
  double healthy_flagged{0.0}; // ... before the fault
};

/// 0.05 s healthy, then the fault; the rate error from 20 ms after the fault start.
Outcome fly(const Fault* f, bool fdir, std::uint64_t seed, int samples = 600) {
  const ClusterGeometry g;
  const EstimatorOptions o = white_options(fdir);
  auto est = make_estimator(Method::kGLS, g, o);
  std::mt19937_64 rng(seed), frng(seed + 1000);
  constexpr int kFault = 100, kSettled = kFault + 40;
  ClusterSample first;
  Outcome out;
  int n = 0, healthy = 0;
  Vec3 sq = Vec3::Zero(), crb = Vec3::Zero();
  for (int k = 0; k < samples; ++k) {
    ClusterSample s = rocket_sample(g, k, rng);
    if (f != nullptr && k == kFault) first = s;
    if (f != nullptr && k >= kFault) f->apply(s, first, frng);
    const Estimate e = est->update(s, nullptr);
    if (k < kFault) {
      healthy += 1;
      out.healthy_flagged += (e.flags & kFlagSensorIsolated) ? 1.0 : 0.0;
    }
    if (k < kSettled) continue;
    EXPECT_TRUE(e.usable()) << k;
    sq += (e.w - kW).cwiseAbs2();
    out.flagged += (e.flags & kFlagSensorIsolated) ? 1.0 : 0.0;
    const std::uint32_t removed = f != nullptr ? f->axes << (3 * f->sensor) : 0u;
    crb += cramer_rao_bound(g, s.phase_rad, kF0, kW, kAlpha, o.sensor, false, removed)
               .diagonal()
               .head<3>();
    ++n;
  }
  out.rms = (sq / n).cwiseSqrt();
  out.bound = (crb / n).cwiseSqrt();
  out.flagged /= n;
  out.healthy_flagged /= healthy;
  return out;
}

TEST(Fdir, EachAcceptanceFaultIsIsolatedAndTheErrorIsBackNearTheBound) {
  for (const Fault& f : acceptance_faults()) {
    const Outcome off = fly(&f, false, 5);
    const Outcome on = fly(&f, true, 5);
    std::printf("%-18s RMS p q r %.4f %.4f %.4f (bound without it %.4f %.4f %.4f; FDIR off %.3f %.3f %.3f), flagged %.1f %%\n",
                f.name.c_str(), on.rms[0], on.rms[1], on.rms[2], on.bound[0], on.bound[1],
                on.bound[2], off.rms[0], off.rms[1], off.rms[2], 100 * on.flagged);
    EXPECT_GE(on.flagged, 0.95) << f.name;
    for (int c = 0; c < 3; ++c) EXPECT_LE(on.rms[c], 1.5 * on.bound[c]) << f.name << " axis " << c;
  }
}

TEST(Fdir, HealthyDataIsAlmostNeverFlaggedAndUnchanged) {
  // 40 000 healthy samples (20 s at 2 kHz): bit 11 on at most 0.1 % (the level of the tests
  // makes ~0 expected), and the estimates identical to those without FDIR where it is off.
  const ClusterGeometry g;
  auto on = make_estimator(Method::kGLS, g, white_options(true));
  auto off = make_estimator(Method::kGLS, g, white_options(false));
  std::mt19937_64 rng(17);
  constexpr int kN = 40000;
  int flagged = 0, differ = 0;
  Vec3 sq_on = Vec3::Zero(), sq_off = Vec3::Zero();
  for (int k = 0; k < kN; ++k) {
    const ClusterSample s = rocket_sample(g, k, rng);
    const Estimate a = on->update(s, nullptr);
    const Estimate b = off->update(s, nullptr);
    flagged += (a.flags & kFlagSensorIsolated) != 0;
    differ += a.w != b.w;
    sq_on += (a.w - kW).cwiseAbs2();
    sq_off += (b.w - kW).cwiseAbs2();
  }
  EXPECT_LE(flagged, kN / 1000);
  EXPECT_EQ(differ, flagged);  // only a flagged estimate may differ
  for (int c = 0; c < 3; ++c) EXPECT_LE(std::sqrt(sq_on[c] / sq_off[c]), 1.05);
  EXPECT_EQ(on->isolated_channels(), 0u);
}

TEST(Fdir, ABiasOnF2xIsPinnedOnF2ByItsHistoryNotOnF1) {
  // A bias on F2's x axis is, sample by sample, nearly an alpha_z error plus an F1 fault: the
  // wrong choice puts a 20-sigma error on r. The sensor that keeps failing is the one kept out.
  const Fault f{"F2 +2 g bias on x", 2, 1u,
                [](ClusterSample& s, const ClusterSample&, std::mt19937_64&) { s.y[6] += 2.0 * kG; }};
  const ClusterGeometry g;
  auto est = make_estimator(Method::kGLS, g, white_options(true));
  std::mt19937_64 rng(23), frng(24);
  ClusterSample first;
  for (int k = 0; k < 400; ++k) {
    ClusterSample s = rocket_sample(g, k, rng);
    if (k >= 100) f.apply(s, first, frng);
    est->update(s, nullptr);
  }
  EXPECT_EQ(est->isolated_channels(), 1u << 6) << "kept out: " << est->isolated_channels();
  const Outcome o = fly(&f, true, 23);
  for (int c = 0; c < 3; ++c) EXPECT_LE(o.rms[c], 1.5 * o.bound[c]) << "axis " << c;
}

TEST(Fdir, TwoClustersWithMeanFusionKeepBoth) {
  // One of two clusters has the fault; fusion "mean" (no outlier rejection): the healthy one
  // keeps contributing, the faulty one contributes without its bad sensor.
  const ClusterGeometry g;
  const EstimatorOptions o = white_options(true);
  Fuser fuser(2, FusionOptions{FusionMethod::kMean});
  for (const Fault& f : acceptance_faults()) {
    auto a = make_estimator(Method::kGLS, g, o);
    auto b = make_estimator(Method::kGLS, g, o);
    std::mt19937_64 rng(31), frng(32);
    ClusterSample first;
    Vec3 sq = Vec3::Zero(), crb = Vec3::Zero();
    int n = 0, both = 0, flagged = 0;
    for (int k = 0; k < 500; ++k) {
      const ClusterSample sa = rocket_sample(g, k, rng);
      ClusterSample sb = rocket_sample(g, k, rng);
      if (k == 100) first = sb;
      if (k >= 100) f.apply(sb, first, frng);
      const std::array<Estimate, 2> in{a->update(sa, nullptr), b->update(sb, nullptr)};
      std::array<bool, 2> rej{};
      const Estimate e = fuser.fuse(in, rej, 2);
      if (k < 140) continue;
      ++n;
      sq += (e.w - kW).cwiseAbs2();
      both += e.clusters == 2;
      flagged += (e.flags & kFlagSensorIsolated) != 0;
      const Vec3 c1 = cramer_rao_bound(g, sa.phase_rad, kF0, kW, kAlpha, o.sensor, false).diagonal().head<3>();
      const Vec3 c2 = cramer_rao_bound(g, sb.phase_rad, kF0, kW, kAlpha, o.sensor, false,
                                       f.axes << (3 * f.sensor)).diagonal().head<3>();
      crb += (c1 + c2) / 4.0;  // the mean of two independent estimates
    }
    EXPECT_GE(both, 0.95 * n) << f.name;
    EXPECT_GE(flagged, 0.95 * n) << f.name;
    for (int c = 0; c < 3; ++c)
      EXPECT_LE(std::sqrt(sq[c] / n), 1.5 * std::sqrt(crb[c] / n)) << f.name << " axis " << c;
  }
}

TEST(Fdir, ATransientFaultIsReadmittedAndARecurringOneLatched) {
  const ClusterGeometry g;
  EstimatorOptions o = white_options(true);
  o.fdir.readmit_samples = 50;
  o.fdir.latch_after = 3;
  auto est = make_estimator(Method::kGLS, g, o);
  std::mt19937_64 rng(41);
  std::vector<FdirEvent::Kind> kinds;
  std::vector<double> times;
  for (int k = 0; k < 1200; ++k) {
    ClusterSample s = rocket_sample(g, k, rng);
    // F3 biased by 3 g on z in three bursts of 30 samples, 300 samples apart.
    if (k % 300 >= 100 && k % 300 < 130) s.y[11] += 3.0 * kG;
    est->update(s, nullptr);
    for (const FdirEvent& ev : est->events()) {
      EXPECT_EQ(ev.sensor, 3);
      kinds.push_back(ev.kind);
      times.push_back(ev.t);
    }
  }
  // Isolated, readmitted once consistent for 50 samples, twice; the third time latched.
  using K = FdirEvent::Kind;
  ASSERT_EQ(kinds, (std::vector<K>{K::kIsolated, K::kReadmitted, K::kIsolated, K::kReadmitted, K::kLatched}));
  EXPECT_NEAR(times[1] - times[0], (30 + 50 - 3) / kRate, 3 / kRate);  // 3 failures to isolate
  EXPECT_EQ(est->isolated_channels(), 4u << 9);  // F3's z axis, for good
}

TEST(Fdir, AStuckSensorIsCaughtWithoutTheResidualTest) {
  // With the residual tests switched off (a false-alarm probability of 0), a V1 frozen at
  // its last value is still caught: its outputs stop changing where the model says they change
  // by thousands of m/s^2 every sample (the Coriolis term alternates with cos(theta)).
  const ClusterGeometry g;
  EstimatorOptions o = white_options(true);
  o.fdir.false_alarm = 0.0;
  auto est = make_estimator(Method::kGLS, g, o);
  std::mt19937_64 rng(43);
  ClusterSample first;
  int stuck_at = -1;
  for (int k = 0; k < 200; ++k) {
    ClusterSample s = rocket_sample(g, k, rng);
    if (k == 100) first = s;
    if (k >= 100) s.y.segment<3>(12) = first.y.segment<3>(12);
    est->update(s, nullptr);
    for (const FdirEvent& ev : est->events())
      if (ev.kind == FdirEvent::Kind::kStuck) stuck_at = k;
  }
  EXPECT_EQ(stuck_at, 100 + o.fdir.stuck_samples);
  EXPECT_EQ(est->isolated_channels(), 7u << 12);
}

TEST(Fdir, StatusBitsExcludeTheSensorNotTheSample) {
  const ClusterGeometry g;
  auto est = make_estimator(Method::kGLS, g, white_options(true));
  std::mt19937_64 rng(47);
  std::vector<FdirEvent::Kind> kinds;
  for (int k = 0; k < 60; ++k) {
    ClusterSample s = rocket_sample(g, k, rng);
    if (k >= 20 && k < 40) {
      s.excluded_channels = 7u << 6;  // F2 saturated
      s.y.segment<3>(6).setConstant(3920.0);  // at the rail
    }
    const Estimate e = est->update(s, nullptr);
    ASSERT_TRUE(e.usable()) << k;
    EXPECT_EQ((e.flags & kFlagSensorIsolated) != 0, k >= 20 && k < 40) << k;
    EXPECT_NEAR(e.w[0], kW[0], 6 * std::sqrt(e.cov(0, 0))) << k;
    for (const FdirEvent& ev : est->events()) kinds.push_back(ev.kind);
  }
  using K = FdirEvent::Kind;
  EXPECT_EQ(kinds, (std::vector<K>{K::kStatusExcluded, K::kStatusCleared}));
}

TEST(Fdir, WhatTheRestCannotDetermineIsNoRate) {
  const ClusterGeometry g;
  std::mt19937_64 rng(53);
  ClusterSample s = rocket_sample(g, 0, rng);
  // Every vibrating sensor out: the fixed sensors still give |w| and alpha, but no sign...
  s.excluded_channels = detail::sensor_channels(4) | detail::sensor_channels(5) | detail::sensor_channels(6);
  Estimate e = estimate_ml(g, s, white_options(false), false, nullptr);
  EXPECT_TRUE(e.usable());
  EXPECT_NE(e.flags & kFlagSignAmbiguous, 0u);
  // ...and F1, F2 out as well: fewer than 9 channels, nothing is determined.
  s.excluded_channels |= detail::sensor_channels(1) | detail::sensor_channels(2);
  e = estimate_ml(g, s, white_options(false), false, nullptr);
  EXPECT_FALSE(e.usable());
  EXPECT_NE(e.flags & kFlagNoRate, 0u);
  // The closed form takes a vibrator out, not a fixed sensor.
  s.excluded_channels = detail::sensor_channels(5);
  e = estimate_closed_form(g, s, white_options(false), nullptr);
  EXPECT_TRUE(e.usable());
  EXPECT_NE(e.flags & kFlagSensorIsolated, 0u);
  EXPECT_NEAR(e.w[0], kW[0], 6 * std::sqrt(e.cov(0, 0)));
  s.excluded_channels = detail::sensor_channels(1);
  EXPECT_FALSE(estimate_closed_form(g, s, white_options(false), nullptr).usable());
  EXPECT_FALSE(estimate_fixed_only(g, s, white_options(false), nullptr).usable());
}

}  // namespace
}  // namespace gyroless
