// Golden replay (after gpsd's *.log / *.log.chk): the committed samples are replayed through the
// real gyrolessd binary and its RATES.csv is diffed against the committed expected output.
//
// Tolerance: numbers are printed with 9 significant digits, so a faithful rerun differs by at
// most half a unit in the 9th digit; other compilers, optimisation levels or FMA contraction
// perturb the estimates by ~1e-12 relative. 1e-7 relative (plus 1e-9 absolute) separates those
// from any real change. clusters, quality and flags must match exactly. To change the expected
// output, run tests/golden/regenerate.sh deliberately and say why in the commit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) out.push_back(field);
  return out;
}

Table read_csv(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << "cannot open " << p;
  Table t;
  std::string line;
  if (std::getline(in, line)) t.header = split(line);
  while (std::getline(in, line)) t.rows.push_back(split(line));
  return t;
}

int column(const Table& t, const std::string& name) {
  for (std::size_t i = 0; i < t.header.size(); ++i)
    if (t.header[i] == name) return static_cast<int>(i);
  ADD_FAILURE() << "no column " << name;
  return 0;
}

fs::path golden_dir() { return fs::path(GYROLESS_SOURCE_DIR) / "tests" / "golden"; }

// NAME = INPUT.CONFIG: INPUT.samples.csv replayed with INPUT.CONFIG.toml (regenerate.sh).
std::string input_of(const std::string& name) { return name.substr(0, name.find('.')); }

Table replay(const std::string& name) {
  const fs::path out_dir = fs::path(::testing::TempDir()) / ("golden-" + name);
  fs::create_directories(out_dir);
  const fs::path out = out_dir / "rates.csv";
  const std::string cmd = std::string(GYROLESSD_PATH) + " --log-level warn --config " +
                          (golden_dir() / (name + ".toml")).string() + " --replay " +
                          (golden_dir() / (input_of(name) + ".samples.csv")).string() +
                          " --output " + out.string();
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return read_csv(out);
}

class GoldenReplay : public ::testing::TestWithParam<std::string> {};

TEST_P(GoldenReplay, MatchesTheCommittedOutput) {
  const std::string name = GetParam();
  const Table got = replay(name);
  const Table want = read_csv(golden_dir() / (name + ".rates.csv.chk"));
  ASSERT_EQ(got.header, want.header);
  ASSERT_EQ(got.rows.size(), want.rows.size());
  const int first_exact = column(want, "clusters");
  int mismatches = 0;
  for (std::size_t r = 0; r < want.rows.size() && mismatches < 20; ++r) {
    ASSERT_EQ(got.rows[r].size(), want.header.size()) << "row " << r + 2;
    for (std::size_t c = 0; c < want.header.size(); ++c) {
      const std::string& g = got.rows[r][c];
      const std::string& w = want.rows[r][c];
      bool same = g == w;
      if (!same && static_cast<int>(c) < first_exact) {
        const double gv = std::strtod(g.c_str(), nullptr);
        const double wv = std::strtod(w.c_str(), nullptr);
        same = (std::isnan(gv) && std::isnan(wv)) ||
               std::abs(gv - wv) <= 1e-9 + 1e-7 * std::abs(wv);
      }
      if (!same) {
        ++mismatches;
        ADD_FAILURE() << name << ".rates.csv.chk line " << r + 2 << " column " << want.header[c]
                      << ": expected " << w << ", got " << g;
      }
    }
  }
}

std::string test_name(const ::testing::TestParamInfo<std::string>& info) {
  std::string n = info.param;
  for (char& ch : n)
    if (ch == '-' || ch == '.') ch = '_';
  return n;
}

INSTANTIATE_TEST_SUITE_P(Methods, GoldenReplay,
                         ::testing::Values("rocket2.gls", "rocket2.ml", "rocket2.closed-form",
                                           "rocket2.fixed-only", "rocket2.gls-forward",
                                           "rocket2.gls-smoother"),
                         test_name);
// Sensor faults (FDIR on): V1 stuck on the only cluster; F2.y biased on one of two, mean fusion.
INSTANTIATE_TEST_SUITE_P(SensorFaults, GoldenReplay,
                         ::testing::Values("stuck1.gls", "bias2.gls-mean"), test_name);

constexpr unsigned kFlagSensorIsolated = 1u << 11;  // docs/conventions.md

// The golden files are not just "what the code did once": GLS's rates must lie within 5 of
// their own reported sigmas of the simulator's truth at every sample; no estimate before the
// fault carries sensor-isolated (bit 11) and, from isolated_from on, every one does.
// `sigmas_of` names the output whose sigmas bound the errors (empty: name's own).
void expect_agrees_with_truth(const std::string& name, double fault_at, double isolated_from,
                              const std::string& sigmas_of = "") {
  const Table est = read_csv(golden_dir() / (name + ".rates.csv.chk"));
  const Table truth = read_csv(golden_dir() / (input_of(name) + ".truth.csv"));
  const Table sig = read_csv(golden_dir() / ((sigmas_of.empty() ? name : sigmas_of) + ".rates.csv.chk"));
  ASSERT_EQ(est.rows.size(), truth.rows.size());
  ASSERT_EQ(sig.rows.size(), truth.rows.size());
  for (const std::string axis : {"p", "q", "r"}) {
    const int ce = column(est, axis), cs = column(sig, "sigma_" + axis), ct = column(truth, axis);
    for (std::size_t r = 0; r < est.rows.size(); ++r) {
      const double e = std::stod(est.rows[r][static_cast<std::size_t>(ce)]);
      const double s = std::stod(sig.rows[r][static_cast<std::size_t>(cs)]);
      const double t = std::stod(truth.rows[r][static_cast<std::size_t>(ct)]);
      EXPECT_LT(std::abs(e - t), 5.0 * s) << name << ": " << axis << " at line " << r + 2;
    }
  }
  const int tcol = column(est, "t"), fcol = column(est, "flags");
  std::size_t isolated = 0, after = 0;
  for (std::size_t r = 0; r < est.rows.size(); ++r) {
    const bool bit = std::stoul(est.rows[r][static_cast<std::size_t>(fcol)]) & kFlagSensorIsolated;
    const double t = std::stod(est.rows[r][static_cast<std::size_t>(tcol)]);
    if (t >= isolated_from) {
      ++after;
      isolated += bit;
    } else if (t < fault_at) {
      EXPECT_FALSE(bit) << name << ": sensor-isolated before the fault, line " << r + 2;
    }
  }
  EXPECT_EQ(isolated, after) << name;
}

TEST(GoldenReplay, CommittedGlsOutputAgreesWithTheTruth) {
  expect_agrees_with_truth("rocket2.gls", 1e9, 1e9);
}

TEST(GoldenReplay, CommittedFilterOutputsAgreeWithTheTruthAndIntegrateTheRoll) {
  // The forward filter and the smoother over the same samples: rates within 5 of their own
  // sigma of the truth at every row, and the roll angle within 5 of its sigma of the truth's
  // trapezoidal integral of p from the first row. The samples carry the paper's static errors
  // (uncalibrated sensors), which no filter averages away: the filter fuses only the white
  // part of GLS's covariance and adds the static part to its sigma (docs/estimators.md
  // section 7), so its own sigma is honest here (largest error 1.6 sigma; fused as white
  // noise, the smoother's r error reached 5.5).
  expect_agrees_with_truth("rocket2.gls-forward", 1e9, 1e9);
  expect_agrees_with_truth("rocket2.gls-smoother", 1e9, 1e9);
  const Table truth = read_csv(golden_dir() / "rocket2.truth.csv");
  for (const std::string name : {"rocket2.gls-forward", "rocket2.gls-smoother"}) {
    const Table est = read_csv(golden_dir() / (name + ".rates.csv.chk"));
    const int cr = column(est, "roll"), cs = column(est, "sigma_roll");
    const int tt = column(truth, "t"), tp = column(truth, "p");
    double phi = 0.0;
    for (std::size_t r = 0; r < est.rows.size(); ++r) {
      if (r > 0) {
        const auto at = [&](std::size_t k, int c) {
          return std::stod(truth.rows[k][static_cast<std::size_t>(c)]);
        };
        phi += 0.5 * (at(r, tp) + at(r - 1, tp)) * (at(r, tt) - at(r - 1, tt));
      }
      const double roll = std::stod(est.rows[r][static_cast<std::size_t>(cr)]);
      const double sigma = std::stod(est.rows[r][static_cast<std::size_t>(cs)]);
      EXPECT_LE(std::abs(roll - phi), 5.0 * sigma + 1e-9) << name << " line " << r + 2;
    }
  }
}

/// name.toml with `extra` appended must reproduce name's committed output byte for byte (the
/// same text, not just within the tolerance above). `tag` names the temporary directory.
void expect_reproduces_byte_for_byte(const std::string& name, const std::string& extra,
                                     const std::string& tag) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("golden-" + tag + "-" + name);
  fs::create_directories(dir);
  {
    std::ifstream in(golden_dir() / (name + ".toml"));
    std::ofstream cfg(dir / "config.toml");
    cfg << in.rdbuf() << extra;
  }
  const fs::path out = dir / "rates.csv";
  const std::string cmd = std::string(GYROLESSD_PATH) + " --log-level warn --config " +
                          (dir / "config.toml").string() + " --replay " +
                          (golden_dir() / (input_of(name) + ".samples.csv")).string() +
                          " --output " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream got(out), want(golden_dir() / (name + ".rates.csv.chk"));
  std::stringstream g, w;
  g << got.rdbuf();
  w << want.rdbuf();
  EXPECT_EQ(g.str(), w.str()) << name << " with" << extra;
}

TEST(GoldenReplay, FilterOffIsTheOutputOfBeforeTheFilterBitForBit) {
  // [filter] mode = "off" written out must give rocket2.gls's committed output, byte for byte.
  expect_reproduces_byte_for_byte("rocket2.gls", "\n[filter]\nmode = \"off\"\njerk_radps3 = 5e4\n",
                                  "filter-off");
}

TEST(GoldenReplay, FdirOffReproducesTheOutputOfBeforeFdirBitForBit) {
  // rocket2's expected outputs were written before FDIR existed ([fdir] enabled = false must
  // reproduce them exactly).
  for (const std::string name : {"rocket2.gls", "rocket2.ml"}) {
    expect_reproduces_byte_for_byte(name, "\n[fdir]\nenabled = false\n", "fdir-off");
  }
}

TEST(GoldenReplay, CommittedFaultOutputsAgreeWithTheTruthAndSayIsolated) {
  // Fault at 0.05 s; isolation allowed 20 ms as in the HIL expectations (docs/hil.md).
  expect_agrees_with_truth("stuck1.gls", 0.05, 0.07);
  expect_agrees_with_truth("bias2.gls-mean", 0.05, 0.07);
}

}  // namespace
