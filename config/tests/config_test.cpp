// Configuration parsing: every error kind with its line number, and a full valid round trip.
// The [can] table's tests are config_can_test.cpp, the live-mode keys' config_live_test.cpp,
// [filter] and [fdir] config_filter_fdir_test.cpp.
#include "config_test_support.hpp"

#include "gyroless/config/config.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace gyroless {
namespace {

using namespace config_test;

TEST(Config, MinimalValidFileParses) {
  const Config c = parse_config(kValid, "config.toml");
  EXPECT_EQ(c.source, "config.toml");
  EXPECT_EQ(c.method, Method::kGLS);
  EXPECT_EQ(c.fusion.method, FusionMethod::kInformation);
  // Documented defaults (docs/configuration.md).
  EXPECT_EQ(c.estimator.max_iterations, 8);
  EXPECT_DOUBLE_EQ(c.fusion.outlier_chi2, 35.9);
  EXPECT_EQ(c.estimator.merhav_window, 0);
  EXPECT_EQ(c.estimator.sensor.bias_sigma_mps2, 0.0);
  EXPECT_EQ(c.estimator.sensor.adc_lsb_mps2, 0.0);
  ASSERT_EQ(c.clusters.size(), 1u);
  EXPECT_EQ(c.clusters[0].id, 1);
  EXPECT_EQ(c.clusters[0].line, 10);
  EXPECT_EQ(c.clusters[0].geometry.phase_rad, Vec3::Zero());
  EXPECT_TRUE(c.clusters[0].mount.body_from_cluster.isApprox(Mat3::Identity()));
}

TEST(Config, FullFileRoundTripsToTheExpectedNumbers) {
  const std::string text =
      "[estimator]\n"
      "method = \"closed-form\"\n"
      "fusion = \"mean\"\n"
      "max_iterations = 12\n"
      "outlier_chi2 = 20.5\n"
      "merhav_window = 16\n"
      "[sensor]\n"
      "noise_mps2 = 0.25\n"
      "scale_sigma = 0.02\n"
      "cross_axis_sigma = 0\n"  // integers are accepted where a number is expected
      "bias_sigma_mps2 = 0.05\n"
      "adc_lsb_mps2 = 0.1197\n"
      "[[cluster]]\n"
      "id = 7\n"
      "position_m = [0.5, -0.25, 0.125]\n"
      "orientation_deg = [0.0, 0.0, 90.0]\n"
      "spacing_m = 0.0508\n"
      "amplitude_m = 0.00254\n"
      "frequency_hz = 1000.0\n"
      "phase_rad = 0.5\n"
      "[[cluster]]\n"
      "id = 65535\n"
      "position_m = [-1, 0, 2]\n"
      "orientation_deg = [30.0, -45.0, 180.0]\n"
      "spacing_m = [0.04, 0.05, 0.06]\n"
      "amplitude_m = [0.001, 0.002, 0.003]\n"
      "frequency_hz = [900.0, 1000.0, 1100.0]\n"
      "phase_rad = [0.0, 1.5, -3.0]\n";
  const Config c = parse_config(text, "full.toml");
  EXPECT_EQ(c.method, Method::kClosedForm);
  EXPECT_EQ(c.fusion.method, FusionMethod::kMean);
  EXPECT_EQ(c.estimator.max_iterations, 12);
  EXPECT_EQ(c.fusion.outlier_chi2, 20.5);
  EXPECT_EQ(c.estimator.merhav_window, 16);
  EXPECT_EQ(c.estimator.sensor.noise_mps2, 0.25);
  EXPECT_EQ(c.estimator.sensor.scale_sigma, 0.02);
  EXPECT_EQ(c.estimator.sensor.cross_axis_sigma, 0.0);
  EXPECT_EQ(c.estimator.sensor.bias_sigma_mps2, 0.05);
  EXPECT_EQ(c.estimator.sensor.adc_lsb_mps2, 0.1197);
  ASSERT_EQ(c.clusters.size(), 2u);

  const ClusterConfig& a = c.clusters[0];
  EXPECT_EQ(a.id, 7);
  EXPECT_EQ(a.mount.position_m, Vec3(0.5, -0.25, 0.125));
  EXPECT_EQ(a.geometry.spacing_m, Vec3::Constant(0.0508));
  EXPECT_EQ(a.geometry.amplitude_m, Vec3::Constant(0.00254));
  EXPECT_EQ(a.geometry.frequency_hz, Vec3::Constant(1000.0));
  EXPECT_EQ(a.geometry.phase_rad, Vec3::Constant(0.5));
  // Yaw 90 deg: cluster x -> body y, cluster y -> body -x.
  EXPECT_TRUE((a.mount.body_from_cluster * Vec3::UnitX()).isApprox(Vec3::UnitY(), 1e-15));
  EXPECT_TRUE((a.mount.body_from_cluster * Vec3::UnitY()).isApprox(-Vec3::UnitX(), 1e-15));
  EXPECT_NEAR(a.orientation_rad.z(), kPi / 2.0, 1e-15);

  const ClusterConfig& b = c.clusters[1];
  EXPECT_EQ(b.id, 65535);
  EXPECT_EQ(b.mount.position_m, Vec3(-1.0, 0.0, 2.0));
  EXPECT_EQ(b.geometry.spacing_m, Vec3(0.04, 0.05, 0.06));
  EXPECT_EQ(b.geometry.amplitude_m, Vec3(0.001, 0.002, 0.003));
  EXPECT_EQ(b.geometry.frequency_hz, Vec3(900.0, 1000.0, 1100.0));
  EXPECT_EQ(b.geometry.phase_rad, Vec3(0.0, 1.5, -3.0));
  const double d = kPi / 180.0;
  const Mat3 expected = rotation_zyx(30.0 * d, -45.0 * d, 180.0 * d);
  EXPECT_TRUE(b.mount.body_from_cluster.isApprox(expected, 1e-15));
  // The convention itself (R = Rz(yaw) Ry(pitch) Rx(roll)), checked independently.
  const double r = 30.0 * d;
  const double p = -45.0 * d;
  const double y = 180.0 * d;
  Mat3 rx;
  rx << 1, 0, 0, 0, std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r);
  Mat3 ry;
  ry << std::cos(p), 0, std::sin(p), 0, 1, 0, -std::sin(p), 0, std::cos(p);
  Mat3 rz;
  rz << std::cos(y), -std::sin(y), 0, std::sin(y), std::cos(y), 0, 0, 0, 1;
  EXPECT_TRUE(b.mount.body_from_cluster.isApprox(rz * ry * rx, 1e-14));

  EXPECT_EQ(c.find_cluster(7), &c.clusters[0]);
  EXPECT_EQ(c.find_cluster(65535), &c.clusters[1]);
  EXPECT_EQ(c.find_cluster(8), nullptr);
}

TEST(Config, ExampleFileIsValid) {
  const Config c = load_config(GYROLESS_EXAMPLE_CONFIG);
  EXPECT_EQ(c.clusters.size(), 2u);
  EXPECT_EQ(c.estimator.sensor.adc_lsb_mps2, 0.1197);
}

TEST(Config, DiagnosticFormat) {
  const auto d = diagnostics_of(replace_line(kValid, 14, "spacing_m = 0.0"));
  ASSERT_EQ(d.size(), 1u);  // spacing <= 0 (the amplitude < spacing / 2 check needs both)
  EXPECT_EQ(d[0].to_string(), "config.toml:14:1: cluster[0].spacing_m: must be > 0 (got 0)");
}

TEST(Config, SyntaxErrorNamesLineAndColumn) {
  const auto d = diagnostics_of(replace_line(kValid, 7, "scale_sigma = = 0.03"));
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].line, 7);
  EXPECT_GT(d[0].column, 0);
  EXPECT_NE(d[0].message.find("TOML syntax error"), std::string::npos);
  EXPECT_EQ(d[0].to_string().rfind("config.toml:7:", 0), 0u) << d[0].to_string();
}

TEST(Config, DuplicateKeyIsASyntaxError) {
  const auto d = diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\nmethod = \"ml\""));
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].line, 4);
}

TEST(Config, EveryUnknownKeyIsReported) {
  std::string text = replace_line(kValid, 4, "methd = \"gls\"");            // line 4
  text = replace_line(text, 9, "noise = 1.0");                               // line 9
  text += "spacng_m = 0.05\n";                                              // line 17
  text += "[telemetry]\ninterface = \"can0\"\n";                             // line 18
  const auto d = diagnostics_of(text);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_EQ(d[0].line, 4);
  EXPECT_EQ(d[0].key_path, "estimator.methd");
  EXPECT_NE(d[0].message.find("unknown key in [estimator]"), std::string::npos);
  EXPECT_NE(d[0].message.find("did you mean \"method\""), std::string::npos) << d[0].message;
  EXPECT_EQ(d[1].line, 9);
  EXPECT_EQ(d[1].key_path, "sensor.noise");
  EXPECT_EQ(d[2].line, 17);
  EXPECT_EQ(d[2].key_path, "cluster[0].spacng_m");
  EXPECT_NE(d[2].message.find("did you mean \"spacing_m\""), std::string::npos);
  EXPECT_EQ(d[3].line, 18);
  EXPECT_EQ(d[3].key_path, "telemetry");
  EXPECT_NE(d[3].message.find("unknown table"), std::string::npos);
}

TEST(Config, UnknownNestedTableIsReported) {
  const auto d = diagnostics_of(replace_line(kValid, 4, "[estimator.gls]\nweights = 1"));
  expect_single(d, 4, "estimator.gls", "unknown table in [estimator]");
}

TEST(Config, MissingRequiredKeyNamesTheTablesLine) {
  expect_single(diagnostics_of(replace_line(kValid, 7, "")), 5, "sensor.scale_sigma",
                "missing required key in [sensor]");
  expect_single(diagnostics_of(replace_line(kValid, 2, "")), 1, "estimator.method",
                "missing required key");
  expect_single(diagnostics_of(replace_line(kValid, 11, "")), 10, "cluster[0].id",
                "missing required key in [[cluster]]");
}

TEST(Config, MissingRequiredTables) {
  // Remove [sensor] (lines 5-8).
  std::string text = kValid;
  for (int i = 0; i < 4; ++i) text = replace_line(text, 5, "");
  expect_single(diagnostics_of(text), 1, "sensor", "missing required table [sensor]");
  // No clusters at all.
  std::string none = kValid;
  for (int i = 0; i < 7; ++i) none = replace_line(none, 10, "");
  expect_single(diagnostics_of(none), 1, "cluster", "missing required array of tables");
  // (A top-level key must come before the first table header.)
  expect_single(diagnostics_of("cluster = []\n" + none), 1, "cluster",
                "at least one [[cluster]]");
  // Written after [sensor], the same key belongs to [sensor]: reported as unknown there.
  const auto d = diagnostics_of(none + "cluster = []\n");
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].key_path, "cluster");
  EXPECT_EQ(d[1].line, 10);
  EXPECT_EQ(d[1].key_path, "sensor.cluster");
}

TEST(Config, WrongTypes) {
  expect_single(diagnostics_of(replace_line(kValid, 6, "noise_mps2 = \"0.5\"")), 6,
                "sensor.noise_mps2", "expected a number, got a string");
  expect_single(diagnostics_of(replace_line(kValid, 11, "id = 1.0")), 11, "cluster[0].id",
                "expected an integer, got a floating-point number");
  expect_single(diagnostics_of(replace_line(kValid, 2, "method = 3")), 2, "estimator.method",
                "expected a string, got an integer");
  expect_single(diagnostics_of(replace_line(kValid, 12, "position_m = 0.0")), 12,
                "cluster[0].position_m", "expected an array of 3 numbers, got a floating-point");
  expect_single(diagnostics_of(replace_line(kValid, 12, "position_m = [0.0, 0.0]")), 12,
                "cluster[0].position_m", "got an array of 2 elements");
  expect_single(diagnostics_of(replace_line(kValid, 12, "position_m = [0.0, true, 0.0]")), 12,
                "cluster[0].position_m[1]", "expected a number, got a boolean");
  expect_single(diagnostics_of(replace_line(kValid, 16, "frequency_hz = [1000.0, \"x\", 1.0]")),
                16, "cluster[0].frequency_hz[1]", "expected a number, got a string");
  // The table itself of the wrong shape.
  std::string text = kValid;
  for (int i = 0; i < 4; ++i) text = replace_line(text, 5, "");
  expect_single(diagnostics_of("sensor = 3\n" + text), 1, "sensor",
                "expected a table ([sensor]), got an integer");
}

TEST(Config, ClusterMustBeAnArrayOfTables) {
  std::string text = kValid;
  text = replace_line(text, 10, "[cluster]");
  expect_single(diagnostics_of(text), 10, "cluster", "expected an array of tables ([[cluster]])");
}

TEST(Config, OutOfRangeValues) {
  expect_single(diagnostics_of(replace_line(kValid, 6, "noise_mps2 = 0.0")), 6,
                "sensor.noise_mps2", "must be > 0");
  expect_single(diagnostics_of(replace_line(kValid, 7, "scale_sigma = -0.1")), 7,
                "sensor.scale_sigma", "must be >= 0");
  expect_single(diagnostics_of(replace_line(kValid, 6, "noise_mps2 = nan")), 6,
                "sensor.noise_mps2", "must be a finite number");
  expect_single(diagnostics_of(replace_line(kValid, 6, "noise_mps2 = inf")), 6,
                "sensor.noise_mps2", "must be a finite number");
  expect_single(diagnostics_of(replace_line(kValid, 11, "id = 65536")), 11, "cluster[0].id",
                "must be within [0, 65535]");
  expect_single(diagnostics_of(replace_line(kValid, 11, "id = -1")), 11, "cluster[0].id",
                "must be within [0, 65535]");
  expect_single(diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\nmax_iterations = 0")),
                4, "estimator.max_iterations", "must be within [1, 1000]");
  expect_single(
      diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\noutlier_chi2 = -1.0")), 4,
      "estimator.outlier_chi2", "must be > 0");
  expect_single(
      diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\nmerhav_window = -3")), 4,
      "estimator.merhav_window", "must be within [0, 512]");
  expect_single(
      diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\nmerhav_window = 2")), 4,
      "estimator.merhav_window", "must be 0 (infer) or within [3, 512]");
  expect_single(
      diagnostics_of(replace_line(kValid, 3, "fusion = \"mean\"\nmerhav_window = 513")), 4,
      "estimator.merhav_window", "must be within [0, 512]");
  expect_single(diagnostics_of(replace_line(kValid, 14, "spacing_m = [0.05, -0.05, 0.05]")), 14,
                "cluster[0].spacing_m[1]", "must be > 0");
  expect_single(diagnostics_of(replace_line(kValid, 15, "amplitude_m = 0.0")), 15,
                "cluster[0].amplitude_m", "must be > 0");
  expect_single(diagnostics_of(replace_line(kValid, 15, "amplitude_m = [0.001, 0.0254, 0.001]")),
                15, "cluster[0].amplitude_m", "must be < spacing_m / 2 (y: 0.0254 m >= 0.0254 m)");
  expect_single(diagnostics_of(replace_line(kValid, 16, "frequency_hz = -1000.0")), 16,
                "cluster[0].frequency_hz", "must be > 0");
  expect_single(diagnostics_of(replace_line(kValid, 13, "orientation_deg = [0.0, 400.0, 0.0]")),
                13, "cluster[0].orientation_deg[1]", "must be within [-360, 360] deg");
  expect_single(diagnostics_of(replace_line(kValid, 12, "position_m = [0.0, 0.0, nan]")), 12,
                "cluster[0].position_m[2]", "must be a finite number");
}

TEST(Config, BadEnumStringsListTheAllowedValues) {
  expect_single(diagnostics_of(replace_line(kValid, 2, "method = \"gsl\"")), 2,
                "estimator.method",
                "unknown value \"gsl\" (allowed: fixed-only, merhav, closed-form, ml, gls)");
  expect_single(diagnostics_of(replace_line(kValid, 3, "fusion = \"median\"")), 3,
                "estimator.fusion", "unknown value \"median\" (allowed: mean, information)");
}

TEST(Config, DuplicateClusterIds) {
  std::string text = kValid;
  text += "[[cluster]]\n"                         // 17
          "id = 1\n"                              // 18
          "position_m = [1.0, 0.0, 0.0]\n"
          "orientation_deg = [0.0, 0.0, 0.0]\n"
          "spacing_m = 0.0508\n"
          "amplitude_m = 0.00254\n"
          "frequency_hz = 1000.0\n";
  expect_single(diagnostics_of(text), 18, "cluster[1].id",
                "duplicate cluster id 1 (already used at line 11)");
}

TEST(Config, AllProblemsAreReportedSortedByLine) {
  std::string text = replace_line(kValid, 16, "frequency_hz = 0.0");  // 16: out of range
  text = replace_line(text, 12, "");                                  // missing position (10)
  text = replace_line(text, 6, "noise_mps2 = \"a\"");                 // 6: wrong type
  text = replace_line(text, 3, "fusion = \"avg\"");                   // 3: bad enum
  text += "colour = \"red\"\n";                                       // 16: unknown key
  const auto d = diagnostics_of(text);
  ASSERT_EQ(d.size(), 5u);
  EXPECT_EQ(d[0].line, 3);
  EXPECT_EQ(d[1].line, 6);
  EXPECT_EQ(d[2].line, 10);
  EXPECT_EQ(d[2].key_path, "cluster[0].position_m");
  EXPECT_EQ(d[3].line, 15);  // frequency_hz moved up one line
  EXPECT_EQ(d[4].line, 16);
  EXPECT_EQ(d[4].key_path, "cluster[0].colour");
}

TEST(Config, ErrorWhatListsEveryDiagnostic) {
  try {
    (void)parse_config(replace_line(replace_line(kValid, 6, "noise_mps2 = 0"), 7,
                                    "scale_sigma = -1"),
                       "x.toml");
    FAIL();
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("x.toml:6:1: sensor.noise_mps2: must be > 0"), std::string::npos) << what;
    EXPECT_NE(what.find("x.toml:7:1: sensor.scale_sigma: must be >= 0"), std::string::npos);
  }
}

TEST(Config, MissingFileIsCannotOpen) {
  try {
    (void)load_config("/nonexistent/gyroless.toml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.kind(), ConfigError::Kind::kCannotOpen);
    ASSERT_EQ(e.diagnostics().size(), 1u);
    EXPECT_NE(e.diagnostics()[0].to_string().find("/nonexistent/gyroless.toml: cannot open"),
              std::string::npos);
  }
}

TEST(Config, LoadConfigUsesThePathInMessages) {
  const auto path = std::filesystem::temp_directory_path() / "gyroless_config_test_bad.toml";
  {
    std::ofstream out(path);
    out << replace_line(kValid, 14, "spacing_m = -1.0");
  }
  try {
    (void)load_config(path);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.kind(), ConfigError::Kind::kInvalid);
    EXPECT_EQ(e.diagnostics()[0].to_string().rfind(path.string() + ":14:1: ", 0), 0u)
        << e.diagnostics()[0].to_string();
  }
  std::filesystem::remove(path);
}

TEST(Config, NamesTables) {
  EXPECT_EQ(kMethodNames.size(), 5u);
  EXPECT_EQ(parse_method("closed-form"), Method::kClosedForm);
  EXPECT_EQ(parse_method("GLS"), std::nullopt);
  EXPECT_EQ(parse_fusion("information"), FusionMethod::kInformation);
}

}  // namespace
}  // namespace gyroless
