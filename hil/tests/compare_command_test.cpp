// gyroless-hil compare as a command (run_compare): its files, atomic outputs and exit codes, and
// the baseline side by side.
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
