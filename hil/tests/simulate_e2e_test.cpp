// End to end: runs the built `gyroless-hil simulate` and checks what it wrote.
#include "gyroless/core/mount.hpp"
#include "gyroless/core/types.hpp"

#include <gtest/gtest.h>
#include <toml++/toml.h>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

#ifndef GYROLESS_HIL_EXE
#error "GYROLESS_HIL_EXE must name the gyroless-hil executable"
#endif

namespace gyroless {
namespace {

namespace fs = std::filesystem;
constexpr double kEps = 2.220446049250313e-16;

// An output directory that does not exist yet, and a log file beside it; both removed at the end.
struct TempDir {
  fs::path path;
  fs::path log;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() /
             ("gyroless-hil-e2e-" + name + "-" + std::to_string(::getpid()))),
        log(path.string() + ".log") {
    fs::remove_all(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
    fs::remove(log, ec);
  }
};

// Runs gyroless-hil with args; returns its exit code. Output goes to <log>.
int run(const std::string& args, const fs::path& log) {
  const std::string cmd = std::string("'") + GYROLESS_HIL_EXE + "' " + args + " > '" +
                          log.string() + "' 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Csv {
  std::string header;
  std::vector<std::vector<double>> rows;
};

Csv read_csv(const fs::path& p) {
  Csv csv;
  std::ifstream in(p);
  std::getline(in, csv.header);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<double> row;
    const char* s = line.data();
    const char* end = s + line.size();
    while (s < end) {
      double v = 0.0;
      const auto r = std::from_chars(s, end, v);
      EXPECT_EQ(r.ec, std::errc()) << line;
      row.push_back(v);
      s = r.ptr;
      if (s < end) {
        EXPECT_EQ(*s, ',');
        ++s;
      }
    }
    csv.rows.push_back(std::move(row));
  }
  return csv;
}

constexpr const char* kSamplesHeader =
    "t,cluster,f0x,f0y,f0z,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z,v1x,v1y,v1z,v2x,v2y,v2z,v3x,v3y,v3z";
constexpr const char* kTruthHeader = "t,p,q,r,pdot,qdot,rdot";

Vec3 vec(const toml::node_view<const toml::node>& n) {
  const toml::array* a = n.as_array();
  Vec3 v = Vec3::Constant(std::nan(""));
  if (a && a->size() == 3)
    for (std::size_t i = 0; i < 3; ++i) v[static_cast<int>(i)] = (*a)[i].value<double>().value_or(NAN);
  return v;
}

struct ConfigCluster {
  int id;
  Mat3 r;  // body <- cluster
  Vec3 spacing, amplitude, frequency, phase;
};

std::vector<ConfigCluster> clusters_of(const toml::table& t) {
  std::vector<ConfigCluster> out;
  const toml::array* arr = t["cluster"].as_array();
  if (!arr) return out;
  for (const toml::node& n : *arr) {
    const toml::node_view<const toml::node> c(&n);
    const Vec3 deg = vec(c["orientation_deg"]) * (kPi / 180.0);
    out.push_back({static_cast<int>(c["id"].value<std::int64_t>().value_or(-1)),
                   rotation_zyx(deg.x(), deg.y(), deg.z()), vec(c["spacing_m"]),
                   vec(c["amplitude_m"]), vec(c["frequency_hz"]), vec(c["phase_rad"])});
  }
  return out;
}

TEST(SimulateCommand, ErrorFreeRocketSamplesReproduceTheTruthToRoundOff) {
  TempDir dir("exact");
  ASSERT_EQ(run("simulate --scenario rocket --clusters 3 --seed 7 --errors none --duration 0.02 "
                "--rate 2000 --out '" + dir.path.string() + "'",
                dir.log),
            0)
      << slurp(dir.log);
  // Exactly the three files: no temporaries left.
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir.path)) names.push_back(e.path().filename());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"config.toml", "expect.toml", "samples.csv", "samples.log", "truth.csv"}));

  const toml::table cfg = toml::parse_file((dir.path / "config.toml").string());
  EXPECT_EQ(cfg["estimator"]["method"].value<std::string>(), "gls");
  EXPECT_GT(cfg["sensor"]["noise_mps2"].value<double>().value_or(0.0), 0.0);  // never zero
  EXPECT_EQ(cfg["sensor"]["scale_sigma"].value<double>(), 0.0);
  EXPECT_EQ(cfg["sensor"]["cross_axis_sigma"].value<double>(), 0.0);
  const auto clusters = clusters_of(cfg);
  ASSERT_EQ(clusters.size(), 3u);

  const Csv truth = read_csv(dir.path / "truth.csv");
  const Csv samples = read_csv(dir.path / "samples.csv");
  EXPECT_EQ(truth.header, kTruthHeader);
  EXPECT_EQ(samples.header, kSamplesHeader);
  ASSERT_EQ(truth.rows.size(), 40u);  // 0.02 s at 2 kHz
  ASSERT_EQ(samples.rows.size(), 40u * 3u);
  for (std::size_t k = 0; k < truth.rows.size(); ++k) {
    const auto& tr = truth.rows[k];
    ASSERT_EQ(tr.size(), 7u);
    EXPECT_EQ(tr[0], static_cast<double>(k) / 2000.0);
    const Vec3 w(tr[1], tr[2], tr[3]), alpha(tr[4], tr[5], tr[6]);
    for (std::size_t c = 0; c < 3; ++c) {
      const auto& row = samples.rows[3 * k + c];
      ASSERT_EQ(row.size(), 23u);
      EXPECT_EQ(row[0], tr[0]);  // ordered by t, then cluster
      ASSERT_EQ(static_cast<int>(row[1]), clusters[c].id);
      const ConfigCluster& cl = clusters[c];
      const Vec3 wc = cl.r.transpose() * w, ac = cl.r.transpose() * alpha;
      const Mat3 M = skew(ac) + skew(wc) * skew(wc);
      auto sensor = [&](int s) {
        const auto i = static_cast<std::size_t>(2 + 3 * s);
        return Vec3(row[i], row[i + 1], row[i + 2]);
      };
      double ymax = 0.0;
      for (std::size_t i = 2; i < row.size(); ++i) ymax = std::max(ymax, std::abs(row[i]));
      for (int j = 0; j < 3; ++j) {
        // Fixed sensors: (F_j - F0) / D_j = M e_j (values are printed exactly; only the
        // round-off of computing and differencing ~|y| sized numbers remains).
        const double d = cl.spacing[j];
        EXPECT_LT(((sensor(1 + j) - sensor(0)) / d - M.col(j)).norm(), 100.0 * kEps * ymax / d)
            << "k=" << k << " cluster " << cl.id << " axis " << j;
        // Vibrating sensors: V_j - (F0 + F_j)/2 = n s M e_j + 2 n om c (w x e_j) - n om^2 s e_j
        // with the drive phase the estimator will use: 2 pi f t + phi from the config.
        const double om = 2.0 * kPi * cl.frequency[j];
        const double th = om * tr[0] + cl.phase[j];
        const double n = cl.amplitude[j];
        const Vec3 expected = n * std::sin(th) * M.col(j) +
                              2.0 * n * om * std::cos(th) * wc.cross(Vec3::Unit(j)) -
                              n * om * om * std::sin(th) * Vec3::Unit(j);
        EXPECT_LT((sensor(4 + j) - 0.5 * (sensor(0) + sensor(1 + j)) - expected).norm(),
                  100.0 * kEps * (ymax + n * om * om))
            << "k=" << k << " cluster " << cl.id << " axis " << j;
      }
    }
  }
}

TEST(SimulateCommand, PaperErrorsAreQuantisedAndTheConfigStatesThem) {
  TempDir dir("paper");
  ASSERT_EQ(run("-q simulate --clusters 2 --duration 0.005 --out '" + dir.path.string() + "'",
                dir.log),
            0);
  const toml::table cfg = toml::parse_file((dir.path / "config.toml").string());
  EXPECT_EQ(cfg["sensor"]["noise_mps2"].value<double>(), 0.49033);
  EXPECT_EQ(cfg["sensor"]["scale_sigma"].value<double>(), 0.03);
  EXPECT_EQ(cfg["sensor"]["cross_axis_sigma"].value<double>(), 0.01);
  const double lsb = cfg["sensor"]["adc_lsb_mps2"].value<double>().value_or(0.0);
  EXPECT_NEAR(lsb, 0.1197, 5e-5);
  const Csv samples = read_csv(dir.path / "samples.csv");
  ASSERT_EQ(samples.rows.size(), 20u);
  for (const auto& row : samples.rows)
    for (std::size_t i = 2; i < row.size(); ++i) {
      const double code = row[i] / lsb;
      EXPECT_NEAR(code, std::round(code), 1e-6 * std::max(1.0, std::abs(code)));
    }
}

TEST(SimulateCommand, MonteCarloTrialsAreReproducibleAndDistinct) {
  TempDir a("mc-a"), b("mc-b"), c("mc-c");
  const std::string common = "-q simulate --scenario rocket-mc --clusters 2 --seed 11 --duration 0.01 ";
  ASSERT_EQ(run(common + "--trial 4 --out '" + a.path.string() + "'", a.log), 0);
  ASSERT_EQ(run(common + "--trial 4 --out '" + b.path.string() + "'", b.log), 0);
  ASSERT_EQ(run(common + "--trial 5 --out '" + c.path.string() + "'", c.log), 0);
  EXPECT_EQ(slurp(a.path / "samples.csv"), slurp(b.path / "samples.csv"));
  EXPECT_EQ(slurp(a.path / "truth.csv"), slurp(b.path / "truth.csv"));
  EXPECT_NE(slurp(a.path / "truth.csv"), slurp(c.path / "truth.csv"));
  EXPECT_NE(slurp(a.path / "samples.csv"), slurp(c.path / "samples.csv"));
}

TEST(SimulateCommand, StaticAndSpinTableScenarios) {
  TempDir s("static"), t("table");
  ASSERT_EQ(run("-q simulate --scenario static --attitude-deg 0,90,0 --errors none --clusters 1 "
                "--duration 0.005 --out '" + s.path.string() + "'",
                s.log),
            0)
      << slurp(s.log);
  for (const auto& row : read_csv(s.path / "truth.csv").rows)
    for (std::size_t i = 1; i < 7; ++i) EXPECT_EQ(row[i], 0.0);
  for (const auto& row : read_csv(s.path / "samples.csv").rows) {
    // Nose up, at rest: every fixed sensor reads +1 g along x.
    for (std::size_t sensor = 0; sensor < 4; ++sensor) {
      EXPECT_NEAR(row[2 + 3 * sensor], kStandardGravity, 1e-12);
      EXPECT_NEAR(row[3 + 3 * sensor], 0.0, 1e-12);
      EXPECT_NEAR(row[4 + 3 * sensor], 0.0, 1e-12);
    }
  }
  ASSERT_EQ(run("-q simulate --scenario spin-table --errors none --clusters 1 --rate 500 "
                "--out '" + t.path.string() + "'",
                t.log),
            0);
  const Csv truth = read_csv(t.path / "truth.csv");
  ASSERT_EQ(truth.rows.size(), 1450u);  // default profile 2.9 s at 500 Hz
  // Plateaus of the default profile about body z: +10, +60 and -30 rad/s.
  EXPECT_DOUBLE_EQ(truth.rows[275][3], 10.0);   // t = 0.55
  EXPECT_DOUBLE_EQ(truth.rows[575][3], 60.0);   // t = 1.15
  EXPECT_DOUBLE_EQ(truth.rows[1025][3], -30.0); // t = 2.05
  for (const auto& row : truth.rows) {
    EXPECT_EQ(row[1], 0.0);
    EXPECT_EQ(row[2], 0.0);
  }
}

TEST(SimulateCommand, UsageErrorsExit64AndWriteNothing) {
  TempDir dir("usage");
  const std::string out = " --out '" + dir.path.string() + "'";
  const fs::path log = dir.log;
  EXPECT_EQ(run("simulate --scenario bogus" + out, log), 64);
  EXPECT_NE(slurp(log).find("bogus"), std::string::npos);
  EXPECT_EQ(run("simulate --clusters 0" + out, log), 64);
  EXPECT_EQ(run("simulate --errors noise,nonsense" + out, log), 64);
  EXPECT_NE(slurp(log).find("nonsense"), std::string::npos);
  EXPECT_EQ(run("simulate --duration -1" + out, log), 64);
  EXPECT_EQ(run("simulate --rate 2000 --duration 1e-5" + out, log), 64);
  EXPECT_EQ(run("simulate", log), 64);  // --out is required
  EXPECT_EQ(run("", log), 64);          // a subcommand is required
  EXPECT_EQ(run("frobnicate", log), 64);
  EXPECT_FALSE(fs::exists(dir.path / "samples.csv"));
  EXPECT_EQ(run("simulate --help", log), 0);
  const std::string help = slurp(log);
  for (const char* opt : {"--scenario", "--clusters", "--seed", "--duration", "--rate", "--errors",
                          "--trial", "--out"})
    EXPECT_NE(help.find(opt), std::string::npos) << opt;
}

}  // namespace
}  // namespace gyroless
