// Replay: SAMPLES.csv -> RATES.csv, bad rows reported with their lines, the partial-output rule.
#include "gyroless/pipeline/replay.hpp"

#include "gyroless/pipeline/rates_csv.hpp"
#include "gyroless/pipeline/samples_csv.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace gyroless {
namespace {

namespace fs = std::filesystem;
using test::csv_row;
using test::exact_sample;
using test::Motion;
using test::sample_time;

std::vector<std::string> lines_of(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

class ReplayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gyroless_replay_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    cfg_ = parse_config(test::two_cluster_toml("gls"), "test.toml");
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Rows for instants 0..n-1, both clusters, in order; `lines` gets line numbers.
  std::vector<std::string> good_rows(int n) const {
    std::vector<std::string> rows;
    for (int k = 0; k < n; ++k) {
      for (const auto& c : cfg_.clusters) {
        rows.push_back(csv_row(sample_time(k), c.id, exact_sample(c, sample_time(k), motion_)));
      }
    }
    return rows;
  }
  fs::path write_samples(const std::vector<std::string>& rows) const {
    const fs::path p = dir_ / "SAMPLES.csv";
    std::ofstream out(p, std::ios::binary);
    out << kSamplesHeader << "\n";
    for (const auto& r : rows) out << r << "\n";
    return p;
  }

  fs::path dir_;
  Config cfg_;
  Motion motion_;
};

TEST_F(ReplayTest, GoodInputIsRenamedToTheFinalName) {
  const fs::path in = write_samples(good_rows(10));
  const fs::path out = dir_ / "RATES.csv";
  const ReplayResult r = replay(cfg_, in, out);
  EXPECT_EQ(r.status, ReplayStatus::kOk) << r.message;
  EXPECT_EQ(r.bad_rows, 0u);
  EXPECT_EQ(r.rows, 20u);
  EXPECT_EQ(r.lines, 21u);
  EXPECT_EQ(r.outputs, 10u);
  EXPECT_EQ(r.written, out);
  EXPECT_TRUE(fs::exists(out));
  EXPECT_FALSE(fs::exists(dir_ / "RATES.csv.partial"));
  const auto lines = lines_of(out);
  ASSERT_EQ(lines.size(), 11u);
  EXPECT_EQ(lines[0], kRatesHeader);
  EXPECT_EQ(r.counters.outputs_good, 10u);
  ASSERT_EQ(r.clusters.size(), 2u);
  EXPECT_EQ(r.clusters[1].samples, 10u);
  EXPECT_GE(r.elapsed_s, 0.0);
}

std::vector<double> numbers(const std::string& row) {
  std::vector<double> out;
  std::stringstream ss(row);
  std::string f;
  while (std::getline(ss, f, ',')) out.push_back(std::strtod(f.c_str(), nullptr));
  return out;
}

TEST_F(ReplayTest, UnixEpochTimesKeepTheDrivePhaseExact) {
  // The same samples with t + 1 700 000 000 s: a double holds such a t to 2.4e-7 s, and
  // 2 pi f t lost 1.5e-3 rad of drive phase (RMS p 0.12 -> 0.48 rad/s with noise). With the
  // time split exactly from the text, the estimates are the same at either origin.
  const auto rows = good_rows(200);
  std::vector<std::string> epoch;
  for (const std::string& r : rows) {
    ASSERT_EQ(r.rfind("0", 0), 0u) << r;  // t < 1: "0.xxx" or "0,"
    const std::size_t comma = r.find(',');
    const std::string t = r.substr(0, comma);
    epoch.push_back("1700000000" + (t == "0" ? std::string() : t.substr(1)) + r.substr(comma));
  }
  const fs::path a = dir_ / "a.csv";
  const fs::path b = dir_ / "b.csv";
  fs::rename(write_samples(rows), a);
  fs::rename(write_samples(epoch), b);
  ASSERT_EQ(replay(cfg_, a, dir_ / "a.rates.csv").status, ReplayStatus::kOk);
  ASSERT_EQ(replay(cfg_, b, dir_ / "b.rates.csv").status, ReplayStatus::kOk);
  const auto ra = lines_of(dir_ / "a.rates.csv");
  const auto rb = lines_of(dir_ / "b.rates.csv");
  ASSERT_EQ(ra.size(), rb.size());
  double worst = 0.0;
  for (std::size_t i = 1; i < ra.size(); ++i) {
    const auto x = numbers(ra[i]);
    const auto y = numbers(rb[i]);
    EXPECT_NEAR(y[0] - 1.7e9, x[0], 3e-7) << i;  // the time itself: a double's resolution
    for (std::size_t c = 1; c <= 3; ++c) worst = std::max(worst, std::abs(x[c] - y[c]));
    EXPECT_EQ(x[15], y[15]) << i;  // flags
  }
  // Exact data: round-off only (a 1.5e-3 rad phase error costs ~1 rad/s here).
  EXPECT_LT(worst, 1e-6);
}

TEST(SplitTime, DecimalTextIsSplitExactly) {
  const auto t = SplitTime::from_decimal("1700000000.000500");
  ASSERT_TRUE(t);
  EXPECT_EQ(t->whole_s, 1700000000);
  EXPECT_DOUBLE_EQ(t->frac_s, 0.0005);
  const auto n = SplitTime::from_decimal("-0.25");
  ASSERT_TRUE(n);
  EXPECT_EQ(n->whole_s, -1);
  EXPECT_DOUBLE_EQ(n->frac_s, 0.75);
  EXPECT_FALSE(SplitTime::from_decimal("1.7e9"));
  EXPECT_FALSE(SplitTime::from_decimal("nan"));
  EXPECT_FALSE(SplitTime::from_decimal("1."));
  EXPECT_EQ(SplitTime::from_decimal("12")->whole_s, 12);
  // The phase: frac(f t) at 1.7e9 s equals frac(f * fraction) for an integer f, and for a
  // non-integer f it matches an exact long-double reference to 1e-12 turns.
  EXPECT_NEAR(phase_turns(1000.0, *t), 0.5, 1e-12);
  // Exact reference: f = m 2^e (m a 53-bit integer) times the whole seconds in 128-bit integers.
  const double f = 1000.3;
  int e = 0;
  const double mant = std::frexp(f, &e);
  __extension__ using i128 = __int128;
  const auto m = static_cast<i128>(std::ldexp(mant, 53));
  const int shift = 53 - e;  // f = m / 2^shift
  const i128 product = m * static_cast<i128>(1700000000);
  const i128 one = static_cast<i128>(1) << shift;
  const double whole_part = static_cast<double>(static_cast<long double>(product % one) /
                                                static_cast<long double>(one));
  double ref = whole_part + f * 0.0005;
  ref -= std::floor(ref);
  EXPECT_NEAR(phase_turns(f, *t), ref, 1e-12);
}

TEST_F(ReplayTest, BadRowsAreReportedAndTheGoodOnesKept) {
  auto rows = good_rows(6);  // rows[i] is on line i + 2
  rows[2] = "0.0009765625,1,1,2,3";         // line 4: wrong column count (instant 1, cluster 1)
  rows[5] = csv_row(sample_time(2), 7, Channels::Zero());  // line 7: unknown cluster
  // line 9 (instant 3 / cluster 2... ) goes back in time:
  rows[7] = csv_row(sample_time(1), 2, exact_sample(cfg_.clusters[1], sample_time(1), motion_));
  // line 10: duplicate of line 8's (cluster 1, t4) -> rows[8] is (4, cluster 1)
  rows.insert(rows.begin() + 9, rows[8]);
  const fs::path in = write_samples(rows);
  const fs::path out = dir_ / "RATES.csv";
  std::vector<std::string> seen;
  ReplayOptions opt;
  opt.on_error = [&](const std::string& m) { seen.push_back(m); };
  const ReplayResult r = replay(cfg_, in, out, opt);
  EXPECT_EQ(r.status, ReplayStatus::kBadData);
  ASSERT_EQ(r.bad_rows, 4u);
  ASSERT_EQ(seen, r.errors);
  const std::string name = in.string();
  EXPECT_EQ(r.errors[0].rfind(name + ":4: wrong column count", 0), 0u) << r.errors[0];
  EXPECT_EQ(r.errors[1].rfind(name + ":7: column cluster: unknown cluster id 7", 0), 0u)
      << r.errors[1];
  EXPECT_EQ(r.errors[2].rfind(name + ":9: column t: time going backwards", 0), 0u)
      << r.errors[2];
  EXPECT_EQ(r.errors[3],
            name + ":11: duplicate sample: cluster 1 at t = 0.001953125 s already given at "
                   "line 10");
  // Everything good was processed: 6 instants, 3 of them degraded (one cluster lost each).
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(r.written, dir_ / "RATES.csv.partial");
  const auto lines = lines_of(dir_ / "RATES.csv.partial");
  ASSERT_EQ(lines.size(), 7u);
  EXPECT_EQ(r.outputs, 6u);
  EXPECT_EQ(r.counters.outputs_degraded, 3u);
  EXPECT_EQ(r.rows, 9u);
}

TEST_F(ReplayTest, ErrorMessagesAreCapped) {
  std::vector<std::string> rows;
  for (int k = 0; k < 150; ++k) rows.push_back("x");
  const ReplayResult r = replay(cfg_, write_samples(rows), dir_ / "RATES.csv");
  EXPECT_EQ(r.status, ReplayStatus::kBadData);
  EXPECT_EQ(r.bad_rows, 150u);
  EXPECT_EQ(r.errors.size(), 100u);
  EXPECT_EQ(r.errors.back().rfind((dir_ / "SAMPLES.csv").string() + ":101: ", 0), 0u);
}

TEST_F(ReplayTest, BadHeaderLeavesAnEmptyPartialOutput) {
  const fs::path in = dir_ / "SAMPLES.csv";
  std::ofstream(in) << "time,cluster\n1,2\n";
  const ReplayResult r = replay(cfg_, in, dir_ / "RATES.csv");
  EXPECT_EQ(r.status, ReplayStatus::kBadData);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].rfind(in.string() + ":1: bad header", 0), 0u);
  EXPECT_FALSE(fs::exists(dir_ / "RATES.csv"));
  EXPECT_EQ(lines_of(dir_ / "RATES.csv.partial").size(), 1u);
}

TEST_F(ReplayTest, MissingInputCreatesNoOutput) {
  const ReplayResult r = replay(cfg_, dir_ / "nope.csv", dir_ / "RATES.csv");
  EXPECT_EQ(r.status, ReplayStatus::kCannotOpenInput);
  EXPECT_NE(r.message.find("nope.csv: cannot open"), std::string::npos) << r.message;
  EXPECT_FALSE(fs::exists(dir_ / "RATES.csv"));
  EXPECT_FALSE(fs::exists(dir_ / "RATES.csv.partial"));
}

TEST_F(ReplayTest, UncreatableOutput) {
  const ReplayResult r =
      replay(cfg_, write_samples(good_rows(1)), dir_ / "missing-dir" / "RATES.csv");
  EXPECT_EQ(r.status, ReplayStatus::kCannotCreateOutput);
  EXPECT_NE(r.message.find("cannot create output"), std::string::npos) << r.message;
}

}  // namespace
}  // namespace gyroless
