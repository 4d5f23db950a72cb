// RATES.csv writer: deterministic format, invalid rows, the .partial / rename rule.
#include "gyroless/pipeline/rates_csv.hpp"

#include <gtest/gtest.h>

#include "gyroless/fileio/guard.hpp"

#include <sys/resource.h>

#include <csignal>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

namespace gyroless {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string format(const Estimate& e) {
  std::array<char, kMaxRatesRow> buf{};
  const std::size_t n = format_rates_row(e, buf);
  return std::string(buf.data(), n);
}

Estimate sample_estimate() {
  Estimate e;
  e.t = 0.001953125;
  e.w = Vec3(0.1, -2.5, 1.0 / 3.0);
  e.alpha = Vec3(100.0, 0.0, -1e-7);
  e.cov = Mat6::Zero();
  e.cov.diagonal() << 1e-4, 4e-4, 9e-4, 1.0, 4.0, 0.25;
  e.clusters = 2;
  e.quality = Quality::kDegraded;
  e.flags = kFlagDegraded | kFlagSignFromHint;
  return e;
}

TEST(RatesCsv, HeaderIsThePinnedOne) {
  EXPECT_EQ(kRatesHeader,
            "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,"
            "clusters,quality,flags");
}

TEST(RatesCsv, RowFormatIsDeterministic) {
  EXPECT_EQ(format(sample_estimate()),
            "0.001953125,0.1,-2.5,0.333333333,100,0,-1e-07,0.01,0.02,0.03,1,2,0.5,2,1,258\n");
}

TEST(RatesCsv, InvalidRowsKeepTheirTimeButNoNumbers) {
  Estimate e = sample_estimate();
  e.quality = Quality::kInvalid;
  e.clusters = 0;
  e.flags = kFlagNoRate | kFlagDegraded;
  EXPECT_EQ(format(e),
            "0.001953125,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,0,2,384\n");
}

TEST(RatesCsv, NonFiniteValuesArePrintedCanonically) {
  Estimate e = sample_estimate();
  e.w.x() = -std::numeric_limits<double>::quiet_NaN();
  e.w.y() = -std::numeric_limits<double>::infinity();
  const std::string row = format(e);
  EXPECT_EQ(row.rfind("0.001953125,nan,-inf,", 0), 0u) << row;
}

TEST(RatesCsv, NumbersAreExactlyPrintfs) {
  // The writer formats with std::to_chars; the documented format is printf's "%.9f"/"%.9g".
  std::uint64_t state = 0x9e3779b97f4a7c15ull;
  const auto next = [&state] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  for (int i = 0; i < 20000; ++i) {
    const double mantissa = static_cast<double>(next() >> 11) / 9007199254740992.0;  // [0, 1)
    const int exponent = static_cast<int>(next() % 61) - 30;
    const double v = (next() & 1 ? -1.0 : 1.0) * mantissa * std::pow(10.0, exponent);
    Estimate e;
    e.t = std::abs(v) < 1e12 ? v : 0.0;
    e.w = Vec3(v, v * 3.0, -v / 7.0);
    e.quality = Quality::kGood;
    char expected[kMaxRatesRow];
    std::snprintf(expected, sizeof expected, "%.9f,%.9g,%.9g,%.9g,", e.t, e.w.x(), e.w.y(),
                  e.w.z());
    const std::string row = format(e);
    ASSERT_EQ(row.rfind(expected, 0), 0u) << row << " vs " << expected;
  }
}

TEST(RatesCsv, LongestRowFits) {
  Estimate e;
  e.t = -1.234567890123e300;
  e.w = Vec3::Constant(-1.2345678901234e-300);
  e.alpha = e.w;
  e.cov = Mat6::Identity() * 1.2345678901234e300;
  e.clusters = -2147483647;
  e.flags = 0xffffffffu;
  e.quality = Quality::kGood;
  const std::string row = format(e);
  EXPECT_LT(row.size(), kMaxRatesRow);
  EXPECT_EQ(row.back(), '\n');
}

class RatesWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gyroless_rates_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(RatesWriterTest, CommitRenamesThePartialFile) {
  const fs::path out = dir_ / "RATES.csv";
  {
    RatesCsvWriter w(out);
    EXPECT_EQ(w.partial(), dir_ / "RATES.csv.partial");
    EXPECT_TRUE(fs::exists(w.partial()));
    EXPECT_FALSE(fs::exists(out));
    EXPECT_TRUE(w.write(sample_estimate()));
    EXPECT_TRUE(w.write(sample_estimate()));
    EXPECT_EQ(w.rows(), 2u);
    w.commit();
  }
  EXPECT_TRUE(fs::exists(out));
  EXPECT_FALSE(fs::exists(dir_ / "RATES.csv.partial"));
  const std::string row = format(sample_estimate());
  EXPECT_EQ(slurp(out), std::string(kRatesHeader) + "\n" + row + row);
}

TEST_F(RatesWriterTest, WithoutCommitTheOutputStaysPartial) {
  const fs::path out = dir_ / "RATES.csv";
  {
    RatesCsvWriter w(out);
    w.write(sample_estimate());
  }  // destroyed without commit
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(slurp(dir_ / "RATES.csv.partial"),
            std::string(kRatesHeader) + "\n" + format(sample_estimate()));
  {
    RatesCsvWriter w(out);
    w.close_partial();
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(slurp(dir_ / "RATES.csv.partial"), std::string(kRatesHeader) + "\n");
}

TEST_F(RatesWriterTest, AStaleFinalFileIsRemovedWhenARunStarts) {
  const fs::path out = dir_ / "RATES.csv";
  std::ofstream(out) << "old result\n";
  RatesCsvWriter w(out);
  EXPECT_FALSE(fs::exists(out));
  w.close_partial();
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(RatesWriterTest, CannotCreate) {
  try {
    RatesCsvWriter w(dir_ / "no" / "such" / "dir" / "RATES.csv");
    FAIL();
  } catch (const OutputError& e) {
    EXPECT_EQ(e.kind(), OutputError::Kind::kCreate);
    EXPECT_NE(std::string(e.what()).find("RATES.csv.partial: cannot create output"),
              std::string::npos)
        << e.what();
  }
  try {
    RatesCsvWriter w(dir_);  // a directory
    FAIL();
  } catch (const OutputError& e) {
    EXPECT_EQ(e.kind(), OutputError::Kind::kCreate);
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos);
  }
  EXPECT_TRUE(fs::is_directory(dir_));
}

TEST_F(RatesWriterTest, WriteFailureIsReported) {
  // A real write failure on a regular file: a file-size limit of 64 kB (EFBIG, with SIGXFSZ
  // ignored). (A special file as the .partial, e.g. a link to /dev/full, is refused outright.)
  const fs::path out = dir_ / "RATES.csv";
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  const auto previous = std::signal(SIGXFSZ, SIG_IGN);
  rlimit small = old;
  small.rlim_cur = 64 * 1024;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  {
    RatesCsvWriter w(out);
    for (int i = 0; i < 100000 && w.write(sample_estimate()); ++i) {
    }
    EXPECT_THROW(w.commit(), OutputError);
  }
  ::setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, previous);
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(RatesWriterTest, NeverOverAnInputOrASpecialFile) {
  const fs::path in = dir_ / "SAMPLES.csv";
  std::ofstream(in) << "precious\n";
  fileio::register_input(in);
  EXPECT_THROW(RatesCsvWriter{in}, OutputError);
  fs::create_symlink("/dev/full", dir_ / "RATES.csv.partial");
  EXPECT_THROW(RatesCsvWriter{dir_ / "RATES.csv"}, OutputError);  // the .partial is checked too
  std::ifstream back(in);
  std::string line;
  std::getline(back, line);
  EXPECT_EQ(line, "precious");
  fileio::forget_inputs_for_tests();
}

}  // namespace
}  // namespace gyroless
