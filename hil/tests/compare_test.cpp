// gyroless-hil compare: statistics with known answers, the strict CSV reader, acceptance and
// exit codes, the report files.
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

constexpr const char* kTruthHeader = "t,p,q,r,pdot,qdot,rdot\n";
constexpr const char* kRatesHeader =
    "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,clusters,"
    "quality,flags\n";

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

/// One CSV row from t and values.
std::string row(double t, const std::vector<double>& values) {
  std::string s = num(t);
  for (const double v : values) s += "," + num(v);
  return s + "\n";
}

/// A truth file: n rows at t = t0 + k dt, values f(t).
std::string truth_csv(int n, double t0, double dt,
                      const std::function<std::vector<double>(double)>& f) {
  std::string s = kTruthHeader;
  for (int k = 0; k < n; ++k) {
    const double t = t0 + k * dt;
    s += row(t, f(t));
  }
  return s;
}

struct Outcome {
  CompareResult result;
  std::vector<std::string> errors;
};

Outcome compare_text(const std::string& truth, const std::string& rates, CompareSettings s = {}) {
  std::istringstream ti(truth);
  std::istringstream ri(rates);
  Outcome run;
  run.result = compare_streams(ti, "truth.csv", ri, "RATES.csv", s,
                               [&run](const std::string& m) { run.errors.push_back(m); });
  return run;
}

std::vector<double> zeros(double) { return std::vector<double>(6, 0.0); }
std::vector<double> ones(double) { return std::vector<double>(6, 1.0); }

std::vector<double> linear(double t) {
  return {95.0 - 4.0 * t, 1.5 + 10.0 * t, -1.0 + 3.0 * t, -80.0, 20.0 - 7.0 * t, 0.25 * t};
}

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

// ---- bad input -------------------------------------------------------------------------------

TEST(CompareInput, BadRowsAreReportedWithLineNumbersAndSkipped) {
  std::string truth = kTruthHeader;
  truth += "0,1,1,1,1,1,1\n";            // 2
  truth += "0.001,1,1,1,1,1\n";          // 3 wrong column count
  truth += "0.001,1,1.2.3,1,1,1,1\n";    // 4 malformed
  truth += "0.001,1,1,1,1,1,1\n";        // 5
  truth += "0.0005,1,1,1,1,1,1\n";       // 6 backwards
  truth += "0.001,1,1,1,1,1,1\n";        // 7 duplicate time
  truth += "0.002,nan,1,1,1,1,1\n";      // 8 nan in the truth
  truth += "0.002,1,1,1,1,1,1\n";        // 9
  truth += "\n";                         // 10 empty line
  truth += "0.003,1,1,1,1,1,1";          // 11, no line end
  std::string rates = kRatesHeader;
  rates += "0.000000000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";        // 2
  rates += "0.001000000,1,1,1,1,1,1,1,1,1,1,1,1,2,3,0\n";        // 3 quality 3
  rates += "0.001000000,nan,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";      // 4 nan, quality 0
  rates += "0.001000000,NaN,1,1,1,1,1,1,1,1,1,1,1,2,2,0\n";      // 5 spelling
  rates += "0.001000000,1,1,1,1,1,1,1,1,1,1,1,1,2,1.0,0\n";      // 6 quality not an integer
  rates += "0.001000000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";        // 7
  rates += "0.000500000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";        // 8 backwards
  rates += "0.001000000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";        // 9 same t: allowed
  rates += "0.002000000,+1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\n";       // 10 leading +
  rates += "0.003000000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0,9\n";      // 11 too many fields
  rates += "0.003000000,1,1,1,1,1,1,1,1,1,1,1,1,2,0,0\r\n";      // 12 CRLF is fine
  const Outcome run = compare_text(truth, rates);
  // Both files are streamed: the truth is read only as far as the estimates need it.
  const std::vector<std::string> expected = {
      "RATES.csv:3: column quality: expected 0 (good), 1 (degraded) or 2 (invalid), got 3",
      "RATES.csv:4: column p: nan in a row of quality 0 (only invalid rows, quality 2, may lack "
      "a value)",
      "RATES.csv:5: column p: NaN/Inf not allowed \"NaN\"",
      "RATES.csv:6: column quality: malformed count \"1.0\" (expected an integer 0..4294967295)",
      "truth.csv:3: wrong column count: expected 7 (as in the header), got 6",
      "truth.csv:4: column q: malformed number \"1.2.3\"",
      "RATES.csv:8: column t: time going backwards: t = 0.0005 s after t = 0.001 s (line 7)",
      "RATES.csv:10: column p: malformed number \"+1\"",
      "RATES.csv:11: wrong column count: expected 16 (as in the header), got 17",
      "truth.csv:6: column t: time going backwards: t = 0.0005 s after t = 0.001 s (line 5)",
      "truth.csv:7: column t: duplicate time: t = 0.001 s already given at line 5",
      "truth.csv:8: column p: NaN/Inf not allowed \"nan\"",
      "truth.csv:10: empty line (expected 7 columns)",
  };
  ASSERT_EQ(run.errors.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(run.errors[i], expected[i]);
  const CompareResult& r = run.result;
  EXPECT_FALSE(r.fatal);
  EXPECT_EQ(r.truth.rows, 4u);  // lines 2, 5, 9, 11
  EXPECT_EQ(r.truth.bad_rows, 6u);
  EXPECT_EQ(r.rates.rows, 4u);  // lines 2, 7, 9, 12
  EXPECT_EQ(r.rates.bad_rows, 7u);
  EXPECT_EQ(r.matched, 4u);
  EXPECT_EQ(r.axes[0].count, 4u);
  EXPECT_EQ(r.axes[0].max_abs, 0.0);
  EXPECT_EQ(compare_exit_code(r, {}), kExitDataErr);
}

TEST(CompareInput, HeaderProblemsAreFatal) {
  const std::string rates = "t,p,q,r,pdot,qdot,rdot\n0,1,1,1,1,1,1\n";
  const auto fatal = [&](const std::string& truth, const std::string& r, const std::string& msg) {
    const Outcome run = compare_text(truth, r);
    EXPECT_TRUE(run.result.fatal);
    EXPECT_EQ(run.result.fatal_error, msg);
    EXPECT_EQ(compare_exit_code(run.result, {}), kExitDataErr);
  };
  fatal("", rates, "truth.csv:1: empty file: missing the header t,p,q,r,pdot,qdot,rdot");
  fatal("t,p,q,r,pdot,qdot\n", rates,
        "truth.csv:1: bad header: expected at least 7 columns (t,p,q,r,pdot,qdot,rdot), got 6");
  fatal("time,p,q,r,pdot,qdot,rdot\n", rates,
        "truth.csv:1: bad header: column 1 is \"time\", expected \"t\" (the header must start "
        "with t,p,q,r,pdot,qdot,rdot)");
  fatal(kTruthHeader, "\xEF\xBB\xBFt,p,q,r,pdot,qdot,rdot\n",
        "RATES.csv:1: bad header: the file starts with a UTF-8 byte-order mark; write it "
        "without one");
  fatal(kTruthHeader, "t,p,q,r,pdot,qdot,rdot,quality,quality\n",
        "RATES.csv:1: bad header: column 9 \"quality\" appears twice");
  // Extra, unknown columns are fine.
  const Outcome ok = compare_text("t,p,q,r,pdot,qdot,rdot,note\n0,1,1,1,1,1,1,x\n",
                              "t,p,q,r,pdot,qdot,rdot,comment,quality\n0,1,1,1,1,1,1,hi,0\n");
  EXPECT_FALSE(ok.result.fatal);
  EXPECT_TRUE(ok.errors.empty());
  EXPECT_EQ(ok.result.axes[0].count, 1u);
}

TEST(CompareInput, OverlongLineIsABadRow) {
  std::string truth = kTruthHeader;
  truth += "0,1,1,1,1,1,1\n";
  truth += std::string(kMaxCsvLine + 10, '1') + "\n";
  truth += "0.001,1,1,1,1,1,1\n";
  const Outcome run = compare_text(truth, "t,p,q,r,pdot,qdot,rdot\n0.001,1,1,1,1,1,1\n");
  ASSERT_EQ(run.errors.size(), 1u);
  EXPECT_EQ(run.errors[0], "truth.csv:3: line longer than 65536 bytes");
  EXPECT_EQ(run.result.truth.rows, 2u);
  EXPECT_EQ(run.result.axes[0].count, 1u);
}

// ---- acceptance ------------------------------------------------------------------------------

TEST(CompareAcceptance, ParsesThresholdLists) {
  const auto t = parse_thresholds("p=0.5,q=0.3,rdot=20");
  ASSERT_TRUE(t);
  ASSERT_EQ(t->size(), 3u);
  EXPECT_EQ((*t)[0].axis, 0u);
  EXPECT_EQ((*t)[0].max_rms, 0.5);
  EXPECT_EQ((*t)[2].axis, 5u);
  EXPECT_EQ((*t)[2].max_rms, 20.0);
  std::string why;
  EXPECT_FALSE(parse_thresholds("", &why));
  EXPECT_FALSE(parse_thresholds("x=1", &why));
  EXPECT_EQ(why, "unknown axis 'x' (expected p, q, r, pdot, qdot, rdot)");
  EXPECT_FALSE(parse_thresholds("p=1,p=2", &why));
  EXPECT_EQ(why, "axis 'p' given twice");
  EXPECT_FALSE(parse_thresholds("p=-1", &why));
  EXPECT_FALSE(parse_thresholds("p=abc", &why));
  EXPECT_FALSE(parse_thresholds("p=nan", &why));
  EXPECT_FALSE(parse_thresholds("p", &why));
  EXPECT_FALSE(parse_thresholds("p=1,", &why));
}

TEST(CompareAcceptance, ExceededThresholdGivesExitOne) {
  std::string truth = truth_csv(10, 0.0, 0.001, zeros);
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  for (int k = 0; k < 10; ++k) rates += row(k * 0.001, {0.2, 0.4, 0, 0, 0, 0});
  const CompareResult r = compare_text(truth, rates).result;
  const auto pass = *parse_thresholds("p=0.21,q=0.5");
  EXPECT_TRUE(check_acceptance(r, pass).empty());
  EXPECT_EQ(compare_exit_code(r, check_acceptance(r, pass)), kExitOk);
  const auto fail = *parse_thresholds("p=0.3,q=0.3");
  const auto failures = check_acceptance(r, fail);
  ASSERT_EQ(failures.size(), 1u);
  EXPECT_EQ(failures[0].axis, 1u);
  EXPECT_NEAR(failures[0].rms, 0.4, 1e-15);
  EXPECT_EQ(compare_exit_code(r, failures), kExitAcceptance);
  const std::string summary = format_summary(r, fail, failures);
  EXPECT_NE(summary.find("acceptance: FAILED: q RMS 0.4 rad/s > limit 0.3"), std::string::npos)
      << summary;
  const std::string report = format_report(r, fail, failures);
  EXPECT_NE(report.find("| q | 0.4 rad/s | 0.3 rad/s | **FAIL** |"), std::string::npos) << report;
  EXPECT_NE(report.find("| p | 0.2 rad/s | 0.3 rad/s | pass |"), std::string::npos);
  const std::string json = format_json(r, fail, failures);
  EXPECT_NE(json.find("\"failures\": [{\"axis\": \"q\", \"rms\": 0.4"), std::string::npos) << json;
  EXPECT_NE(json.find("\"passed\": false"), std::string::npos);
  EXPECT_NE(json.find("\"exit_code\": 1"), std::string::npos);
  // No usable estimate to judge by fails.
  const CompareResult none = compare_text(truth, "t,p,q,r,pdot,qdot,rdot\n").result;
  EXPECT_EQ(check_acceptance(none, pass).size(), 2u);
}

TEST(CompareFormat, ReportAndJsonHoldTheNumbers) {
  std::string truth = truth_csv(4, 0.0, 0.001, ones);
  std::string rates = kRatesHeader;
  rates += "0.000000000,1.123456,1,1,1,1,1,0.5,1,1,1,1,1,2,0,0\n";
  rates += "0.001000000,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,0,2,384\n";
  const CompareResult r = compare_text(truth, rates).result;
  const std::string md = format_report(r, {}, {});
  EXPECT_EQ(md.rfind("# Rate estimates vs truth: `RATES.csv`", 0), 0u);
  EXPECT_NE(md.find("| truth | `truth.csv` | 4 | 0 | 0 … 0.003 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| estimates | `RATES.csv` | 2 | 0 | 0 … 0.001 |"), std::string::npos);
  EXPECT_NE(md.find("| p | rad/s | 1 | 0.1235 | 0.1235 | 0.1235 | 0.1235 | 0 | 0 of 0 | 100 % | "
                    "100 % | 100 % |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| invalid (2) | 1 | 50 % |"), std::string::npos);
  EXPECT_NE(md.find("| pdot | rad/s² |"), std::string::npos);
  EXPECT_NE(md.find("| 0 | 0.05 | 2 | 1 | 0.1235 | 0 | 0 | 0 | 0 | 0 |"), std::string::npos) << md;
  EXPECT_NE(md.find("No thresholds were given"), std::string::npos);
  const std::string js = format_json(r, {}, {});
  EXPECT_NE(js.find("\"rms\": 0.12345" /* 1.123456 - 1 in doubles */), std::string::npos) << js;
  EXPECT_NE(js.find("\"quality\": {\"good\": 1, \"degraded\": 0, \"invalid\": 1}"),
            std::string::npos);
  EXPECT_NE(js.find("\"before_truth\": {\"count\": 0, \"t_first\": null, \"t_last\": null}"),
            std::string::npos);
  // Balanced braces and brackets (a cheap well-formedness check; the e2e test parses it).
  int depth = 0;
  for (const char c : js) depth += (c == '{' || c == '[') ? 1 : (c == '}' || c == ']') ? -1 : 0;
  EXPECT_EQ(depth, 0);
}

// ---- run_compare: files and exit codes ---------------------------------------------------------

struct TempDir {
  fs::path path;
  explicit TempDir(const char* name)
      : path(fs::temp_directory_path() /
             (std::string("gyroless-compare-unit-") + name + "-" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  fs::path write(const char* name, const std::string& text) const {
    std::ofstream(path / name, std::ios::binary) << text;
    return path / name;
  }
};

int run_quiet(const CompareOptions& o) {
  std::FILE* sink = std::tmpfile();
  const int rc = run_compare(o, sink);
  std::fclose(sink);
  return rc;
}

TEST(CompareCommand, ExitCodesAndAtomicOutputs) {
  const TempDir d("cmd");
  CompareOptions o;
  o.truth_path = d.write("truth.csv", truth_csv(3, 0.0, 0.001, linear)).string();
  std::string rates = "t,p,q,r,pdot,qdot,rdot\n";
  for (int k = 0; k < 3; ++k) rates += row(k * 0.001, linear(k * 0.001));
  o.rates_path = d.write("rates.csv", rates).string();
  o.report_path = (d.path / "report.md").string();
  o.json_path = (d.path / "summary.json").string();
  EXPECT_EQ(run_quiet(o), kExitOk);
  EXPECT_TRUE(fs::exists(o.report_path));
  EXPECT_TRUE(fs::exists(o.json_path));
  EXPECT_EQ(std::distance(fs::directory_iterator(d.path), fs::directory_iterator{}), 4);

  o.thresholds = *parse_thresholds("p=0");
  EXPECT_EQ(run_quiet(o), kExitOk);  // exact
  d.write("rates.csv", rates + row(0.002, {1, 1, 1, 1, 1, 1}));
  EXPECT_EQ(run_quiet(o), kExitAcceptance);
  d.write("rates.csv", rates + "0.003,x,1,1,1,1,1\n");
  EXPECT_EQ(run_quiet(o), kExitDataErr);  // the bad row outranks the (passing) acceptance
  EXPECT_TRUE(fs::exists(o.report_path));

  CompareOptions missing = o;
  missing.truth_path = (d.path / "nope.csv").string();
  fs::remove(o.report_path);
  EXPECT_EQ(run_quiet(missing), kExitNoInput);
  EXPECT_FALSE(fs::exists(o.report_path));
  missing.truth_path = d.path.string();  // a directory
  EXPECT_EQ(run_quiet(missing), kExitNoInput);

  CompareOptions unwritable = o;
  d.write("rates.csv", rates);
  unwritable.report_path = (d.path / "no-such-dir" / "report.md").string();
  EXPECT_EQ(run_quiet(unwritable), kExitCantCreate);
  unwritable.report_path = d.path.string();  // a directory: the rename fails
  EXPECT_EQ(run_quiet(unwritable), kExitCantCreate);
  for (const auto& e : fs::directory_iterator(d.path))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();

  CompareOptions bad_header = o;
  bad_header.rates_path = d.write("bad.csv", "t,p\n").string();
  fs::remove(o.report_path);
  EXPECT_EQ(run_quiet(bad_header), kExitDataErr);
  EXPECT_FALSE(fs::exists(o.report_path));  // nothing compared, nothing written
}

// A filtered stream beside its per-sample baseline: the report, JSON, summary and exit code
// carry both RMS and their ratio; the baseline's bad rows are reported and cost the exit code.
TEST(CompareCommand, BaselineSideBySide) {
  const TempDir d("baseline");
  CompareOptions o;
  o.truth_path = d.write("truth.csv", truth_csv(11, 0.0, 0.001, zeros)).string();
  std::string rates = kRatesHeader, base = kRatesHeader;
  for (int k = 0; k < 10; ++k) {
    // Errors of +-0.1 (compared) and +-0.2 (baseline) on p and pdot, alternating sign: RMS 0.1
    // and 0.2 exactly, so the ratio is 0.5; q, r, qdot, rdot exact in both (ratio undefined).
    const double s = (k % 2) ? 1.0 : -1.0;
    rates += row(k * 0.001, {0.1 * s, 0, 0, 0.1 * s, 0, 0, 0.05, 1, 1, 0.05, 1, 1, 1, 0, 0});
    base += row(k * 0.001, {0.2 * s, 0, 0, 0.2 * s, 0, 0, 0.3, 1, 1, 0.3, 1, 1, 1, 0, 0});
  }
  o.rates_path = d.write("filtered.csv", rates).string();
  o.baseline_path = d.write("per-sample.csv", base).string();
  o.label = "filtered";
  o.baseline_label = "per-sample";
  o.report_path = (d.path / "report.md").string();
  o.json_path = (d.path / "summary.json").string();
  std::FILE* sink = std::tmpfile();
  ASSERT_EQ(run_compare(o, sink), kExitOk);
  std::rewind(sink);
  std::string summary(4096, '\0');
  summary.resize(std::fread(summary.data(), 1, summary.size(), sink));
  std::fclose(sink);
  EXPECT_NE(summary.find("side by side: RMS of filtered / RMS of per-sample"), std::string::npos)
      << summary;
  EXPECT_NE(summary.find("p     rad/s           0.1 /        0.2 = 0.5"), std::string::npos)
      << summary;
  std::stringstream md, js;
  md << std::ifstream(o.report_path).rdbuf();
  js << std::ifstream(o.json_path).rdbuf();
  EXPECT_NE(md.str().find("## Side by side: filtered and per-sample"), std::string::npos)
      << md.str();
  // The compared stream's errors are within their 0.05 sigma never (0.1 > 0.05): 0 %; the
  // baseline's within 0.3: 100 %.
  EXPECT_NE(md.str().find("| p | rad/s | 10 | 10 | 0.1 | 0.2 | 0.5 | 0 % | 100 % |"),
            std::string::npos)
      << md.str();
  EXPECT_NE(md.str().find("| q | rad/s | 10 | 10 | 0 | 0 | – |"), std::string::npos) << md.str();
  EXPECT_NE(js.str().find("\"baseline\": {\"label\": \"per-sample\", \"compared_label\": "
                          "\"filtered\""),
            std::string::npos)
      << js.str();
  // 0.2 and 0.5 up to the rounding of the sums (shortest round-trip text). No <regex>: GCC
  // 12's -Wmaybe-uninitialized fires inside it under ASan.
  {
    const std::string& j = js.str();
    const std::size_t at = j.find("\"pdot\": {\"count\": 10, \"rms\": ");
    ASSERT_NE(at, std::string::npos) << j;
    const std::size_t end = j.find('}', at);
    const std::string obj = j.substr(at, end - at);
    const std::size_t rms = obj.find("\"rms\": ") + 7, ratio = obj.find("\"ratio\": ") + 9;
    EXPECT_NEAR(std::stod(obj.substr(rms)), 0.2, 1e-12) << obj;
    EXPECT_NEAR(std::stod(obj.substr(ratio)), 0.5, 1e-12) << obj;
  }
  EXPECT_NE(js.str().find("\"q\": {\"count\": 10, \"rms\": 0, \"ratio\": null}"),
            std::string::npos);
  // Without a baseline there is no such section or key.
  CompareOptions alone = o;
  alone.baseline_path.clear();
  EXPECT_EQ(run_quiet(alone), kExitOk);
  md.str("");
  md << std::ifstream(o.report_path).rdbuf();
  EXPECT_EQ(md.str().find("Side by side"), std::string::npos);
  // A bad baseline row: reported, every good row used, exit 65; a missing baseline: 66.
  d.write("per-sample.csv", base + "0.010,x,0,0,0,0,0,1,1,1,1,1,1,1,0,0\n");
  EXPECT_EQ(run_quiet(o), kExitDataErr);
  js.str("");
  js << std::ifstream(o.json_path).rdbuf();
  EXPECT_NE(js.str().find("\"bad_rows\": 1"), std::string::npos) << js.str();
  EXPECT_NE(js.str().find("\"pdot\": {\"count\": 10, \"rms\": 0.2"), std::string::npos);
  CompareOptions failing = o;  // the bad row outranks a failed limit, as for --rates
  failing.thresholds = *parse_thresholds("p=0.01");
  EXPECT_EQ(run_quiet(failing), kExitDataErr);
  CompareOptions missing = o;
  missing.baseline_path = (d.path / "nope.csv").string();
  EXPECT_EQ(run_quiet(missing), kExitNoInput);
  // A baseline with a bad header: nothing compared, nothing written.
  d.write("per-sample.csv", "t,p\n");
  fs::remove(o.report_path);
  EXPECT_EQ(run_quiet(o), kExitDataErr);
  EXPECT_FALSE(fs::exists(o.report_path));
}

}  // namespace
}  // namespace gyroless::hil
