// The motion-model filter and smoother (docs/estimators.md, "Filter") on a coning rocket: the
// gains over per-sample ML that the reference filter reaches, on its flight and on
// others, honest covariances, causality, gaps, the sign, the roll angle and the arithmetic.
// The events (spin-up, kick) are in filter_events_test.cpp. Fixed seeds; the flight is
// analytic, so truth is exact (coning_flight.hpp).
#include "coning_flight.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace gyroless {
namespace {

using namespace test;  // the flight and its statistics

TEST(Filter, ForwardAndSmootherBeatPerSampleOnAConingRocket) {
  // The flight: 1 and 2 clusters, ML, information fusion, RMS over 0.1-0.5 s. The
  // reference filter reaches 0.49x (causal) and 0.31x (smoother, no jerk state) on the rates.
  const Flight flight;
  for (const int clusters : {1, 2}) {
    const Flown run = fly(flight, clusters, 1100, 31 + static_cast<std::uint64_t>(clusters));
    const Vec6 base = rms(run, run.per_sample, 0.1, 0.5);
    const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
    const std::vector<Estimate> smo = estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)));
    const Vec6 rf = rms(run, fwd, 0.1, 0.5).cwiseQuotient(base);
    const Vec6 rs = rms(run, smo, 0.1, 0.5).cwiseQuotient(base);
    for (int c = 0; c < 6; ++c) {
      EXPECT_LE(rf[c], 0.55) << clusters << " clusters, forward, component " << c;
      EXPECT_LE(rs[c], 0.35) << clusters << " clusters, smoother, component " << c;
    }
    std::printf("%d clusters: per-sample RMS w %.4f %.4f %.4f alpha %.2f %.2f %.2f\n"
                "  forward / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f\n"
                "  smoother / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f\n",
                clusters, base[0], base[1], base[2], base[3], base[4], base[5], rf[0], rf[1],
                rf[2], rf[3], rf[4], rf[5], rs[0], rs[1], rs[2], rs[3], rs[4], rs[5]);
    expect_honest(run, fwd, 0.1, 0.5, clusters == 1 ? "forward, 1 cluster" : "forward, 2 clusters");
    expect_honest(run, smo, 0.1, 0.5, clusters == 1 ? "smoother, 1 cluster" : "smoother, 2 clusters");
  }
}

TEST(Filter, TheGainsHoldOnConingFlightsTheDefaultsWereNotChosenOn) {
  // The acceptance must hold on flights the defaults were not chosen on: the same limits and
  // honesty as on the flight, on coning flights that differ from it (the process
  // noise's defaults were chosen on the flight and its events alone). Other phases;
  // modes at the design bandwidth (10 Hz) and at 3 / -5 Hz; 4 and 3 rad/s amplitudes (jerk
  // 1.2e4 rad/s^3, above the default's 1e4); a slower spin decaying 4x faster.
  struct Variant {
    const char* name;
    Flight flight;
  };
  std::vector<Variant> variants(5);
  variants[0].name = "other phases";
  variants[0].flight.modes[0].phase_rad = 2.0;
  variants[0].flight.modes[1].phase_rad = -0.7;
  variants[1].name = "10 and -6 Hz";
  variants[1].flight.modes[0].frequency_hz = 10.0;
  variants[1].flight.modes[1].frequency_hz = -6.0;
  variants[2].name = "3 and -5 Hz, 2 and 1 rad/s";
  variants[2].flight.modes = {{{2.0, 3.0, 2.0, 0.3}, {1.0, -5.0, 3.0, 1.1}}};
  variants[3].name = "4 and 3 rad/s";
  variants[3].flight.modes[0].amplitude_radps = 4.0;
  variants[3].flight.modes[1].amplitude_radps = 3.0;
  variants[4].name = "p from 60 rad/s, tau 1 s";
  variants[4].flight.p0 = 60.0;
  variants[4].flight.tau = 1.0;
  std::uint64_t seed = 101;
  for (const Variant& v : variants) {
    for (const int clusters : {1, 2}) {
      const Flown run = fly(v.flight, clusters, 1100, seed++);
      const Vec6 base = rms(run, run.per_sample, 0.1, 0.5);
      const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
      const std::vector<Estimate> smo = estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)));
      const Vec6 rf = rms(run, fwd, 0.1, 0.5).cwiseQuotient(base);
      const Vec6 rs = rms(run, smo, 0.1, 0.5).cwiseQuotient(base);
      const std::string what = std::string(v.name) + ", " + std::to_string(clusters) + " cluster(s)";
      for (int c = 0; c < 6; ++c) {
        EXPECT_LE(rf[c], 0.55) << what << ", forward, component " << c;
        EXPECT_LE(rs[c], 0.35) << what << ", smoother, component " << c;
      }
      std::printf("%s: forward / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f; smoother %.3f %.3f %.3f "
                  "| %.3f %.3f %.3f\n", what.c_str(), rf[0], rf[1], rf[2], rf[3], rf[4], rf[5], rs[0], rs[1],
                  rs[2], rs[3], rs[4], rs[5]);
      expect_honest(run, fwd, 0.1, 0.5, (what + ", forward").c_str());
      expect_honest(run, smo, 0.1, 0.5, (what + ", smoother").c_str());
    }
  }
}

TEST(Filter, ForwardIsCausal) {
  // Its output for the first N samples is the same, bit for bit, whether later samples exist.
  const Flown run = fly(Flight{}, 1, 600, 5);
  const std::vector<FilteredEstimate> all = forward(run.per_sample, defaults(FilterMode::kForward));
  const std::vector<Estimate> head(run.per_sample.begin(), run.per_sample.begin() + 250);
  const std::vector<FilteredEstimate> part = forward(head, defaults(FilterMode::kForward));
  for (std::size_t k = 0; k < part.size(); ++k) {
    ASSERT_EQ(part[k].estimate.w, all[k].estimate.w) << k;
    ASSERT_EQ(part[k].estimate.alpha, all[k].estimate.alpha) << k;
    ASSERT_EQ(part[k].estimate.cov, all[k].estimate.cov) << k;
    ASSERT_EQ(part[k].roll_rad, all[k].roll_rad) << k;
  }
}

TEST(Filter, PredictsThroughGapsAndRestartsAfterALongOne) {
  Flown run = fly(Flight{}, 1, 1000, 9);
  // A 10 ms gap of invalid estimates at 0.2 s and a 100 ms gap of missing samples at 0.3 s.
  std::vector<Estimate> in;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    if (run.t[k] >= 0.3 && run.t[k] < 0.4) continue;
    Estimate e = run.per_sample[k];
    if (run.t[k] >= 0.2 && run.t[k] < 0.21) {
      e.flags |= kFlagNoRate;
      e.quality = Quality::kInvalid;
      e.w = Vec3::Constant(1e6);  // never fused
    }
    in.push_back(e);
  }
  const std::vector<FilteredEstimate> out = forward(in, defaults(FilterMode::kForward));
  int resets = 0;
  double sigma_before = 0.0, sigma_after = 0.0;
  for (std::size_t k = 0; k < in.size(); ++k) {
    const double t = in[k].t;
    if (out[k].estimate.flags & kFlagFilterReset) {
      ++resets;
      EXPECT_TRUE(k == 0 || std::abs(t - 0.4) < 1e-9) << "reset at t = " << t;
    }
    if (!in[k].usable()) {
      EXPECT_EQ(out[k].estimate.w, in[k].w) << "an invalid estimate is passed through";
      EXPECT_FALSE(out[k].estimate.usable());
    }
    if (std::abs(t - 0.1995) < 1e-9) sigma_before = out[k].estimate.w_sigma()[1];
    if (std::abs(t - 0.21) < 1e-9) {
      sigma_after = out[k].estimate.w_sigma()[1];
      EXPECT_FALSE(out[k].estimate.flags & kFlagFilterReset) << "10 ms is below reset_gap_s";
      Vec3 w, alpha;
      Flight{}.at(t, w, alpha);
      EXPECT_LT((out[k].estimate.w - w).cwiseQuotient(out[k].estimate.w_sigma()).cwiseAbs().maxCoeff(), 4.5);
    }
  }
  EXPECT_EQ(resets, 2);
  EXPECT_GT(sigma_after, sigma_before);  // the prediction across the gap
}

TEST(Filter, TheSignFollowsThePredictionAndAWrongSignIsARestart) {
  const Flown run = fly(Flight{}, 1, 400, 13);
  // Every other estimate has its sign flipped and is flagged ambiguous (what fixed-only or
  // cos ~ 0 gives): the filter keeps the sign its prediction says.
  std::vector<Estimate> in = run.per_sample;
  for (std::size_t k = 1; k < in.size(); k += 2) {
    in[k].w = -in[k].w;
    in[k].cov.topRightCorner<3, 3>() *= -1.0;
    in[k].cov.bottomLeftCorner<3, 3>() *= -1.0;
    in[k].flags |= kFlagSignAmbiguous;
  }
  // ... and the first is ambiguous and wrongly signed: the first sign-determined estimate that
  // contradicts it restarts the filter with the right sign.
  in[0].w = -in[0].w;
  in[0].flags |= kFlagSignAmbiguous;
  const std::vector<FilteredEstimate> out = forward(in, defaults(FilterMode::kForward));
  EXPECT_TRUE(out[1].estimate.w.dot(run.truth[1].head<3>()) < 0.0) << "ambiguous: follows the filter";
  EXPECT_TRUE(out[2].estimate.flags & kFlagFilterReset) << "the first determined sign restarts";
  for (std::size_t k = 2; k < out.size(); ++k) {
    ASSERT_GT(out[k].estimate.w.dot(run.truth[k].head<3>()), 0.0) << k;
    if (k > 2) {
      ASSERT_FALSE(out[k].estimate.flags & kFlagFilterReset) << k;
    }
  }
}

TEST(Filter, RollAngleStaysWithinItsSigmaOverTenSeconds) {
  // 10 s of flight with calibrated sensors: the roll angle (integral of p) must stay within 3
  // of its reported sigma at every 0.25 s, and its sigma must grow.
  const Flight flight;
  const Flown run = fly(flight, 1, 20000, 101);
  const std::vector<FilteredEstimate> out = forward(run.per_sample, defaults(FilterMode::kForward));
  double last_sigma = 0.0;
  for (std::size_t k = 500; k < out.size(); k += 500) {
    const double e = out[k].roll_rad - flight.roll(run.t[k]);
    EXPECT_LT(std::abs(e), 3.0 * out[k].roll_sigma_rad) << "t = " << run.t[k];
    EXPECT_GT(out[k].roll_sigma_rad, last_sigma);
    last_sigma = out[k].roll_sigma_rad;
  }
  std::printf("roll sigma after 10 s: %.3g rad (%.3g deg)\n", last_sigma, last_sigma * 180.0 / kPi);
}

TEST(Filter, RollSigmaGrowsAsTheIntegratedRateVariance) {
  // Over 60 independent flights the variance of the roll-angle error at t matches the reported
  // sigma^2: a chi^2 with 60 dof has a relative spread of sqrt(2/60) = 18 %; 0.55-1.6 is ~3 of it.
  const Flight flight;
  const std::size_t n = 1000;
  const std::size_t checks[] = {200, 500, 999};
  double var[3] = {}, sigma2[3] = {};
  const int trials = 60;
  for (int s = 0; s < trials; ++s) {
    const Flown run = fly(flight, 1, n, 1000 + static_cast<std::uint64_t>(s));
    const std::vector<FilteredEstimate> out = forward(run.per_sample, defaults(FilterMode::kForward));
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = checks[c];
      const double e = out[k].roll_rad - flight.roll(run.t[k]);
      var[c] += e * e / trials;
      sigma2[c] += out[k].roll_sigma_rad * out[k].roll_sigma_rad / trials;
    }
  }
  for (int c = 0; c < 3; ++c) {
    EXPECT_GT(var[c] / sigma2[c], 0.55) << "sample " << checks[c];
    EXPECT_LT(var[c] / sigma2[c], 1.6) << "sample " << checks[c];
  }
  EXPECT_GT(sigma2[2], sigma2[1]);
  EXPECT_GT(sigma2[1], sigma2[0]);
}

TEST(Filter, StructuredUpdateIsTheTextbookKalmanUpdate) {
  // Every fused step of a coning flight (openings included) against the dense textbook step
  // from the previous state: x- = F x, P- = F P F^T + Q(dt, q of the step), K = P- H^T S^-1,
  // x = x- + K nu, P = (I - K H) P- (I - K H)^T + K R K^T (Joseph). The filter's structured
  // arithmetic must agree to rounding: 1e-9 of each entry's scale sqrt(P_ii P_jj).
  Flight flight;
  flight.events = true;  // a spin-up and a kick: opened steps too
  const Flown run = fly(flight, 1, 800, 13);
  RateFilter filter(defaults(FilterMode::kForward));
  int compared = 0, opened = 0;
  for (const Estimate& e : run.per_sample) {
    const RateFilter::StateVec x0 = filter.state();
    const RateFilter::StateMat p0 = filter.covariance();
    const bool was_started = filter.initialised();
    const FilteredEstimate out = filter.update(e);
    if (!was_started || !filter.last_fused() || filter.last_step().reset) continue;
    const RateFilter::Step& step = filter.last_step();
    // In long double, so that what is compared is the filter's rounding, not the reference's
    // (the 13 states span 40 orders of magnitude in P once an event opened the snap).
    using MatL = Eigen::Matrix<long double, kFilterStates, kFilterStates>;
    using VecL = Eigen::Matrix<long double, kFilterStates, 1>;
    using Mat6L = Eigen::Matrix<long double, 6, 6>;
    using Vec6L = Eigen::Matrix<long double, 6, 1>;
    const MatL f = RateFilter::transition(step.dt).cast<long double>();
    const VecL xp = f * x0.cast<long double>();
    const MatL pp = f * p0.cast<long double>() * f.transpose() +
                    RateFilter::process_noise(step.dt, step.q).cast<long double>();
    Eigen::Matrix<long double, 6, kFilterStates> h = Eigen::Matrix<long double, 6, kFilterStates>::Zero();
    h.middleCols<6>(1).setIdentity();
    Vec6L z;
    z << e.w.cast<long double>(), e.alpha.cast<long double>();
    const Mat6L r = e.cov.cast<long double>();
    // The step's record (what the smoother filters again with): the measurement and the
    // covariance fused, and q the unopened density times the step's opening.
    EXPECT_EQ(step.z, (Vec6() << e.w, e.alpha).finished()) << "t " << e.t;
    EXPECT_LE((step.r - e.cov).cwiseAbs().maxCoeff(), 1e-15 * e.cov.cwiseAbs().maxCoeff()) << "t " << e.t;
    const FilterOptions fo = defaults(FilterMode::kForward);
    const double unopened = fo.jerk_radps3 * fo.jerk_radps3 * std::pow(2.0 * std::numbers::pi * fo.bandwidth_hz, 3);
    for (int a = 0; a < 3; ++a)
      EXPECT_NEAR(step.q[a] / step.opening[a], unopened, 1e-12 * unopened) << "t " << e.t << " axis " << a;
    const Mat6L s = h * pp * h.transpose() + r;
    const Eigen::Matrix<long double, kFilterStates, 6> k = pp * h.transpose() * s.inverse();
    const VecL x = xp + k * (z - h * xp);
    const MatL ikh = MatL::Identity() - k * h;
    const MatL p = ikh * pp * ikh.transpose() + k * r * k.transpose();
    for (int i = 0; i < kFilterStates; ++i) {
      const double si = std::sqrt(static_cast<double>(p(i, i)));
      EXPECT_NEAR(filter.state()[i], static_cast<double>(x[i]), 1e-9 * si) << "t " << e.t << " x" << i;
      // P = P- - W^T W rounds at a few ulps of P-, which after an opening is many orders
      // above P: that cancellation is the covariance form's, allowed at 1e-14 of P-.
      for (int j = 0; j < kFilterStates; ++j)
        EXPECT_NEAR(filter.covariance()(i, j), static_cast<double>(p(i, j)),
                    1e-9 * si * std::sqrt(static_cast<double>(p(j, j))) +
                        1e-14 * std::sqrt(static_cast<double>(pp(i, i) * pp(j, j))))
            << "t " << e.t << " P" << i << "," << j;
    }
    ++compared;
    opened += out.inflation > 1.0 ? 1 : 0;
  }
  EXPECT_GT(compared, 700);
  EXPECT_GT(opened, 0);  // the opened arithmetic was compared too
}

TEST(Filter, ProcessNoiseIsTheIntegratedWhiteCrackle) {
  // Q(dt) = integral over [0, dt] of F(s) G q G^T F(s)^T ds, G the crackle input on the snaps:
  // the closed form against a Simpson quadrature.
  const double dt = 0.003, q = 2.5e9;
  const RateFilter::StateMat closed = RateFilter::process_noise(dt, q);
  RateFilter::StateMat num = RateFilter::StateMat::Zero();
  Eigen::Matrix<double, kFilterStates, 3> gin = Eigen::Matrix<double, kFilterStates, 3>::Zero();
  gin.bottomRows<3>().setIdentity();
  const int steps = 200;
  for (int i = 0; i <= steps; ++i) {
    const double s = dt * i / steps;
    const double wgt = (i == 0 || i == steps) ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0);
    const Eigen::Matrix<double, kFilterStates, 3> fg = RateFilter::transition(s) * gin;
    num += wgt * q * fg * fg.transpose();
  }
  num *= dt / (3.0 * steps);
  for (int r = 0; r < kFilterStates; ++r)
    for (int c = 0; c < kFilterStates; ++c)
      EXPECT_NEAR(closed(r, c), num(r, c), 1e-7 * std::abs(num(r, c)) + 1e-300) << r << "," << c;
}

}  // namespace
}  // namespace gyroless
