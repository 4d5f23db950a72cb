// The forward filter's estimate of the static error of alpha (FilterOptions::static_bias_time_s;
// docs/estimators.md section 7, "What the filter fuses"). A calibration leaves residual scale
// factor and cross-axis errors; times the centripetal terms of a spinning body they make a
// static error of alpha that the filter, without the loop, integrates through dw/dt = alpha
// into the rate, which then ends up worse than the per-sample estimate it filters.
#include "coning_flight.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <utility>
#include <vector>

namespace gyroless {
namespace {

/// GLS on sensors whose static errors have sigma `level` in scale factor and cross-axis (a
/// fresh draw per flight), assuming exactly that.
test::Sensors residual(double level) {
  test::Sensors s;
  s.errors.scale_sigma = level;
  s.errors.cross_axis_sigma = level;
  s.gls = true;
  return s;
}

struct Outcome {
  Vec6 worst{Vec6::Zero()}, mean{Vec6::Zero()};  // forward / per-sample RMS over 0.1-0.5 s
  Vec6 spread{Vec6::Zero()};                    // RMS of e / sigma, pooled
  Vec6 within{Vec6::Zero()};                    // share of |e / sigma| < 1, pooled
};

Outcome fly_flights(double level, int clusters, double bias_time_s, std::uint64_t first, int seeds) {
  Outcome o;
  FilterOptions f = test::defaults(FilterMode::kForward);
  f.static_bias_time_s = bias_time_s;
  const test::Flight flight;
  Vec6 z2 = Vec6::Zero();
  int n = 0;
  for (int i = 0; i < seeds; ++i) {
    const test::Flown run = test::fly(flight, clusters, 1000, first + static_cast<std::uint64_t>(i), residual(level));
    const auto fwd = test::estimates_of(test::forward(run.per_sample, f));
    const Vec6 ratio = test::rms(run, fwd, 0.1, 0.5).cwiseQuotient(test::rms(run, run.per_sample, 0.1, 0.5));
    o.worst = o.worst.cwiseMax(ratio);
    o.mean += ratio / seeds;
    n += test::for_each_error(run, fwd, 0.1, 0.5, [&](std::size_t k, const Vec6& e) {
      const Vec6 z = e.cwiseQuotient(fwd[k].cov.diagonal().cwiseSqrt());
      z2 += z.cwiseAbs2();
      o.within += (z.cwiseAbs().array() < 1.0).cast<double>().matrix();
    });
  }
  o.spread = (z2 / n).cwiseSqrt();
  o.within /= n;
  return o;
}

void print(const char* what, int clusters, const Outcome& o) {
  std::printf("%s, %d cluster(s): forward / per-sample worst %.2f %.2f %.2f | %.2f %.2f %.2f, mean %.2f %.2f %.2f | "
              "%.2f %.2f %.2f; e/sigma RMS %.2f %.2f %.2f | %.2f %.2f %.2f\n",
              what, clusters, o.worst[0], o.worst[1], o.worst[2], o.worst[3], o.worst[4], o.worst[5], o.mean[0],
              o.mean[1], o.mean[2], o.mean[3], o.mean[4], o.mean[5], o.spread[0], o.spread[1], o.spread[2],
              o.spread[3], o.spread[4], o.spread[5]);
}

/// The 24 flights at `level`, with the loop at its default time constant and without it, both
/// printed.
struct WithAndWithout {
  Outcome with, without;
};
WithAndWithout fly_with_and_without(double level, int clusters) {
  WithAndWithout o{fly_flights(level, clusters, FilterOptions{}.static_bias_time_s, 900, 24),
                   fly_flights(level, clusters, 0.0, 900, 24)};
  char what[64];
  std::snprintf(what, sizeof what, "%g with the loop", level);
  print(what, clusters, o.with);
  std::snprintf(what, sizeof what, "%g without", level);
  print(what, clusters, o.without);
  return o;
}

/// A white-noise estimate whose q-dot carries a constant `offset` (rad/s^2), with a static part
/// that claims 1 rad/s^2 of q-dot and `r_dot_static` (a variance) of r-dot.
Estimate with_q_dot_offset(Estimate e, double offset, double r_dot_static) {
  Mat6 s = Mat6::Zero();
  s(4, 4) = 1.0;
  s(5, 5) = r_dot_static;
  e.cov += s;
  e.cov_static = s;
  e.alpha[1] += offset;
  return e;
}

TEST(StaticBias, ACalibrationsResidualErrorsDoNotMakeTheRateWorseThanPerSample) {
  // 3e-4 in scale factor and cross-axis: what a spin-table calibration leaves (calibration.md,
  // "Acceptance (measured)": 1 sigma 1.6e-4, actual errors up to 2.5-3.5e-4). Without the
  // loop, 2 of these 24 flights have p at 1.06 (1 cluster) and 1.10 (2 clusters) times
  // per-sample: the static error of p-dot (about 2 rad/s^2) integrated into p. With it, every
  // rate of every flight is below per-sample (0.94-0.95 at worst), every alpha keeps the
  // issue's 0.55, and e / sigma stays in the band.
  for (const int clusters : {1, 2}) {
    const auto [with, without] = fly_with_and_without(3e-4, clusters);
    // These flights are ones where it matters: without the loop a rate is above per-sample.
    EXPECT_GT(without.worst.head<3>().maxCoeff(), 1.0) << clusters << " clusters";
    for (int c = 0; c < 6; ++c) {
      EXPECT_LT(with.worst[c], c < 3 ? 1.0 : 0.55) << clusters << " clusters, component " << c;
      EXPECT_GT(with.spread[c], 0.5) << clusters << " clusters, component " << c;
      EXPECT_LT(with.spread[c], 1.25) << clusters << " clusters, component " << c;
      EXPECT_GE(with.within[c], 0.60) << clusters << " clusters, component " << c;
    }
  }
}

TEST(StaticBias, BetweenCalibratedAndUncalibratedTheRateSigmaStaysHonest) {
  // 1e-3: a calibration ten times worse than the table's (estimators.md: "the model neither
  // held nor failed clearly enough there"). Without the loop the rates' e / sigma reaches
  // 1.29 / 1.26 (24 flights, 1 / 2 clusters) and a rate is above per-sample on 12 / 10 of
  // them; with it, e / sigma is 0.95-1.07 and every rate's mean ratio lower (p 0.68 / 0.73
  // against 0.92 / 0.80). Single flights still reach 1.31 / 1.26 on p, where the axis opens
  // too often for the loop to run.
  for (const int clusters : {1, 2}) {
    const auto [with, without] = fly_with_and_without(1e-3, clusters);
    EXPECT_GT(without.spread.head<3>().maxCoeff(), 1.25) << clusters << " clusters";
    for (int c = 0; c < 3; ++c) {
      EXPECT_LT(with.mean[c], without.mean[c]) << clusters << " clusters, component " << c;
      EXPECT_GT(with.spread[c], 0.5) << clusters << " clusters, component " << c;
      EXPECT_LT(with.spread[c], 1.25) << clusters << " clusters, component " << c;
    }
  }
}

TEST(StaticBias, WithoutAStaticPartNothingChanges) {
  // White errors only (the estimates carry no static part): the loop never runs, the outputs
  // are those without it, bit for bit.
  const test::Flown run = test::fly(test::Flight{}, 2, 1000, 77);
  FilterOptions off = test::defaults(FilterMode::kForward);
  off.static_bias_time_s = 0.0;
  RateFilter with(test::defaults(FilterMode::kForward)), without(off);
  for (const Estimate& e : run.per_sample) {
    ASSERT_FALSE(e.has_static());
    const FilteredEstimate a = with.update(e), b = without.update(e);
    ASSERT_EQ(a.estimate.w, b.estimate.w);
    ASSERT_EQ(a.estimate.alpha, b.estimate.alpha);
    ASSERT_EQ(a.estimate.cov, b.estimate.cov);
  }
  EXPECT_EQ(with.alpha_bias(), Vec3::Zero());
}

TEST(StaticBias, ItFollowsAConstantOffsetUpToFourStaticSigmas) {
  // A white-noise flight whose alpha estimates all carry a constant offset on q-dot, with a
  // static part that claims 1 rad/s^2 of it: the loop takes out the offset, but never more
  // than 4 static sigmas (at 3 rad/s^2 all of it, at 6 four). At 40 the model does not hold
  // (the rate's innovation opens q's axis on most steps), the filter follows the per-sample
  // estimates, and the loop does not run. p-dot, where no static part is claimed, has none;
  // r-dot, with a trace of one, stays within its 4 sigmas.
  const test::Flown run = test::fly(test::Flight{}, 1, 1000, 78);
  for (const auto& [offset, expected] : {std::pair{3.0, 3.0}, std::pair{6.0, 4.0}, std::pair{40.0, 0.0}}) {
    RateFilter filter(test::defaults(FilterMode::kForward));
    for (const Estimate& e : run.per_sample) filter.update(with_q_dot_offset(e, offset, 1e-6));
    const Vec3& b = filter.alpha_bias();
    std::printf("offset %.0f rad/s^2: alpha bias %.3f %.3f %.4f\n", offset, b[0], b[1], b[2]);
    EXPECT_NEAR(b[1], expected, std::max(0.1 * expected, 0.05)) << "offset " << offset;
    EXPECT_LE(b[1], 4.0) << "offset " << offset;
    EXPECT_EQ(b[0], 0.0) << "offset " << offset;
    EXPECT_LE(std::abs(b[2]), 4e-3 * (1.0 + 1e-12)) << "offset " << offset;
  }
}

TEST(StaticBias, ATimeConstantShorterThanTwoSamplesDoesNotOscillate) {
  // static_bias_time_s below two sample periods (1 us asked, samples 0.5 ms apart; the config
  // refuses less than 5 ms, RateFilter takes what it is given) would take out more than all of
  // the bias per step: b would flip between the +-4-sigma bounds on every step (measured: on
  // all of the last 500). The loop then takes out half per step instead. That is a loop
  // averaging over two samples, noisy, but it does not oscillate: on a constant offset (3
  // rad/s^2 on q-dot, the static part claiming 1, as above) it is at a bound on 193 of the
  // last 500 steps.
  const test::Flown run = test::fly(test::Flight{}, 1, 1000, 78);
  FilterOptions f = test::defaults(FilterMode::kForward);
  f.static_bias_time_s = 1e-6;
  RateFilter filter(f);
  int pinned = 0;
  for (std::size_t k = 0; k < run.per_sample.size(); ++k) {
    filter.update(with_q_dot_offset(run.per_sample[k], 3.0, 0.0));
    if (k >= 500) pinned += std::abs(filter.alpha_bias()[1]) >= 4.0 * (1.0 - 1e-12);
  }
  std::printf("T = 1 us: q-dot bias at a bound on %d of the last 500 steps\n", pinned);
  EXPECT_LT(pinned, 250);
}

}  // namespace
}  // namespace gyroless
