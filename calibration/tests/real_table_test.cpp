// A table that is not the plan (docs/calibration.md, "Acceptance", real-table conditions): rates
// off the plan with no encoder, an F0 that is not symmetric, a lever arm that is not as drawn.
// Each fit either meets the limits with honest sigmas or says, by name, what is wrong.
#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/simulate.hpp"
#include "fit_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace gyroless::calibration {
namespace {

using namespace test;  // NOLINT: the helpers of fit_support.hpp

/// Fits a simulated recording the way gyroless-cal does: statistics at the plan's rates, rebuilt
/// at the fitted rates.
CalibrationResult fit(const TestPlan& plan, const TableTruth& truth, const TableSimOptions& so,
                      const SolveOptions& opt = {}) {
  const StatisticsAtRates source = simulated_statistics_source(plan, truth, so);
  std::vector<double> rates;
  for (const PlanSegment& ps : plan.segments) rates.push_back(ps.rate_radps);
  return calibrate(plan, source(rates), opt, source);
}

void expect_within_limits(const Errors& e, const char* what) {
  EXPECT_LE(e.max_scale_err, kScaleLimit) << what;
  EXPECT_LE(e.max_cross_err, kAngleLimit) << what;
  EXPECT_LE(e.max_mis_err, kAngleLimit) << what;
  EXPECT_LE(e.max_bias_err, kBiasLimit) << what;
  // 87 normalised errors: P(any beyond 4.5 sigma) ~ 6e-4 when the sigmas are right.
  EXPECT_LT(e.max_abs_z, 4.5) << what;
}

bool any_warning_has(const CalibrationResult& r, const std::string& needle) {
  for (const std::string& w : r.warnings)
    if (w.find(needle) != std::string::npos) return true;
  return false;
}

TEST(RealTable, RatesOffThePlanAreFittedFromGravityTurningInTheClusterFrame) {
  // No encoder; the table turns at plan x (1 + error). Before the rates were fitted, +0.1 %
  // gave a scale error of 1e-3 and normalised errors of 10 with chi2/dof 1.006 and no warning.
  const TestPlan plan = make_plan(kLight ? 2.0 : 6.0);
  const std::vector<double> errors = kLight ? std::vector<double>{0.02}
                                            : std::vector<double>{0.001, -0.005, 0.02};
  for (const double err : errors) {
    TruthOptions to;
    to.vibration_sigma = 0.01;
    const TableTruth truth = draw_table_truth(plan, kPaper, 21, 0, to);
    TableSimOptions so;
    so.seed = 21;
    so.rate_error = err;
    const CalibrationResult r = fit(plan, truth, so);
    const std::string what = "rate error " + std::to_string(err);
    EXPECT_EQ(r.termination, "CONVERGENCE") << what;
    // Every rotating segment's rate is fitted, within 4 sigma of the truth (12 segments:
    // P(any beyond) ~ 8e-4), and its sigma is far below the error it corrects.
    int fitted = 0;
    double max_rate_z = 0.0;
    for (std::size_t s = 0; s < plan.segments.size(); ++s) {
      const SegmentFit& f = r.segments[s];
      if (plan.segments[s].is_static()) {
        EXPECT_FALSE(f.rate_fitted);
        EXPECT_EQ(f.rate_radps, 0.0);
        continue;
      }
      ASSERT_TRUE(f.rate_fitted) << what << " segment " << s;
      ++fitted;
      const double truth_rate = plan.segments[s].rate_radps * (1.0 + err);
      const double z = (f.rate_radps - truth_rate) / f.rate_sigma_radps;
      max_rate_z = std::max(max_rate_z, std::abs(z));
      EXPECT_LT(std::abs(z), 4.0) << what << " segment " << s;
      EXPECT_DOUBLE_EQ(f.planned_rate_radps, plan.segments[s].rate_radps);
    }
    EXPECT_EQ(fitted, 12);
    if (std::abs(err) > 0.001) {
      EXPECT_GE(r.passes, 2) << what;  // the statistics were rebuilt at the fitted rates
    }
    const Errors e = compare(r, truth);
    if (kLight) {
      EXPECT_LT(e.max_abs_z, 4.5) << what;
    } else {
      expect_within_limits(e, what.c_str());
    }
    // The model check passes once the rates are right; 2 % off the plan is named.
    EXPECT_TRUE(r.model.failures.empty()) << what << ": " << r.model.failures.front();
    EXPECT_EQ(any_warning_has(r, "the plan says"), std::abs(err) > 0.01) << what;
    std::printf("rate error %+.3f: max |z| %.2f, rates max |z| %.2f, scale %.2e, mis %.2e, "
                "bias %.2e, %d passes, harmonic chi2/dof %.3f\n", err, e.max_abs_z, max_rate_z,
                e.max_scale_err, e.max_mis_err, e.max_bias_err, r.passes, r.model.ratio());
  }
}

TEST(RealTable, AnF0ThatIsNotSymmetricIsFittedAsAFull3x3) {
  // The nominal lever arms fix the cluster frame: F0's misalignment is a parameter like the
  // others' (it used to be held symmetric, and 16.6 mrad gave scale 6e-3 and bias 7 mg).
  const TestPlan plan = make_plan(kLight ? 2.0 : 6.0);
  TruthOptions to;
  to.vibration_sigma = 0.01;
  to.f0_misalignment_rad = Vec3(0.012, -0.016, 0.010);
  const TableTruth truth = draw_table_truth(plan, kPaper, 5, 0, to);
  TableSimOptions so;
  so.seed = 5;
  const CalibrationResult r = fit(plan, truth, so);
  const Errors e = compare(r, truth);
  const Vec3 mis_truth = vee(truth.sensitivity[0]);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(r.sensors[0].misalignment_rad[a], mis_truth[a],
                4.5 * r.sensors[0].misalignment_sigma_rad[a]);
    EXPECT_GT(r.sensors[0].misalignment_sigma_rad[a], 0.0);
  }
  if (!kLight) expect_within_limits(e, "F0 misaligned");
  EXPECT_TRUE(r.model.failures.empty()) << r.model.failures.front();
  std::printf("F0 misaligned: max |z| %.2f, scale %.2e, mis %.2e (F0 sigma %.2e), bias %.2e\n",
              e.max_abs_z, e.max_scale_err, e.max_mis_err, r.sensors[0].misalignment_sigma_rad.x(),
              e.max_bias_err);
}

TEST(RealTable, ALeverArmNotAsDrawnIsNeverSilent) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // F1 sits 1 mm further out than the plan's geometry says. The fit may absorb it within the
  // limits; if it does not, a model-check warning names F1.
  const TestPlan plan = make_plan(6.0);
  TruthOptions to;
  to.spacing_error_m = Vec3(0.001, 0.0, 0.0);
  const TableTruth truth = draw_table_truth(plan, kPaper, 9, 0, to);
  TableSimOptions so;
  so.seed = 9;
  const CalibrationResult r = fit(plan, truth, so);
  const Errors e = compare(r, truth);
  const bool within = e.max_scale_err <= kScaleLimit && e.max_cross_err <= kAngleLimit &&
                      e.max_mis_err <= kAngleLimit && e.max_bias_err <= kBiasLimit;
  std::printf("F1 1 mm out: %s; scale %.2e, mis %.2e, bias %.2e; harmonic chi2/dof %.3f, %zu "
              "failing tests%s%s\n", within ? "within the limits" : "out of the limits",
              e.max_scale_err, e.max_mis_err, e.max_bias_err, r.model.ratio(),
              r.model.failures.size(), r.model.failures.empty() ? "" : ", worst: ",
              r.model.failures.empty() ? "" : r.model.failures.front().c_str());
  if (!within) {
    ASSERT_FALSE(r.model.failures.empty()) << "an out-of-limit fit without a warning";
    EXPECT_TRUE(any_warning_has(r, "F1")) << "the warning does not name F1";
  }
  // The spacings are parameters: the true ones are recovered within their sigma.
  const Vec3 d_true = *truth.spacing_m;
  ASSERT_TRUE(r.spacing_m);
  for (int j = 0; j < 3; ++j) {
    EXPECT_GT(r.spacing_sigma_m[j], 0.0);
    EXPECT_LT(r.spacing_sigma_m[j], 2e-4);  // 0.2 mm: far below the 1 mm it must find
    EXPECT_NEAR((*r.spacing_m)[j], d_true[j], 4.5 * r.spacing_sigma_m[j]) << "D_" << j;
  }
  std::printf("D fitted - true (mm): %.4f %.4f %.4f, sigma %.4f %.4f %.4f\n",
              1e3 * (r.spacing_m->x() - d_true.x()), 1e3 * (r.spacing_m->y() - d_true.y()),
              1e3 * (r.spacing_m->z() - d_true.z()), 1e3 * r.spacing_sigma_m.x(),
              1e3 * r.spacing_sigma_m.y(), 1e3 * r.spacing_sigma_m.z());
}

TEST(RealTable, ATableAxisOffItsPlannedTiltIsNeverSilent) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // The table's axis is 0.5 deg further from the vertical than the plan says: within the
  // limits, or a model-check warning.
  const TestPlan plan = make_plan(6.0);
  TestPlan table = plan;
  for (PlanSegment& ps : table.segments) ps.tilt_rad += 0.5 * kPi / 180.0;
  const TableTruth truth = draw_table_truth(plan, kPaper, 13, 0);
  TableSimOptions so;
  so.seed = 13;
  const StatisticsAtRates source = simulated_statistics_source(table, truth, so);
  std::vector<double> rates;
  for (const PlanSegment& ps : plan.segments) rates.push_back(ps.rate_radps);
  const CalibrationResult r = calibrate(plan, source(rates), {}, source);
  const Errors e = compare(r, truth);
  const bool within = e.max_scale_err <= kScaleLimit && e.max_cross_err <= kAngleLimit &&
                      e.max_mis_err <= kAngleLimit && e.max_bias_err <= kBiasLimit;
  std::printf("axis 0.5 deg off its tilt: %s; scale %.2e, cross %.2e, mis %.2e, bias %.2e; "
              "harmonic chi2/dof %.3f, %zu failing tests\n",
              within ? "within the limits" : "out of the limits", e.max_scale_err,
              e.max_cross_err, e.max_mis_err, e.max_bias_err, r.model.ratio(),
              r.model.failures.size());
  if (!within) {
    EXPECT_FALSE(r.model.failures.empty()) << "an out-of-limit fit without a warning";
  }
}

TEST(RealTable, TheModelCheckHoldsItsLevelOnACorrectModel) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // Over seeds, no test fails (level 1e-3 per fit, Bonferroni) and the harmonic chi2/dof is
  // 1 within 5 of its sampling sigma sqrt(2/dof).
  const TestPlan plan = make_plan(2.0);
  for (std::uint64_t seed = 31; seed < 35; ++seed) {
    const TableTruth truth = draw_table_truth(plan, kPaper, seed, 0);
    TableSimOptions so;
    so.seed = seed;
    const CalibrationResult r = fit(plan, truth, so);
    EXPECT_TRUE(r.model.failures.empty()) << "seed " << seed << ": " << r.model.failures.front();
    EXPECT_NEAR(r.model.ratio(), 1.0, 5.0 * std::sqrt(2.0 / r.model.harmonic_dof)) << seed;
    EXPECT_NEAR(r.model.noise_ratio, 1.0, 0.02) << seed;
    EXPECT_GT(r.model.p_value, 1e-4) << seed;
  }
}

TEST(RealTable, NormalisedErrorsHaveUnitSpreadOnATableThatIsNotThePlan) {
  if (kLight) GTEST_SKIP() << "heavy: not under the sanitizer build";
  // Rates 0.5 % slow, F0 misaligned by 10-20 mrad, F2 0.5 mm out, vibration factors 1 %: over
  // seeds the normalised errors of every sensor, table and rate parameter have mean 0 (4 sigma)
  // and a variance in the 0.8 ... 1.25.
  const TestPlan plan = make_plan(2.0);
  std::vector<double> z;
  for (std::uint64_t seed = 41; seed < 46; ++seed) {
    TruthOptions to;
    to.vibration_sigma = 0.01;
    to.f0_misalignment_rad = Vec3(0.010, -0.015, 0.020);
    to.spacing_error_m = Vec3(0.0, 0.0005, 0.0);
    const TableTruth truth = draw_table_truth(plan, kPaper, seed, 0, to);
    TableSimOptions so;
    so.seed = seed;
    so.rate_error = -0.005;
    const CalibrationResult r = fit(plan, truth, so);
    const Errors e = compare(r, truth);
    z.insert(z.end(), e.z.begin(), e.z.end());
    ASSERT_TRUE(r.spacing_m);
    for (int j = 0; j < 3; ++j)
      z.push_back(((*r.spacing_m)[j] - (*truth.spacing_m)[j]) / r.spacing_sigma_m[j]);
    for (std::size_t k = 0; k < r.segments.size(); ++k)
      if (r.segments[k].rate_fitted)
        z.push_back((r.segments[k].rate_radps - 0.995 * plan.segments[k].rate_radps) /
                    r.segments[k].rate_sigma_radps);
  }
  const auto n = static_cast<double>(z.size());
  double mean = 0.0;
  for (const double v : z) mean += v;
  mean /= n;
  double var = 0.0;
  for (const double v : z) var += (v - mean) * (v - mean);
  var /= n - 1.0;
  std::printf("%zu normalised errors on a table that is not the plan: mean %.3f, variance %.3f\n",
              z.size(), mean, var);
  EXPECT_LT(std::abs(mean), 4.0 / std::sqrt(n));
  EXPECT_GE(var, 0.8);
  EXPECT_LE(var, 1.25);
}

TEST(RealTable, AModelThatCannotFitIsAnErrorNotACalibration) {
  // The plan's segments start 0.15 s early, inside the table's ramps (angular acceleration, a
  // rate that is not constant): no parameter absorbs that. kModel (exit 65), channels named.
  const TestPlan plan = make_plan(2.0);
  const TableTruth truth = draw_table_truth(plan, kPaper, 3, 0);
  TableSimOptions so;
  so.seed = 3;
  TestPlan early = plan;
  for (PlanSegment& ps : early.segments) ps.start_s -= 0.15;
  Recording rec;
  rec.samples.resize(early.segments.size());
  rec.encoder.resize(early.segments.size());
  simulate_table(plan, truth, so, [&](const SimulatedSample& x) {
    for (std::size_t k = 0; k < early.segments.size(); ++k)
      if (x.t >= early.segments[k].start_s && x.t <= early.segments[k].end_s)
        rec.samples[k].push_back({x.t, x.y, x.phase_rad});
  });
  const StatisticsAtRates source = statistics_source(early, rec);
  std::vector<double> rates;
  for (const PlanSegment& ps : early.segments) rates.push_back(ps.rate_radps);
  try {
    (void)calibrate(early, source(rates), {}, source);
    ADD_FAILURE() << "a calibration was produced";
  } catch (const CalibrationError& e) {
    EXPECT_EQ(e.kind(), CalibrationError::Kind::kModel) << e.what();
    EXPECT_NE(std::string(e.what()).find("does not fit"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("segment"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace gyroless::calibration
