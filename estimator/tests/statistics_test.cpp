// Statistical behaviour with fixed seeds; every bound follows from the noise model:
// an RMS over N trials has a relative standard error of ~1/sqrt(2N).
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

namespace gyroless {
namespace {

using test::exact_sample;

const Vec3& kF0 = test::kRocketF0;
const Vec3& kW = test::kRocketW;
const Vec3& kAlpha = test::kRocketAlpha;

TEST(Statistics, MlWithWhiteNoiseReachesTheCramerRaoBound) {
  ClusterGeometry g = test::unequal_geometry();
  EstimatorOptions o;
  o.sensor.noise_mps2 = 0.49033;  // 50 mg
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  std::mt19937_64 rng(2024);
  const int n = 4000;
  Vec6 sq = Vec6::Zero();
  Vec6 crb_sum = Vec6::Zero();
  for (int i = 0; i < n; ++i) {
    const double t = i * 1.23e-5;  // phases sweep: the bound depends on them
    ClusterSample s = exact_sample(g, t, kF0, kW, kAlpha);
    test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
    const Estimate e = estimate_ml(g, s, o, false, nullptr);
    ASSERT_TRUE(e.usable());
    Vec6 err;
    err << e.w - kW, e.alpha - kAlpha;
    sq += err.cwiseAbs2();
    crb_sum += cramer_rao_bound(g, s.phase_rad, kF0, kW, kAlpha, o.sensor, false).diagonal();
  }
  // RMS / sqrt(mean CRB) must be 1 within the 10 % the issue asks; the sampling error of the
  // ratio is 1/sqrt(2n) = 1.1 %, so 10 % is ~9 standard errors.
  for (int c = 0; c < 6; ++c) {
    const double ratio = std::sqrt(sq[c] / crb_sum[c]);
    EXPECT_GT(ratio, 0.90) << "component " << c;
    EXPECT_LT(ratio, 1.10) << "component " << c;
  }
}

TEST(Statistics, FixedOnlyReachesTheBoundOfTheFourFixedSensors) {
  // Fixed-only is ML on the 12 fixed channels: its RMS error must sit on the Cramer-Rao bound
  // of those channels (the vibrating ones excluded) on every component of w (up to the global
  // sign, which these channels cannot see) and of alpha. The eigenvector form alone is at
  // 1.1-1.4x (1.4x on the spin axis of the rocket: it ignores that every entry of M shares
  // F0's noise). States: slow, the spinning rocket, a tumble; 50 mg and 5 mg.
  const ClusterGeometry g;
  const std::uint32_t vibrating = ((1u << 9) - 1u) << 12;
  struct State {
    const char* name;
    Vec3 w, alpha;
  };
  const State states[] = {{"slow", Vec3(10.0, -7.0, 5.0), Vec3(-20.0, 30.0, 10.0)},
                          {"spinning", kW, kAlpha},
                          {"tumbling", Vec3(20.0, -30.0, 25.0), Vec3(300.0, -200.0, 150.0)}};
  std::mt19937_64 rng(515);
  const int n = 5000;
  for (const double noise : {0.49033, 0.049033}) {
    EstimatorOptions o;
    o.sensor.noise_mps2 = noise;
    o.sensor.scale_sigma = 0.0;
    o.sensor.cross_axis_sigma = 0.0;
    for (const State& st : states) {
      Vec6 sq = Vec6::Zero();
      for (int i = 0; i < n; ++i) {
        ClusterSample s = exact_sample(g, i / 2000.0, kF0, st.w, st.alpha);
        test::add_white_noise(s.y, rng, noise);
        Estimate e = estimate_fixed_only(g, s, o, nullptr);
        ASSERT_TRUE(e.usable()) << st.name << ": " << describe_flags(e.flags);
        ASSERT_TRUE(e.flags & kFlagSignAmbiguous);
        if (e.w.dot(st.w) < 0.0) e.w = -e.w;
        Vec6 err;
        err << e.w - st.w, e.alpha - st.alpha;
        sq += err.cwiseAbs2();
      }
      // The fixed sensors' bound does not depend on the vibration phase.
      const Vec6 crb =
          cramer_rao_bound(g, Vec3::Zero(), kF0, st.w, st.alpha, o.sensor, false, vibrating).diagonal();
      for (int c = 0; c < 6; ++c) {
        const double ratio = std::sqrt(sq[c] / n / crb[c]);
        // Sampling error of the ratio 1/sqrt(2n) = 1 %: 1.05 is 5 of them above the bound,
        // and an estimator cannot be below it by more than its sampling error.
        EXPECT_LT(ratio, 1.05) << st.name << " at " << noise << " m/s^2, component " << c;
        EXPECT_GT(ratio, 0.95) << st.name << " at " << noise << " m/s^2, component " << c;
      }
    }
  }
}

TEST(Statistics, ReportedCovarianceIsCalibratedForEveryMethod) {
  // Normalised errors e / sigma must have unit spread: covariance reports are not decoration.
  ClusterGeometry g;  // paper cube, samples at omega t = k pi
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  std::mt19937_64 rng(77);
  const int n = 3000;
  for (const Method m : {Method::kClosedForm, Method::kML, Method::kGLS, Method::kFixedOnly}) {
    Vec6 z2 = Vec6::Zero();
    for (int i = 0; i < n; ++i) {
      ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
      test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
      const Estimate e = make_estimator(m, g, o)->update(s, &kW);
      ASSERT_TRUE(e.usable()) << to_string(m);
      Vec6 err;
      err << e.w - kW, e.alpha - kAlpha;
      z2 += err.cwiseAbs2().cwiseQuotient(e.cov.diagonal());
    }
    for (int c = 0; c < 6; ++c) {
      const double spread = std::sqrt(z2[c] / n);
      // Standard error of the spread 1/sqrt(2n) = 1.3 %; allow 6 of them plus the
      // linearisation of fixed-only's square root.
      EXPECT_NEAR(spread, 1.0, 0.08) << to_string(m) << " component " << c;
    }
  }
}

TEST(Statistics, GlsBeatsTheClosedFormWithThePapersErrors) {
  // The paper's static errors (3 % scale, 1 % cross-axis) dominate the 50 mg noise. A fresh
  // set of sensors per trial; the same data for both estimators.
  ClusterGeometry g;
  EstimatorOptions o;  // defaults: the paper's error levels
  std::mt19937_64 rng(99);
  const int n = 1500;
  Vec3 sq_cf = Vec3::Zero(), sq_gls = Vec3::Zero(), bound = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    const double t = i / 2000.0;
    const test::StaticErrors errors = test::StaticErrors::draw(rng, o.sensor);
    ClusterSample s = exact_sample(g, t, kF0, kW, kAlpha);
    s.y = errors.apply(s.y);
    test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
    const Estimate cf = estimate_closed_form(g, s, o, nullptr);
    const Estimate gls = estimate_ml(g, s, o, true, nullptr);
    ASSERT_TRUE(gls.usable()) << describe_flags(gls.flags);
    sq_cf += (cf.w - kW).cwiseAbs2();
    sq_gls += (gls.w - kW).cwiseAbs2();
    bound += cramer_rao_bound(g, s.phase_rad, kF0, kW, kAlpha, o.sensor, true).diagonal().head<3>();
  }
  const Vec3 rms_cf = (sq_cf / n).cwiseSqrt();
  const Vec3 rms_gls = (sq_gls / n).cwiseSqrt();
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(rms_gls[c], rms_cf[c]) << "axis " << c << ": gls " << rms_gls[c] << " cf " << rms_cf[c];
    // GLS reaches its effective-covariance bound (equations.md s.13); the static errors are
    // not Gaussian in the signal, so allow 25 % on a 1.8 % sampling error.
    EXPECT_NEAR(rms_gls[c] / std::sqrt(bound[c] / n), 1.0, 0.25) << "axis " << c;
  }
  // Transverse axes gain the most (equations.md s.13: ~7x; spin axis ~2x).
  EXPECT_LT(rms_gls[1], 0.5 * rms_cf[1]);
  EXPECT_LT(rms_gls[2], 0.5 * rms_cf[2]);
}

TEST(Statistics, GlsIsUnbiasedUnderThePapersErrors) {
  // The static errors are zero-mean, so over many independent sensor sets the mean error must
  // vanish within its standard error. Weighting at the measurements alone fails this on p
  // (-0.09 rad/s, ~15 standard errors): the weights correlate with the errors. A bias common to
  // every cluster is what fusion cannot average away.
  ClusterGeometry g;
  EstimatorOptions o;
  std::mt19937_64 rng(4242);
  const int n = 6000;
  Vec3 sum = Vec3::Zero(), sq = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    const test::StaticErrors errors = test::StaticErrors::draw(rng, o.sensor);
    ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
    s.y = errors.apply(s.y);
    test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
    const Vec3 err = estimate_ml(g, s, o, true, nullptr).w - kW;
    sum += err;
    sq += err.cwiseAbs2();
  }
  for (int c = 0; c < 3; ++c) {
    const double mean = sum[c] / n;
    const double se = std::sqrt(sq[c] / n) / std::sqrt(static_cast<double>(n));
    EXPECT_LT(std::abs(mean), 4.0 * se) << "axis " << c << ": mean error " << mean;
  }
}

TEST(Statistics, StreamingGlsIsUnbiasedAndAsGoodAsTwoPasses) {
  // The per-cluster GLS estimator weights each sample with the previous sample's fit (one pass).
  // Same sensors for the two samples of a trial, a fresh set per trial; the second sample's
  // estimate must be unbiased and as accurate as the two-pass form on the same data.
  ClusterGeometry g;
  EstimatorOptions o;
  std::mt19937_64 rng(515);
  const int n = 6000;
  Vec3 sum = Vec3::Zero(), sq = Vec3::Zero(), sq2 = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    const test::StaticErrors errors = test::StaticErrors::draw(rng, o.sensor);
    auto est = make_estimator(Method::kGLS, g, o);
    ClusterSample s0 = exact_sample(g, 0.0, kF0, kW, kAlpha);
    s0.y = errors.apply(s0.y);
    test::add_white_noise(s0.y, rng, o.sensor.noise_mps2);
    ASSERT_TRUE(est->update(s0, nullptr).usable());
    const double dt = 1.0 / 2000.0;
    ClusterSample s1 = exact_sample(g, dt, kF0, kW + kAlpha * dt, kAlpha);
    s1.y = errors.apply(s1.y);
    test::add_white_noise(s1.y, rng, o.sensor.noise_mps2);
    const Vec3 truth = kW + kAlpha * dt;
    const Vec3 err = est->update(s1, nullptr).w - truth;
    sum += err;
    sq += err.cwiseAbs2();
    sq2 += (estimate_ml(g, s1, o, true, nullptr).w - truth).cwiseAbs2();
  }
  for (int c = 0; c < 3; ++c) {
    const double se = std::sqrt(sq[c] / n) / std::sqrt(static_cast<double>(n));
    EXPECT_LT(std::abs(sum[c] / n), 4.0 * se) << "axis " << c;
    // Same data, same model: the RMS errors agree within a few percent.
    EXPECT_NEAR(std::sqrt(sq[c] / sq2[c]), 1.0, 0.03) << "axis " << c;
  }
}

TEST(Statistics, FusedErrorFallsAsOneOverSqrtClusters) {
  // m identical clusters with independent white noise: RMS(m) = RMS(1) / sqrt(m).
  ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  const int n = 600;
  for (const FusionMethod fm : {FusionMethod::kMean, FusionMethod::kInformation}) {
    double rms1 = 0.0;
    for (const int m : {1, 4, 16}) {
      std::mt19937_64 rng(1000 + static_cast<unsigned>(m));
      Fuser fuser(static_cast<std::size_t>(m), {fm, 35.9, 3});
      std::vector<Estimate> est(static_cast<std::size_t>(m));
      double sq = 0.0;
      for (int i = 0; i < n; ++i) {
        for (auto& e : est) {
          ClusterSample s = exact_sample(g, i / 2000.0, kF0, kW, kAlpha);
          test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
          e = estimate_ml(g, s, o, false, nullptr);
        }
        const Estimate f = fuser.fuse(est, {}, m);
        sq += (f.w - kW).squaredNorm();
      }
      const double rms = std::sqrt(sq / n);
      if (m == 1) rms1 = rms;
      else {  // sampling error of each RMS ~ 1/sqrt(2 n 3) = 1.7 %: allow 10 %
        EXPECT_NEAR(rms * std::sqrt(m) / rms1, 1.0, 0.10) << to_string(fm) << " m=" << m;
      }
    }
  }
}

}  // namespace
}  // namespace gyroless
