// gyroless-hil compare: the strict CSV reader's errors with their lines, the acceptance
// thresholds and their exit code, and the report and JSON holding the numbers.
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

}  // namespace
}  // namespace gyroless::hil
