// Acceptance tests of the spin-table calibration on simulated recordings with the paper's error
// levels (3 % scale factor, 1 % cross-axis, 20 mg bias, 50 mg noise): docs/calibration.md,
// "Acceptance".
#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/simulate.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/sim/rocket.hpp"
#include "gyroless/sim/simulator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace gyroless::calibration {
namespace {

#ifdef GYROLESS_CAL_LIGHT
constexpr bool kLight = true;
#else
constexpr bool kLight = false;
#endif

const sim::ErrorModel kPaper = sim::ErrorModel::with(
    sim::ErrorSwitches::paper().with(sim::ErrorSource::kBias));

/// The standard plan written out and parsed back (so segments carry real file lines).
TestPlan make_plan(double segment_s, std::uint16_t id = 1, int mounts = 3,
                   double tilt = kPi / 2.0, std::vector<double> rates = {12.0, 25.0}) {
  StandardPlanOptions o;
  o.cluster_id = id;
  o.segment_s = segment_s;
  o.mounts = mounts;
  o.tilt_rad = tilt;
  o.rates_radps = std::move(rates);
  return parse_plan_text(format_plan(standard_plan(o)), "plan.toml");
}

/// Normalised errors (estimate - truth) / sigma of every reported sensor parameter.
struct Errors {
  std::vector<double> z;                      // all kinds together
  double max_scale_err{0}, max_cross_err{0}, max_mis_err{0}, max_bias_err{0};
  double max_scale_sigma{0}, max_cross_sigma{0}, max_mis_sigma{0}, max_bias_sigma{0};
  double max_abs_z{0};
};

Errors compare(const CalibrationResult& r, const TableTruth& t) {
  Errors e;
  auto add = [&](double est, double truth, double sigma, double& max_err, double& max_sigma) {
    const double z = (est - truth) / sigma;
    e.z.push_back(z);
    e.max_abs_z = std::max(e.max_abs_z, std::abs(z));
    max_err = std::max(max_err, std::abs(est - truth));
    max_sigma = std::max(max_sigma, sigma);
  };
  const int pr[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (std::size_t i = 0; i < kSensors; ++i) {
    const SensorCalibration& c = r.sensors[i];
    const Mat3& T = t.sensitivity[i];
    const Vec3 mis = vee(T);
    for (int a = 0; a < 3; ++a) {
      add(c.scale_factor[a], T(a, a), c.scale_factor_sigma[a], e.max_scale_err, e.max_scale_sigma);
      add(c.cross_axis[a], 0.5 * (T(pr[a][0], pr[a][1]) + T(pr[a][1], pr[a][0])),
          c.cross_axis_sigma[a], e.max_cross_err, e.max_cross_sigma);
      if (i > 0)
        add(c.misalignment_rad[a], mis[a], c.misalignment_sigma_rad[a], e.max_mis_err,
            e.max_mis_sigma);
      add(c.bias_mps2[a], t.bias_mps2[i][a], c.bias_sigma_mps2[a], e.max_bias_err,
          e.max_bias_sigma);
    }
  }
  double dummy = 0;
  for (int j = 0; j < 3; ++j)
    add(r.vibration_factor[j], t.vibration_factor[j], r.vibration_factor_sigma[j], dummy, dummy);
  return e;
}

// Precision the issue asks for.
constexpr double kScaleLimit = 5e-4;   // 0.05 %
constexpr double kAngleLimit = 5e-4;   // 0.5 mrad
constexpr double kBiasLimit = 1e-3 * kStandardGravity;  // 1 mg

TEST(Fit, CandumpRecordingRecoversTheTruthWithinItsSigma) {
  // Full path: simulated candump text -> intake -> statistics -> Ceres -> covariance.
  const TestPlan plan = make_plan(kLight ? 2.0 : 4.0);
  TruthOptions to;
  to.vibration_sigma = 0.01;
  const TableTruth truth = draw_table_truth(plan, kPaper, 7, 0, to);
  TableSimOptions so;
  so.seed = 7;
  const std::string log = simulate_recording(plan, truth, so);
  const Recording rec = read_recording_text(log, "table.log", plan);
  EXPECT_EQ(rec.report.rejected, 0u);
  EXPECT_TRUE(rec.report.other_clusters.empty());
  int last_iteration = -1;
  SolveOptions opt;
  opt.progress = [&](int it, double, double) { last_iteration = it; };
  const CalibrationResult r = calibrate(plan, rec.segments, opt);
  EXPECT_EQ(r.termination, "CONVERGENCE");
  EXPECT_GE(last_iteration, 1);  // progress was reported
  // chi2/dof of a correct model: 1 within 5 sigma of its sampling spread sqrt(2/dof).
  EXPECT_NEAR(r.chi2_per_dof(), 1.0, 5.0 * std::sqrt(2.0 / r.dof));
  const Errors e = compare(r, truth);
  // Every normalised error within 4.5 sigma (88 parameters: P(any beyond) ~ 6e-4).
  EXPECT_LT(e.max_abs_z, 4.5);
  // Residuals after the fit: the noise (+ quantisation), per channel within 2 %.
  const double lsb = 0.1197 / 16.0;
  const double sigma = std::sqrt(0.49033 * 0.49033 + lsb * lsb / 12.0);
  double before = 0.0;
  double after = 0.0;
  for (std::size_t i = 0; i < kSensors; ++i)
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(r.rms_after[i][a], sigma, 0.02 * sigma) << "sensor " << i << " axis " << a;
      EXPECT_GE(r.rms_before[i][a], r.rms_after[i][a]) << "sensor " << i << " axis " << a;
      before += r.rms_before[i][a] * r.rms_before[i][a];
      after += r.rms_after[i][a] * r.rms_after[i][a];
    }
  EXPECT_GT(before, 10.0 * after);  // the 3 % / 1 % errors of the V Coriolis channels dominate
  // |g| on the static segments: the mean of 4 sensors' N samples, within 5 sigma of the noise.
  for (const SegmentFit& f : r.segments)
    if (f.g_mps2) {
      EXPECT_NEAR(*f.g_mps2, plan.local_g_mps2,
                  5.0 * sigma / std::sqrt(4.0 * static_cast<double>(f.samples)));
    }
  if (!kLight) {
    EXPECT_LE(e.max_scale_sigma, kScaleLimit / 2.0);
    EXPECT_LE(e.max_cross_sigma, kAngleLimit / 2.0);
    EXPECT_LE(e.max_mis_sigma, kAngleLimit / 2.0);
    EXPECT_LE(e.max_bias_sigma, kBiasLimit / 2.0);
    EXPECT_LE(e.max_scale_err, kScaleLimit);
    EXPECT_LE(e.max_cross_err, kAngleLimit);
    EXPECT_LE(e.max_mis_err, kAngleLimit);
    EXPECT_LE(e.max_bias_err, kBiasLimit);
  }
  std::printf("max |z| %.2f; max error: scale %.2e, cross %.2e, mis %.2e, bias %.2e m/s^2; "
              "max sigma: scale %.2e, cross %.2e, mis %.2e, bias %.2e; chi2/dof %.4f, %d it\n",
              e.max_abs_z, e.max_scale_err, e.max_cross_err, e.max_mis_err, e.max_bias_err,
              e.max_scale_sigma, e.max_cross_sigma, e.max_mis_sigma, e.max_bias_sigma,
              r.chi2_per_dof(), r.iterations);
}

}  // namespace
}  // namespace gyroless::calibration
