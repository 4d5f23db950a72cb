// End-to-end: runs the built gyrolessd binary on generated files and checks its outputs, its
// messages and its exit codes (the filter's: gyrolessd_filter_test.cpp).
#include "gyrolessd_fixture.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <sys/stat.h>
#include <vector>

namespace gyroless {
namespace {

using namespace e2e;  // the harness

// ---- accuracy on exact data ------------------------------------------------------------------

class Accuracy : public Gyrolessd, public ::testing::WithParamInterface<const char*> {};

TEST_P(Accuracy, ReproducesTheRateAndAngularAcceleration) {
  const Config cfg = write_config(test::two_cluster_toml(GetParam()));
  constexpr int kInstants = 40;
  double y_max = 0.0;
  write_samples(exact_rows(cfg, kInstants, &y_max));
  const Result r = run_replay();
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(rates_));
  EXPECT_FALSE(fs::exists(partial_));
  EXPECT_NE(r.output.find("80 samples used, 0 bad rows; 40 outputs (40 good"), std::string::npos)
      << r.output;

  // Tolerance (the data are exact, so only rounding and the solver's stopping rule remain):
  //  * RATES.csv keeps 9 significant digits ("%.9g"): |error| <= 5e-9 |x|. This dominates.
  //  * SAMPLES.csv round-trips exactly (17 digits). The estimators' arithmetic adds errors of
  //    a few eps relative to the largest output |y|; they reach the rate through the Coriolis
  //    lever 2 n omega (m/s^2 per rad/s) and the angular acceleration through the spacing D
  //    (m/s^2 per rad/s^2). 1000 eps covers the accumulation in the solves and the fusion.
  //    (closed-form measures ~1e-15 rad/s and ~3e-14 rad/s^2.)
  //  * gls is iterative: Gauss-Newton stops on a relative convergence test, which leaves a
  //    relative error of ~1e-11 (measured); allow 1e-9 relative, still below the output rounding.
  double lever_w = std::numeric_limits<double>::infinity();
  double lever_a = std::numeric_limits<double>::infinity();
  for (const auto& c : cfg.clusters) {
    lever_w = std::min(lever_w, (2.0 * c.geometry.amplitude_m.cwiseProduct(c.geometry.omega()))
                                    .minCoeff());
    lever_a = std::min(lever_a, c.geometry.spacing_m.minCoeff());
  }
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  const double est_w = 1000.0 * kEps * y_max / lever_w;
  const double est_a = 1000.0 * kEps * y_max / lever_a;
  const double solver = std::string(GetParam()) == "gls" ? 1e-9 : 0.0;
  const auto tol = [solver](double x, double est) {
    return (5e-9 + solver) * std::abs(x) + est;
  };

  const auto lines = lines_of(rates_);
  ASSERT_EQ(lines.size(), kInstants + 1u);
  EXPECT_EQ(lines[0], kRatesHeader);
  double worst_w = 0.0;
  double worst_a = 0.0;
  for (int k = 0; k < kInstants; ++k) {
    const auto f = fields_of(lines[static_cast<std::size_t>(k) + 1]);
    ASSERT_EQ(f.size(), 16u) << lines[static_cast<std::size_t>(k) + 1];
    EXPECT_NEAR(f[0], sample_time(k), 5e-10 * (1.0 + 1e-6));  // "%.9f": half a unit of 1e-9
    for (int i = 0; i < 3; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      EXPECT_NEAR(f[1 + ui], motion_.w[i], tol(motion_.w[i], est_w)) << "k " << k << " w" << i;
      EXPECT_NEAR(f[4 + ui], motion_.alpha[i], tol(motion_.alpha[i], est_a))
          << "k " << k << " alpha" << i;
      worst_w = std::max(worst_w, std::abs(f[1 + ui] - motion_.w[i]));
      worst_a = std::max(worst_a, std::abs(f[4 + ui] - motion_.alpha[i]));
    }
    for (std::size_t i = 7; i < 13; ++i) {
      EXPECT_TRUE(std::isfinite(f[i]) && f[i] > 0.0) << "sigma column " << i;
    }
    EXPECT_EQ(f[13], 2.0);  // clusters
    EXPECT_EQ(f[14], 0.0);  // quality good
    EXPECT_EQ(static_cast<std::uint32_t>(f[15]) & kFlagDegraded, 0u);
  }
  std::printf("%s: worst |w| error %.3g rad/s, |alpha| error %.3g rad/s^2 "
              "(estimation allowance %.3g, %.3g)\n",
              GetParam(), worst_w, worst_a, est_w, est_a);
}

INSTANTIATE_TEST_SUITE_P(Methods, Accuracy, ::testing::Values("gls", "closed-form"),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           for (char& c : n) {
                             if (c == '-') c = '_';
                           }
                           return n;
                         });

// ---- bad samples ---------------------------------------------------------------------------

struct BadInput {
  const char* name;
  int row;            // index into the exact rows (row i is on line i + 2)
  const char* what;   // "field": replace a field; "truncate"; "cluster"; "time"
  const char* value;
  const char* message;
};

class BadSamples : public Gyrolessd, public ::testing::WithParamInterface<BadInput> {};

TEST_P(BadSamples, AreReportedAndTheGoodRowsKeptInThePartialOutput) {
  const BadInput& p = GetParam();
  const Config cfg = write_config(test::two_cluster_toml("gls"));
  constexpr int kInstants = 6;
  auto rows = exact_rows(cfg, kInstants);
  std::string& row = rows[static_cast<std::size_t>(p.row)];
  const std::string w = p.what;
  const auto nth_comma = [&row](int n) {
    std::size_t pos = 0;
    for (int i = 0; i < n; ++i) pos = row.find(',', pos) + 1;
    return pos;
  };
  if (w == "field") {  // replace channel f1x (field 5)
    const std::size_t a = nth_comma(5);
    row = row.substr(0, a) + p.value + row.substr(row.find(',', a));
  } else if (w == "truncate") {
    row = row.substr(0, row.rfind(','));
  } else if (w == "cluster") {
    const std::size_t a = nth_comma(1);
    row = row.substr(0, a) + p.value + row.substr(row.find(',', a));
  } else if (w == "time") {
    row = p.value + row.substr(row.find(','));
  } else if (w == "duplicate") {  // the previous row again (same cluster, same t)
    row = rows[static_cast<std::size_t>(p.row) - 1];
  }
  write_samples(rows);
  const Result r = run_replay();
  EXPECT_EQ(r.code, 65) << r.output;
  const std::string where = samples_.string() + ":" + std::to_string(p.row + 2) + ": ";
  EXPECT_NE(r.output.find(where), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(p.message), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(rates_));
  ASSERT_TRUE(fs::exists(partial_));
  // Every instant is still there (one of them from a single cluster).
  const auto lines = lines_of(partial_);
  ASSERT_EQ(lines.size(), kInstants + 1u);
  int degraded = 0;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const auto f = fields_of(lines[i]);
    EXPECT_NE(f[14], 2.0) << lines[i];
    if (static_cast<std::uint32_t>(f[15]) & kFlagDegraded) ++degraded;
  }
  EXPECT_EQ(degraded, 1);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BadSamples,
    ::testing::Values(BadInput{"Malformed", 3, "field", "1.2.3", "column f1x: malformed number"},
                      BadInput{"WrongColumnCount", 4, "truncate", "", "wrong column count"},
                      BadInput{"NaN", 1, "field", "nan", "column f1x: NaN/Inf not allowed"},
                      BadInput{"UnknownCluster", 6, "cluster", "9", "unknown cluster id 9"},
                      BadInput{"TimeBackwards", 8, "time", "0.0009765625",
                               "time going backwards"},
                      BadInput{"Duplicate", 5, "duplicate", "",
                               "duplicate sample: cluster 1 at t = 0.000976562 s already given "
                               "at line 6"}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

TEST_F(Gyrolessd, BadHeaderIsBadData) {
  write_config(test::two_cluster_toml("gls"));
  std::ofstream(samples_) << "t,cluster\n";
  const Result r = run_replay();
  EXPECT_EQ(r.code, 65) << r.output;
  EXPECT_NE(r.output.find(samples_.string() + ":1: bad header"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(rates_));
  EXPECT_TRUE(fs::exists(partial_));
}

TEST_F(Gyrolessd, AFailedRunRemovesAStaleResult) {
  write_config(test::two_cluster_toml("gls"));
  std::ofstream(rates_) << "an old result\n";
  std::ofstream(samples_) << "t,cluster\n";
  EXPECT_EQ(run_replay().code, 65);
  EXPECT_FALSE(fs::exists(rates_));
}

// ---- bad configuration -----------------------------------------------------------------------

TEST_F(Gyrolessd, UnknownConfigKey) {
  // Line 2 becomes a typo of line 2 ("method"): both the unknown key and the missing key.
  std::ofstream(config_) << replace_line(test::two_cluster_toml("gls"), 2, "methd = \"gls\"");
  write_samples({});
  const Result r = run_replay();
  EXPECT_EQ(r.code, 78) << r.output;
  EXPECT_NE(r.output.find(config_.string() +
                          ":2:1: estimator.methd: unknown key in [estimator] (did you mean "
                          "\"method\"?)"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find(config_.string() + ":1:1: estimator.method: missing required key"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(rates_));
  EXPECT_FALSE(fs::exists(partial_));
}

TEST_F(Gyrolessd, MissingConfigKey) {
  std::ofstream(config_) << replace_line(test::two_cluster_toml("gls"), 5, "");  // noise_mps2
  write_samples({});
  const Result r = run_replay();
  EXPECT_EQ(r.code, 78) << r.output;
  EXPECT_NE(r.output.find(config_.string() +
                          ":4:1: sensor.noise_mps2: missing required key in [sensor]"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(rates_));
  EXPECT_FALSE(fs::exists(partial_));
}

TEST_F(Gyrolessd, MissingConfigFile) {
  write_samples({});
  const Result r = run_replay();
  EXPECT_EQ(r.code, 66) << r.output;
  EXPECT_NE(r.output.find("cannot open configuration file"), std::string::npos) << r.output;
}

// ---- files and command line --------------------------------------------------------------

TEST_F(Gyrolessd, MissingSamplesFile) {
  write_config(test::two_cluster_toml("gls"));
  const Result r = run_replay();
  EXPECT_EQ(r.code, 66) << r.output;
  EXPECT_NE(r.output.find(samples_.string() + ": cannot open"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(partial_));
}

TEST_F(Gyrolessd, UncreatableOutput) {
  write_config(test::two_cluster_toml("gls"));
  write_samples({});
  const Result r = run_gyrolessd({"--config", config_.string(), "--replay", samples_.string(),
                               "--output", (dir_ / "no-such-dir" / "RATES.csv").string()});
  EXPECT_EQ(r.code, 73) << r.output;
  EXPECT_NE(r.output.find("cannot create output"), std::string::npos) << r.output;
}

std::string contents(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST_F(Gyrolessd, AnOutputThatIsAnInputIsRefusedBeforeAnythingIsWritten) {
  // `--output` naming the replayed file or the configuration (under any name: a hard link, a
  // symbolic link) used to overwrite it and exit 0.
  const Config cfg = write_config(test::two_cluster_toml("gls"));
  write_samples(exact_rows(cfg, 20));
  const std::string samples_before = contents(samples_);
  const std::string config_before = contents(config_);
  fs::create_hard_link(samples_, dir_ / "hard.csv");
  fs::create_symlink(config_, dir_ / "link.toml");
  for (const fs::path& out : {samples_, config_, dir_ / "hard.csv", dir_ / "link.toml"}) {
    const Result r = run_gyrolessd({"--config", config_.string(), "--replay", samples_.string(),
                                    "--output", out.string()});
    EXPECT_EQ(r.code, 73) << out << r.output;
    EXPECT_NE(r.output.find(out.string() + ": refusing to write the output: it is the input"),
              std::string::npos)
        << r.output;
    EXPECT_EQ(contents(samples_), samples_before);
    EXPECT_EQ(contents(config_), config_before);
    EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  }
}

TEST_F(Gyrolessd, AnOutputThatIsNotARegularFileIsRefused) {
  // A FIFO or a device given as --output used to be deleted and replaced by a regular file.
  const Config cfg = write_config(test::two_cluster_toml("gls"));
  write_samples(exact_rows(cfg, 4));
  const fs::path fifo = dir_ / "out.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const fs::path& out : {fifo, fs::path("/dev/null")}) {
    const Result r = run_gyrolessd({"--config", config_.string(), "--replay", samples_.string(),
                                    "--output", out.string()});
    EXPECT_EQ(r.code, 73) << out << r.output;
    EXPECT_NE(r.output.find(out.string() + ": refusing to write the output: it exists and is a"),
              std::string::npos)
        << r.output;
  }
  EXPECT_TRUE(fs::is_fifo(fifo));
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  EXPECT_FALSE(fs::exists(dir_ / "out.fifo.partial"));
}

TEST_F(Gyrolessd, AConfigurationThatIsNotASmallRegularFileIsRefusedWithoutBlocking) {
  // --config FIFO used to hang; --config /dev/zero ran out of memory (std::bad_alloc, SIGABRT).
  write_samples({});
  const fs::path fifo = dir_ / "config.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const fs::path big = dir_ / "big.toml";
  std::ofstream(big) << std::string((1u << 20) + 1, '#');
  const std::vector<std::pair<fs::path, std::string>> cases = {
      {fifo, "it is a FIFO, not a regular file"},
      {"/dev/zero", "it is a character device, not a regular file"},
      {dir_, "it is a directory, not a regular file"},
      {big, "larger than the limit of 1048576 bytes"}};
  for (const auto& [cfg, why] : cases) {
    const Result r = run_gyrolessd({"--config", cfg.string(), "--replay", samples_.string(),
                                    "--output", rates_.string()});
    EXPECT_EQ(r.code, 66) << cfg << r.output;
    EXPECT_NE(r.output.find(cfg.string() + ": cannot use as configuration file: " + why),
              std::string::npos)
        << r.output;
    EXPECT_FALSE(fs::exists(partial_));
  }
}

TEST_F(Gyrolessd, AConfigurationOthersCanWriteIsAWarning) {
  write_config(test::two_cluster_toml("gls"));
  write_samples({});
  ASSERT_EQ(::chmod(config_.c_str(), 0666), 0);
  const Result r = run_replay();
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("[warning] " + config_.string() +
                          ": configuration file is writable by its group and others (mode 0666)"),
            std::string::npos)
      << r.output;
  ASSERT_EQ(::chmod(config_.c_str(), 0644), 0);
  EXPECT_EQ(run_replay().output.find("writable by"), std::string::npos);
}

TEST_F(Gyrolessd, EmptyInputIsAGoodEmptyResult) {
  write_config(test::two_cluster_toml("gls"));
  write_samples({});
  const Result r = run_replay();
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(lines_of(rates_), std::vector<std::string>{std::string(kRatesHeader)});
}

TEST_F(Gyrolessd, LiveModeNamesAnInterfaceItCannotOpen) {
  write_config(test::two_cluster_toml("gls") + "\n[can]\ninterface = \"gyrnosuch0\"\n");
  const Result r = run_gyrolessd({"--config", config_.string()});
  EXPECT_EQ(r.code, 69) << r.output;
  EXPECT_NE(r.output.find("cannot open the input interface: gyrnosuch0:"), std::string::npos)
      << r.output;
}

TEST_F(Gyrolessd, LiveModeWithABadConfigExits78WithEveryDiagnostic) {
  std::ofstream(config_) << test::two_cluster_toml("gls")
                         << "\n[daemon]\nsched_fifo_priority = 100\nstats = 1\n";
  const Result r = run_gyrolessd({"--config", config_.string()});
  EXPECT_EQ(r.code, 78) << r.output;
  EXPECT_NE(r.output.find("daemon.sched_fifo_priority: must be within [0, 99]"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("daemon.stats: unknown key"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("2 configuration error(s)"), std::string::npos) << r.output;
}

TEST_F(Gyrolessd, UsageErrors) {
  EXPECT_EQ(run_gyrolessd({}).code, 64);  // --config is required
  EXPECT_EQ(run_gyrolessd({"--config", "x", "--bogus"}).code, 64);
  EXPECT_EQ(run_gyrolessd({"--config", "x", "--replay", "s.csv"}).code, 64);  // needs --output
  EXPECT_EQ(run_gyrolessd({"--config", "x", "--output", "r.csv"}).code, 64);  // needs --replay
  EXPECT_EQ(run_gyrolessd({"--config", "x", "--log-level", "loud"}).code, 64);
}

TEST_F(Gyrolessd, HelpAndVersion) {
  const Result help = run_gyrolessd({"--help"});
  EXPECT_EQ(help.code, 0);
  for (const char* s : {"--config", "--replay", "--output", "--log-level", "--version",
                        "Exit codes", "Live mode", "SIGHUP", "--test-stall-after",
                        "78 bad configuration"}) {
    EXPECT_NE(help.output.find(s), std::string::npos) << s << "\n" << help.output;
  }
  const Result version = run_gyrolessd({"--version"});
  EXPECT_EQ(version.code, 0);
  EXPECT_EQ(version.output, "gyrolessd " GYROLESS_VERSION "\n");
}

TEST_F(Gyrolessd, LogLevelQuietensTheSummary) {
  const Config cfg = write_config(test::two_cluster_toml("closed-form"));
  write_samples(exact_rows(cfg, 3));
  const Result loud = run_replay();
  EXPECT_EQ(loud.code, 0);
  EXPECT_NE(loud.output.find("cluster 2: 3 samples, 0 invalid estimates"), std::string::npos)
      << loud.output;
  const Result quiet = run_gyrolessd({"--config", config_.string(), "--replay", samples_.string(),
                                   "--output", rates_.string(), "--log-level", "warn"});
  EXPECT_EQ(quiet.code, 0);
  EXPECT_EQ(quiet.output, "");
}

}  // namespace
}  // namespace gyroless
