// The static part of an estimate's covariance (Estimate::cov_static; docs/estimators.md,
// "Static and white errors"). The sensors' scale factor, cross-axis
// and bias errors are the same from one sample to the next: a filter that took them for white
// noise would average them away on paper and report a sigma they do not have.
#include "gyroless/estimator/estimator.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

namespace gyroless {
namespace {

using test::exact_sample;

// The paper's rocket at 15 rev/s with some pitch/yaw rate and angular acceleration.
const Vec3 kF0(30.0, -15.0, 20.0);
const Vec3 kW(94.0, 4.0, -3.0);
const Vec3 kAlpha(-20.0, 150.0, -80.0);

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
      n,
      [&](int i) {
        ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
        s.y = test::StaticErrors::draw(rng, o.sensor).apply(s.y);
        return estimate_ml(g, s, o, true, nullptr);
      },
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
  std::mt19937_64 rng(31);
  const int n = 2000;
  const Vec6 spread = normalised_spread(
      n,
      [&](int i) {
        ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
        s.y = test::StaticErrors::draw(rng, o.sensor).apply(s.y);
        return estimate_ml(g, s, o, false, &kW);
      },
      [](const Estimate& e) { return e.cov_static; });
  for (int c = 0; c < 6; ++c) EXPECT_NEAR(spread[c], 1.0, 0.08) << "component " << c;  // 5 x 1.6 %
  const Estimate e = estimate_ml(g, exact_sample(g, 0.0, kF0, kW, kAlpha), o, false, &kW);
  const double share = 0.09 / o.sensor.white_variance();
  EXPECT_NEAR(e.cov_static(0, 0) / e.cov(0, 0), share, 1e-12);
  o.sensor.bias_sigma_mps2 = 0.0;
  EXPECT_TRUE(estimate_ml(g, exact_sample(g, 0.0, kF0, kW, kAlpha), o, false, &kW).cov_static.isZero(0.0));
}

}  // namespace
}  // namespace gyroless
