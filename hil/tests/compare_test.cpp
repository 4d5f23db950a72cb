// gyroless-hil compare: statistics with known answers. The strict CSV reader, acceptance and the
// report are compare_input_test.cpp, the command's files and exit codes compare_command_test.cpp.
#include "compare_test_support.hpp"

#include "gyroless/hil/compare.hpp"
#include "gyroless/hil/csv_table.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

namespace gyroless::hil {
namespace {

namespace fs = std::filesystem;
using namespace compare_test;

TEST(CompareStats, ConstantOffsetGivesRmsAndBiasEqualToIt) {
  const std::vector<double> offset = {0.1, -0.2, 0.3, -5.0, 2.5, 1e-3};
  const std::string truth = truth_csv(200, 0.0, 0.0005, linear);
  std::string rates = kRatesHeader;
  for (int k = 0; k < 200; ++k) {
    const double t = k * 0.0005;
    std::vector<double> v = linear(t);
    for (std::size_t i = 0; i < 6; ++i) v[i] += offset[i];
    for (int i = 0; i < 6; ++i) v.push_back(1.0);  // sigma
    v.insert(v.end(), {2.0, 0.0, 0.0});              // clusters, quality, flags
    rates += row(t, v);
  }
  const Outcome run = compare_text(truth, rates);
  ASSERT_TRUE(run.errors.empty()) << run.errors.front();
  const CompareResult& r = run.result;
  EXPECT_FALSE(r.fatal);
  EXPECT_EQ(r.truth.rows, 200u);
  EXPECT_EQ(r.rates.rows, 200u);
  EXPECT_EQ(r.matched, 200u);
  EXPECT_EQ(r.quality[0], 200u);
  EXPECT_TRUE(r.has_sigma);
  EXPECT_TRUE(r.has_quality);
  for (std::size_t i = 0; i < kAxes; ++i) {
    const AxisStats& s = r.axes[i];
    const double tol = 1e-12 * (1.0 + 100.0);
    EXPECT_EQ(s.count, 200u) << kAxisNames[i];
    EXPECT_NEAR(s.rms(), std::abs(offset[i]), tol) << kAxisNames[i];
    EXPECT_NEAR(s.bias(), offset[i], tol) << kAxisNames[i];
    EXPECT_NEAR(s.mae(), std::abs(offset[i]), tol) << kAxisNames[i];
    EXPECT_NEAR(s.max_abs, std::abs(offset[i]), tol) << kAxisNames[i];
  }
  EXPECT_EQ(compare_exit_code(r, {}), kExitOk);
}

TEST(CompareStats, CountsSensorIsolatedEstimates) {
  // Bit 11 of flags (sensor-isolated) on the rows of [0.01, 0.02); other bits do not count.
  const std::string truth = truth_csv(51, 0.0, 0.001, linear);
  std::string rates =
      "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,"
      "clusters,quality,flags\n";
  for (int k = 0; k < 50; ++k) {
    const double t = 0.001 * k;
    std::vector<double> v = linear(t);
    for (int i = 0; i < 6; ++i) v.push_back(1.0);
    const double flags = (k >= 10 && k < 20) ? 2048.0 + 1024.0 : (k == 30 ? 1024.0 : 0.0);
    v.insert(v.end(), {1.0, flags != 0.0 ? 1.0 : 0.0, flags});
    rates += row(t, v);
  }
  const Outcome run = compare_text(truth, rates);
  ASSERT_TRUE(run.errors.empty()) << run.errors.front();
  const CompareResult& r = run.result;
  EXPECT_TRUE(r.has_flags);
  EXPECT_EQ(r.sensor_isolated.count, 10u);
  EXPECT_DOUBLE_EQ(r.sensor_isolated.t_first, 0.010);
  EXPECT_DOUBLE_EQ(r.sensor_isolated.t_last, 0.019);
  EXPECT_EQ(r.axes[0].count, 50u);  // isolated estimates stay in the statistics
  EXPECT_NE(format_report(r, {}, {}).find("**10 estimates (20 %) carry `sensor-isolated`**"),
            std::string::npos)
      << format_report(r, {}, {});
  EXPECT_NE(format_json(r, {}, {}).find("\"sensor_isolated\": {\"count\": 10"), std::string::npos);
}

TEST(CompareStats, InterpolationIsExactForLinearTruth) {
  // Coarse truth every 10 ms; estimates every 0.7 ms hold the exact linear values.
  const std::string truth = truth_csv(11, -0.05, 0.01, linear);
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  int n = 0;
  for (double t = -0.05; t <= 0.05 + 1e-12; t += 0.0007, ++n) rates += row(t, linear(t));
  const Outcome run = compare_text(truth, rates);
  ASSERT_TRUE(run.errors.empty()) << run.errors.front();
  const CompareResult& r = run.result;
  EXPECT_EQ(r.matched, static_cast<std::uint64_t>(n));
  EXPECT_FALSE(r.has_sigma);
  EXPECT_FALSE(r.has_quality);
  for (std::size_t i = 0; i < kAxes; ++i) {
    EXPECT_EQ(r.axes[i].count, static_cast<std::uint64_t>(n));
    EXPECT_LT(r.axes[i].max_abs, 1e-12) << kAxisNames[i];
    EXPECT_EQ(r.axes[i].sigma_count, 0u);
    EXPECT_TRUE(std::isnan(r.axes[i].coverage(1)));
  }
}

TEST(CompareStats, MaxErrorAndItsTime) {
  const std::string truth = truth_csv(5, 0.0, 0.001, ones);
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  const double p[] = {1.1, 0.5, 1.5, 1.0, 2.0};  // |err| 0.1, 0.5, 0.5, 0, 1
  for (int k = 0; k < 5; ++k) rates += row(k * 0.001, {p[k], 1, 1, 1, 1, 1});
  const CompareResult r = compare_text(truth, rates).result;
  EXPECT_DOUBLE_EQ(r.axes[0].max_abs, 1.0);
  EXPECT_DOUBLE_EQ(r.axes[0].max_abs_t, 0.004);
  EXPECT_NEAR(r.axes[0].bias(), (0.1 - 0.5 + 0.5 + 0.0 + 1.0) / 5, 1e-15);
  EXPECT_NEAR(r.axes[0].mae(), (0.1 + 0.5 + 0.5 + 0.0 + 1.0) / 5, 1e-15);
  EXPECT_NEAR(r.axes[0].rms(), std::sqrt((0.01 + 0.25 + 0.25 + 0.0 + 1.0) / 5), 1e-15);
  EXPECT_EQ(r.axes[1].max_abs, 0.0);
  EXPECT_EQ(r.axes[1].max_abs_t, 0.0);  // the first of equal maxima
}

TEST(CompareStats, SignErrorsOnlyWhereTheTruthsSignIsClear) {
  // Truth p: +2, +2, +0.5, -2, 0.0005 (below the 1e-3 floor); sigma 0.5 -> threshold 1.5.
  const double truth_p[] = {2.0, 2.0, 0.5, -2.0, 0.0005};
  const double est_p[] = {-1.0, 1.0, -0.5, 3.0, -1.0};
  std::string truth = kTruthHeader;
  std::string rates = kRatesHeader;
  for (int k = 0; k < 5; ++k) {
    const double t = k * 0.01;
    truth += row(t, {truth_p[k], 1, 1, 1, 1, 1});
    rates += row(t, {est_p[k], 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1, 0, 0});
  }
  const CompareResult r = compare_text(truth, rates).result;
  EXPECT_EQ(r.axes[0].sign_checked, 3u);  // rows 0, 1, 3
  EXPECT_EQ(r.axes[0].sign_errors, 2u);   // rows 0 and 3; row 2 is within 3 sigma of zero
  // Without sigma only the floor applies.
  std::string plain = "t,p,q,r,pdot,qdot,rdot\n";
  for (int k = 0; k < 5; ++k) plain += row(k * 0.01, {est_p[k], 1, 1, 1, 1, 1});
  const CompareResult f = compare_text(truth, plain).result;
  EXPECT_EQ(f.axes[0].sign_checked, 4u);  // all but the 0.0005 row
  EXPECT_EQ(f.axes[0].sign_errors, 3u);   // rows 0, 2, 3
  CompareSettings big_floor;
  big_floor.sign_floor = 1.0;
  const CompareResult g = compare_text(truth, plain, big_floor).result;
  EXPECT_EQ(g.axes[0].sign_checked, 3u);
  EXPECT_EQ(g.axes[0].sign_errors, 2u);
}

TEST(CompareStats, CoverageCountsErrorsWithinOneTwoThreeSigma) {
  // Errors of 0.5, 1.5, 2.5, 3.5 sigma (sigma 0.25) and one exactly at 1 sigma.
  const double k_sigma[] = {0.5, 1.5, 2.5, 3.5, 1.0};
  std::string truth = kTruthHeader;
  std::string rates = kRatesHeader;
  for (int k = 0; k < 5; ++k) {
    const double t = k * 0.01;
    truth += row(t, {0, 0, 0, 0, 0, 0});
    const double e = k_sigma[k] * 0.25;  // exact in binary
    rates += row(t, {e, -e, e, 0, 0, 0, 0.25, 0.25, 0.25, 1, 1, 1, 1, 0, 0});
  }
  const CompareResult r = compare_text(truth, rates).result;
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(r.axes[i].sigma_count, 5u);
    EXPECT_DOUBLE_EQ(r.axes[i].coverage(1), 2.0 / 5);
    EXPECT_DOUBLE_EQ(r.axes[i].coverage(2), 3.0 / 5);
    EXPECT_DOUBLE_EQ(r.axes[i].coverage(3), 4.0 / 5);
  }
  EXPECT_DOUBLE_EQ(r.axes[3].coverage(1), 1.0);
}

TEST(CompareStats, InvalidRowsAreCountedButExcluded) {
  std::string truth = truth_csv(4, 0.0, 0.001, ones);
  std::string rates = kRatesHeader;
  rates += "0.000000000,1.5,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";
  rates += "0.001000000,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,0,2,384\n";
  rates += "0.002000000,2,1,1,1,1,1,1,1,1,1,1,1,1,1,256\n";  // degraded: used
  rates += "0.003000000,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,0,2,384\n";
  const Outcome run = compare_text(truth, rates);
  ASSERT_TRUE(run.errors.empty()) << run.errors.front();
  const CompareResult& r = run.result;
  EXPECT_EQ(r.quality[0], 1u);
  EXPECT_EQ(r.quality[1], 1u);
  EXPECT_EQ(r.quality[2], 2u);
  EXPECT_EQ(r.matched, 4u);
  EXPECT_EQ(r.axes[0].count, 2u);
  EXPECT_DOUBLE_EQ(r.axes[0].bias(), 0.75);
  ASSERT_EQ(r.windows.size(), 1u);
  EXPECT_EQ(r.windows[0].rows, 4u);
  EXPECT_EQ(r.windows[0].invalid, 2u);
  EXPECT_EQ(r.windows[0].count, 2u);
  // Without a quality column, a nan row is invalid.
  std::string plain = "t,p,q,r,pdot,qdot,rdot\n0,1,1,1,1,1,1\n0.001,nan,nan,nan,nan,nan,nan\n";
  const CompareResult p = compare_text(truth, plain).result;
  EXPECT_EQ(p.quality[0], 1u);
  EXPECT_EQ(p.quality[2], 1u);
  EXPECT_EQ(p.axes[0].count, 1u);
}

TEST(CompareStats, EstimatesOutsideTheTruthSpanAreExcluded) {
  const std::string truth = truth_csv(3, 0.01, 0.01, linear);  // 0.01 .. 0.03
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  for (const double t : {0.0, 0.005, 0.01, 0.02, 0.03 + 4e-10, 0.031, 0.04})
    rates += row(t, linear(t));
  const Outcome run = compare_text(truth, rates);
  ASSERT_TRUE(run.errors.empty());
  const CompareResult& r = run.result;
  EXPECT_EQ(r.before.count, 2u);
  EXPECT_DOUBLE_EQ(r.before.t_first, 0.0);
  EXPECT_DOUBLE_EQ(r.before.t_last, 0.005);
  EXPECT_EQ(r.after.count, 2u);  // 0.03 + 4e-10 is within the 1 ns tolerance
  EXPECT_DOUBLE_EQ(r.after.t_first, 0.031);
  EXPECT_EQ(r.matched, 3u);
  EXPECT_EQ(r.axes[0].count, 3u);
  EXPECT_LT(r.axes[0].max_abs, 1e-8);
  // No truth rows at all: every estimate is outside.
  const CompareResult e = compare_text(kTruthHeader, rates).result;
  EXPECT_EQ(e.after.count, 7u);
  EXPECT_EQ(e.matched, 0u);
  EXPECT_TRUE(std::isnan(e.axes[0].rms()));
}

TEST(CompareStats, WindowRmsWithBoundariesAtMultiplesOfTheWidth) {
  const std::string truth = truth_csv(11, 0.0, 0.01, zeros);
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  // Window 0 [0, 0.05): errors 1; window 1 [0.05, 0.1): errors 2; window 2: error 3.
  for (int k = 0; k <= 10; ++k) {
    const double t = k * 0.01;
    const double e = t < 0.05 - 1e-12 ? 1.0 : (t < 0.1 - 1e-12 ? 2.0 : 3.0);
    rates += row(t, {e, -e, e, e, e, e});
  }
  const CompareResult r = compare_text(truth, rates).result;
  ASSERT_EQ(r.windows.size(), 3u);
  EXPECT_EQ(r.windows[0].index, 0);
  EXPECT_EQ(r.windows[0].rows, 5u);
  EXPECT_DOUBLE_EQ(r.windows[0].rms(1), 1.0);
  EXPECT_EQ(r.windows[1].index, 1);
  EXPECT_EQ(r.windows[1].rows, 5u);  // 0.05 .. 0.09
  EXPECT_DOUBLE_EQ(r.windows[1].rms(0), 2.0);
  EXPECT_EQ(r.windows[2].index, 2);  // 0.1 (0.1/0.05 rounds to exactly 2)
  EXPECT_EQ(r.windows[2].rows, 1u);

  const std::string at_015 = "t,p,q,r,pdot,qdot,rdot\n" + row(0.15, zeros(0.15));
  const CompareResult f = compare_text(truth_csv(21, 0.0, 0.01, zeros), at_015).result;
  ASSERT_EQ(f.windows.size(), 1u);
  EXPECT_EQ(f.windows[0].index, 3);  // 0.15 / 0.05 = 2.9999999999999996 counts as 3
}

TEST(CompareStats, HeaderOnlyEstimatesAndAbsurdTimes) {
  const CompareResult empty = compare_text(truth_csv(3, 0.0, 0.001, ones), kRatesHeader).result;
  EXPECT_FALSE(empty.fatal);
  EXPECT_TRUE(empty.has_sigma);  // known from the header alone
  EXPECT_TRUE(empty.has_quality);
  EXPECT_EQ(empty.rates.rows, 0u);
  EXPECT_EQ(empty.truth.rows, 3u);
  EXPECT_TRUE(empty.windows.empty());
  // Times far beyond any window index still work (and are compared: the truth spans them).
  const std::string truth = std::string(kTruthHeader) + row(-1e300, ones(0)) + row(1e300, ones(0));
  const std::string rates = "t,p,q,r,pdot,qdot,rdot\n" + row(-1e299, ones(0)) + row(1e299, ones(0));
  const CompareResult far = compare_text(truth, rates).result;
  EXPECT_EQ(far.matched, 2u);
  EXPECT_EQ(far.axes[0].max_abs, 0.0);
  EXPECT_EQ(far.windows.size(), 2u);
}

}  // namespace
}  // namespace gyroless::hil
