// Acceptance tests of the spin-table calibration on simulated recordings with the paper's error
// levels (3 % scale factor, 1 % cross-axis, 20 mg bias, 50 mg noise): docs/calibration.md,
// "Acceptance".
#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/simulate.hpp"
#include "fit_support.hpp"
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

using namespace test;  // NOLINT: the helpers of fit_support.hpp

TEST(Fit, CandumpRecordingRecoversTheTruthWithinItsSigma) {
  // Full path: simulated candump text -> intake -> statistics -> Ceres -> covariance.
  const TestPlan plan = make_plan(kLight ? 2.0 : 6.0);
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
  // Every normalised error within 4.5 sigma (84 parameters: P(any beyond) ~ 6e-4).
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
    // The reported 1 sigma puts 3 sigma inside the limits, and the actual errors of
    // every parameter are inside them.
    EXPECT_LE(e.max_scale_sigma, kScaleLimit / 3.0);
    EXPECT_LE(e.max_cross_sigma, kAngleLimit / 3.0);
    EXPECT_LE(e.max_mis_sigma, kAngleLimit / 3.0);
    EXPECT_LE(e.max_bias_sigma, kBiasLimit / 3.0);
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

TEST(Fit, NormalisedErrorsHaveUnitSpreadOverSeeds) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // n normalised errors z = (estimate - truth) / sigma over several seeds. If the sigmas are
  // right, mean(z) ~ N(0, 1/n) and the sample variance s^2 has mean 1 and standard deviation
  // sqrt(2/(n-1)); both are checked at 4 sigma.
  const TestPlan plan = make_plan(2.0);
  std::vector<double> z;
  for (std::uint64_t seed = 11; seed < 17; ++seed) {
    TruthOptions to;
    to.vibration_sigma = 0.01;
    const TableTruth truth = draw_table_truth(plan, kPaper, seed, 0, to);
    TableSimOptions so;
    so.seed = seed;
    const CalibrationResult r = calibrate(plan, simulate_statistics(plan, truth, so));
    const Errors e = compare(r, truth);
    z.insert(z.end(), e.z.begin(), e.z.end());
    // The table's own parameters too: spacings, the axis tilt, every fitted rate.
    ASSERT_TRUE(r.spacing_m);
    for (int j = 0; j < 3; ++j)
      z.push_back(((*r.spacing_m)[j] - plan.geometry.spacing_m[j]) / r.spacing_sigma_m[j]);
    for (const TiltFit& t : r.tilts)
      if (t.fitted) z.push_back((t.tilt_rad - t.planned_rad) / t.sigma_rad);
    for (std::size_t k = 0; k < r.segments.size(); ++k)
      if (r.segments[k].rate_fitted)
        z.push_back((r.segments[k].rate_radps - plan.segments[k].rate_radps) /
                    r.segments[k].rate_sigma_radps);
  }
  const auto n = static_cast<double>(z.size());
  double mean = 0.0;
  for (const double v : z) mean += v;
  mean /= n;
  double var = 0.0;
  for (const double v : z) var += (v - mean) * (v - mean);
  var /= n - 1.0;
  std::printf("%zu normalised errors: mean %.3f, variance %.3f\n", z.size(), mean, var);
  EXPECT_LT(std::abs(mean), 4.0 / std::sqrt(n));
  EXPECT_NEAR(var, 1.0, 4.0 * std::sqrt(2.0 / (n - 1.0)));
}

TEST(Fit, OneMountIsUnobservableAndSaysWhichMountToAdd) {
  const TestPlan plan = make_plan(0.5, 1, 1);
  const TableTruth truth = draw_table_truth(plan, kPaper, 3, 0);
  TableSimOptions so;
  try {
    calibrate(plan, simulate_statistics(plan, truth, so));
    FAIL() << "a one-mount plan must not calibrate";
  } catch (const CalibrationError& e) {
    EXPECT_EQ(e.kind(), CalibrationError::Kind::kUnobservable);
    const std::string w = e.what();
    EXPECT_NE(w.find("sensitivity S[xx]"), std::string::npos) << w;  // the x column
    EXPECT_NE(w.find("cluster x axis across the table axis"), std::string::npos) << w;
  }
}

TEST(Fit, VerticalAxisIsUnobservable) {
  const TestPlan plan = make_plan(0.5, 1, 3, 0.0);
  const TableTruth truth = draw_table_truth(plan, kPaper, 3, 0);
  try {
    calibrate(plan, simulate_statistics(plan, truth, TableSimOptions{}));
    FAIL() << "a vertical table axis must not calibrate";
  } catch (const CalibrationError& e) {
    EXPECT_EQ(e.kind(), CalibrationError::Kind::kUnobservable);
    EXPECT_NE(std::string(e.what()).find("tilt the table axis"), std::string::npos) << e.what();
  }
}

TEST(Fit, StaticOnlyPlanCannotSeeTheVibrationOrTheOffsets) {
  const TestPlan plan = make_plan(0.5, 1, 3, kPi / 2.0, {});
  const TableTruth truth = draw_table_truth(plan, kPaper, 3, 0);
  try {
    calibrate(plan, simulate_statistics(plan, truth, TableSimOptions{}));
    FAIL() << "a plan without rotation must not calibrate";
  } catch (const CalibrationError& e) {
    EXPECT_EQ(e.kind(), CalibrationError::Kind::kUnobservable);
    const std::string w = e.what();
    EXPECT_NE(w.find("vibration amplitude x frequency"), std::string::npos) << w;
    EXPECT_NE(w.find("add rotating segments"), std::string::npos) << w;
  }
}

struct RateRms {
  Vec3 rms{Vec3::Zero()};
  int used{0};
};

RateRms run_gls(const sim::SimulatedRun& run, const ClusterGeometry& geometry,
                const SensorUncertainty& u, const ClusterCalibration* cal) {
  EstimatorOptions o;
  o.sensor = u;
  auto est = make_estimator(Method::kGLS, geometry, o);
  RateRms out;
  Vec3 hint = Vec3::Zero();
  bool have_hint = false;
  for (std::size_t k = 0; k < run.truth.size(); ++k) {
    ClusterSample s;
    s.t = run.truth[k].t;
    s.y = run.samples[k][0];
    if (cal) cal->correct(s.y);
    s.phase_rad = geometry.phase_at(s.t);
    const Estimate e = est->update(s, have_hint ? &hint : nullptr);
    if (!e.usable()) continue;
    hint = e.w;
    have_hint = true;
    out.rms += (e.w - run.truth[k].w_b).cwiseAbs2();
    ++out.used;
  }
  out.rms = (out.rms / std::max(out.used, 1)).cwiseSqrt();
  return out;
}

TEST(Fit, RocketRatesAfterCalibrationMatchErrorFreeSensors) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // The same sensors (the same draws of sim's error model) on the table and on the rocket.
  const std::vector<sim::SimCluster> clusters = sim::figure2_layout(1);
  const std::uint64_t seed = 5;
  StandardPlanOptions po;
  po.cluster_id = clusters[0].id;
  po.segment_s = 4.0;
  TestPlan plan = parse_plan_text(format_plan(standard_plan(po)), "plan.toml");
  plan.geometry = clusters[0].geometry;
  const TableTruth truth = draw_table_truth(plan, kPaper, seed, 0);
  TableSimOptions so;
  so.seed = seed;
  const CalibrationResult r = calibrate(plan, simulate_statistics(plan, truth, so));
  const ClusterCalibration cal = to_cluster_calibration(r, "", "");

  const sim::RocketTrajectory traj(sim::RocketParams{}, sim::LaunchConditions{}, 0.25);
  const auto with_errors = sim::simulate(traj, clusters, kPaper, seed, 0, 2000.0, 0.25);
  for (std::size_t i = 0; i < kSensors; ++i)  // the rocket flies the calibrated sensors
    ASSERT_TRUE(with_errors.errors[0].sensors[i].scale.isApprox(truth.sensitivity[i]));
  const sim::ErrorModel clean_model = sim::ErrorModel::with(
      sim::ErrorSwitches::only(sim::ErrorSource::kNoise).with(sim::ErrorSource::kQuantization));
  const auto clean = sim::simulate(traj, clusters, clean_model, seed, 0, 2000.0, 0.25);

  const ClusterGeometry& g = clusters[0].geometry;
  const RateRms free = run_gls(clean, g, sim::assumed_uncertainty(clean_model), nullptr);
  const RateRms raw = run_gls(with_errors, g, sim::assumed_uncertainty(kPaper), nullptr);
  const RateRms calibrated =
      run_gls(with_errors, cal.corrected_geometry(g),
              cal.residual_uncertainty(sim::assumed_uncertainty(kPaper)), &cal);
  std::printf("rate RMS (rad/s) p q r: error-free %.4f %.4f %.4f | uncalibrated %.4f %.4f %.4f "
              "| calibrated %.4f %.4f %.4f\n",
              free.rms.x(), free.rms.y(), free.rms.z(), raw.rms.x(), raw.rms.y(), raw.rms.z(),
              calibrated.rms.x(), calibrated.rms.y(), calibrated.rms.z());
  ASSERT_GT(calibrated.used, 400);
  for (int a = 0; a < 3; ++a) EXPECT_LE(calibrated.rms[a], 1.5 * free.rms[a]) << "axis " << a;
  EXPECT_GE(raw.rms.y(), 10.0 * calibrated.rms.y());
  EXPECT_GE(raw.rms.z(), 10.0 * calibrated.rms.z());
}

}  // namespace
}  // namespace gyroless::calibration
