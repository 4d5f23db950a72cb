// Configuration parsing: every error kind with its line number, and a full valid round trip.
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

// A valid minimal file; tests splice errors into copies of it. Line numbers matter.
constexpr const char* kValid =
    "[estimator]\n"                         // 1
    "method = \"gls\"\n"                    // 2
    "fusion = \"information\"\n"            // 3
    "\n"                                    // 4
    "[sensor]\n"                            // 5
    "noise_mps2 = 0.49033\n"                // 6
    "scale_sigma = 0.03\n"                  // 7
    "cross_axis_sigma = 0.01\n"             // 8
    "\n"                                    // 9
    "[[cluster]]\n"                         // 10
    "id = 1\n"                              // 11
    "position_m = [0.0, 0.0, 0.0]\n"        // 12
    "orientation_deg = [0.0, 0.0, 0.0]\n"   // 13
    "spacing_m = 0.0508\n"                  // 14
    "amplitude_m = 0.00254\n"               // 15
    "frequency_hz = 1000.0\n";              // 16

std::vector<ConfigDiagnostic> diagnostics_of(const std::string& text) {
  try {
    (void)parse_config(text, "config.toml");
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.kind(), ConfigError::Kind::kInvalid);
    EXPECT_FALSE(e.diagnostics().empty());
    return e.diagnostics();
  }
  ADD_FAILURE() << "expected a ConfigError for:\n" << text;
  return {};
}

/// Replaces line `line` (1-based) of `text` with `replacement` (may hold several lines or none).
std::string replace_line(const std::string& text, int line, const std::string& replacement) {
  std::string out;
  int n = 1;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    const std::string l = text.substr(start, end - start);
    if (n == line) {
      out += replacement;
      if (!replacement.empty()) out += '\n';
    } else {
      out += l + '\n';
    }
    ++n;
    start = end == std::string::npos ? text.size() : end + 1;
  }
  return out;
}

void expect_single(const std::vector<ConfigDiagnostic>& d, int line, const std::string& key,
                   const std::string& message_part) {
  std::string all;
  for (const auto& x : d) all += x.to_string() + "\n";
  ASSERT_EQ(d.size(), 1u) << all;
  EXPECT_EQ(d[0].file, "config.toml");
  EXPECT_EQ(d[0].line, line) << d[0].to_string();
  EXPECT_EQ(d[0].key_path, key) << d[0].to_string();
  EXPECT_NE(d[0].message.find(message_part), std::string::npos) << d[0].to_string();
}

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

// ------------------------------------------------------------------------------------------
// [can]

TEST(ConfigCan, DefaultsWithoutTheTable) {
  const Config c = parse_config(kValid, "config.toml");
  EXPECT_EQ(c.can.interface, "can0");
  EXPECT_EQ(c.can.output_interface, "");
  EXPECT_EQ(c.can.output_iface(), "can0");
  EXPECT_EQ(c.can.output.node_id, 1);
  EXPECT_TRUE(c.can.output.send_canas);
  EXPECT_TRUE(c.can.output.send_rate_state);
  EXPECT_TRUE(c.can.output.send_roll_state);
  EXPECT_EQ(c.can.output.canas.roll_rate, 304);
  EXPECT_EQ(c.can.output.canas.pitch_rate, 303);
  EXPECT_EQ(c.can.output.canas.yaw_rate, 305);
  EXPECT_EQ(c.can.output.canas.roll_accel, 1801);
  EXPECT_EQ(c.can.output.canas.pitch_accel, 1800);
  EXPECT_EQ(c.can.output.canas.yaw_accel, 1802);
  EXPECT_DOUBLE_EQ(c.can.health_period_s, 1.0);
  EXPECT_DOUBLE_EQ(c.can.stale_timeout_s, 0.05);
  EXPECT_EQ(c.can.intake.max_counter_gap, 100);
  EXPECT_DOUBLE_EQ(c.can.intake.phase_tolerance_rad, 0.1);
  EXPECT_TRUE(c.can.phase_check);
  EXPECT_TRUE(c.can.intake.require_drive_lock);
  EXPECT_TRUE(c.can.intake.reject_saturated);
  EXPECT_TRUE(c.can.intake.reject_sensor_fault);
  // The paper's ADC: 12 bit over 10 V at 0.2 V/g, the same lsb as the simulator's.
  for (std::size_t ch = 0; ch < 21; ++ch) {
    EXPECT_EQ(c.clusters[0].scale.lsb_mps2[ch], can::adc_lsb_mps2(12, 10.0, 0.2));
    EXPECT_EQ(c.clusters[0].scale.min_count[ch], -2048);
    EXPECT_EQ(c.clusters[0].scale.max_count[ch], 2047);
  }
  EXPECT_NEAR(c.clusters[0].scale.lsb_mps2[0], 0.11971, 1e-5);
  const auto specs = c.intake_specs();
  ASSERT_EQ(specs.size(), 1u);
  EXPECT_EQ(specs[0].id, 1);
  EXPECT_EQ(specs[0].frequency_hz[0], 1000.0);
  EXPECT_EQ(c.rate_output_options().clusters_configured, 1);
}

TEST(ConfigCan, EveryKeyIsRead) {
  const std::string text = std::string(kValid) +
                           "adc_bits = [16, 16, 16, 16, 12, 12, 12]\n"  // 17
                           "sensitivity_v_per_g = 0.01\n"               // 18
                           "[can]\n"                                    // 19
                           "interface = \"vcan0\"\n"
                           "output_interface = \"vcan1\"\n"
                           "node_id = 7\n"
                           "canaerospace = false\n"
                           "rate_ids = [400, 401, 0]\n"
                           "accel_ids = [0, 0, 1850]\n"
                           "rate_state = false\n"
                           "roll_state = false\n"
                           "health_period_s = 0.5\n"
                           "stale_timeout_s = 0.02\n"
                           "max_counter_gap = 5\n"
                           "phase_tolerance_rad = 0.2\n"
                           "phase_check = false\n"
                           "require_drive_lock = false\n"
                           "reject_saturated = false\n"
                           "reject_sensor_fault = false\n"
                           "adc_bits = 14\n"
                           "adc_range_v = 5.0\n"
                           "sensitivity_v_per_g = [0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05]\n";
  const Config c = parse_config(text, "config.toml");
  EXPECT_EQ(c.can.interface, "vcan0");
  EXPECT_EQ(c.can.output_iface(), "vcan1");
  EXPECT_EQ(c.can.output.node_id, 7);
  EXPECT_FALSE(c.can.output.send_canas);
  EXPECT_FALSE(c.can.output.send_rate_state);
  EXPECT_FALSE(c.can.output.send_roll_state);
  EXPECT_EQ(c.can.output.canas.roll_rate, 400);
  EXPECT_EQ(c.can.output.canas.pitch_rate, 401);
  EXPECT_EQ(c.can.output.canas.yaw_rate, 0);
  EXPECT_EQ(c.can.output.canas.yaw_accel, 1850);
  EXPECT_DOUBLE_EQ(c.can.health_period_s, 0.5);
  EXPECT_DOUBLE_EQ(c.can.stale_timeout_s, 0.02);
  EXPECT_EQ(c.can.intake.max_counter_gap, 5);
  EXPECT_DOUBLE_EQ(c.can.intake.phase_tolerance_rad, 0.2);
  EXPECT_FALSE(c.can.phase_check);
  EXPECT_FALSE(c.can.intake.require_drive_lock);
  EXPECT_FALSE(c.can.intake.reject_saturated);
  EXPECT_FALSE(c.can.intake.reject_sensor_fault);
  EXPECT_EQ(c.can.adc.bits[0], 14);
  EXPECT_EQ(c.can.adc.range_v[6], 5.0);
  EXPECT_EQ(c.can.adc.sensitivity_v_per_g[4], 0.05);
  // The cluster overrides bits and sensitivity; adc_range_v comes from [can].
  const ClusterConfig& k = c.clusters[0];
  EXPECT_EQ(k.adc.bits[0], 16);
  EXPECT_EQ(k.adc.bits[4], 12);
  EXPECT_EQ(k.adc.range_v[0], 5.0);
  EXPECT_EQ(k.adc.sensitivity_v_per_g[6], 0.01);
  EXPECT_EQ(k.scale.lsb_mps2[0], can::adc_lsb_mps2(16, 5.0, 0.01));
  EXPECT_EQ(k.scale.lsb_mps2[20], can::adc_lsb_mps2(12, 5.0, 0.01));
  EXPECT_EQ(k.scale.max_count[0], 32767);
  EXPECT_EQ(k.scale.min_count[12], -2048);
  EXPECT_EQ(c.intake_specs()[0].frequency_hz[0], 0.0);  // phase_check = false
}

TEST(ConfigCan, ErrorsNameTheirLine) {
  const auto with_can = [](const std::string& body) {
    // [can] starts at line 17.
    return diagnostics_of(std::string(kValid) + "[can]\n" + body);
  };
  expect_single(with_can("node_id = 0"), 18, "can.node_id", "must be within [1, 255]");
  expect_single(with_can("node_id = 256"), 18, "can.node_id", "must be within [1, 255]");
  expect_single(with_can("\nnode_id = 1.0"), 19, "can.node_id", "expected an integer");
  expect_single(with_can("interface = \"\""), 18, "can.interface", "must not be empty");
  expect_single(with_can("interface = \"a very long name\""), 18, "can.interface",
                "at most 15 characters");
  expect_single(with_can("interface = \"can 0\""), 18, "can.interface", "not an interface name");
  expect_single(with_can("interface = 0"), 18, "can.interface", "expected a string");
  expect_single(with_can("canaerospace = 1"), 18, "can.canaerospace", "expected a boolean");
  expect_single(with_can("rate_ids = [304, 303]"), 18, "can.rate_ids",
                "expected an array of 3 integers, got an array of 2 elements");
  expect_single(with_can("rate_ids = 304"), 18, "can.rate_ids", "expected an array of 3");
  expect_single(with_can("rate_ids = [304, 2032, 305]"), 18, "can.rate_ids[1]",
                "must be within [0, 2031]");
  expect_single(with_can("rate_ids = [304, 303, 304]"), 18, "can.rate_ids",
                "identifier 304 of rate_ids[2] (r) is already used by rate_ids[0] (p)");
  {
    // Every problem is reported, each at its own line.
    const auto d = with_can("x = 1\naccel_ids = [1801, 303, 0]");
    ASSERT_EQ(d.size(), 2u);
    EXPECT_EQ(d[0].line, 18);
    EXPECT_EQ(d[0].key_path, "can.x");
    EXPECT_EQ(d[1].line, 19);
    EXPECT_EQ(d[1].key_path, "can.accel_ids");
  }
  expect_single(with_can("accel_ids = [1801, 303, 0]"), 18, "can.accel_ids",
                "identifier 303 of accel_ids[1] (qdot) is already used by rate_ids[1] (q)");
  // Zero means "off" and may repeat.
  EXPECT_NO_THROW((void)parse_config(
      std::string(kValid) + "[can]\naccel_ids = [0, 0, 0]\nrate_ids = [0, 0, 0]\n", "c.toml"));
}

TEST(ConfigCan, RangeAndUnknownKeyErrors) {
  const auto with_can = [](const std::string& body) {
    return diagnostics_of(std::string(kValid) + "[can]\n" + body);
  };
  expect_single(with_can("health_period_s = 0"), 18, "can.health_period_s", "must be > 0");
  expect_single(with_can("stale_timeout_s = -1"), 18, "can.stale_timeout_s", "must be > 0");
  expect_single(with_can("max_counter_gap = 0"), 18, "can.max_counter_gap",
                "must be within [1, 32767]");
  expect_single(with_can("max_counter_gap = 32768"), 18, "can.max_counter_gap", "32767");
  expect_single(with_can("phase_tolerance_rad = nan"), 18, "can.phase_tolerance_rad",
                "finite");
  expect_single(with_can("adc_bits = 17"), 18, "can.adc_bits", "must be within [2, 16]");
  expect_single(with_can("adc_bits = [12, 12, 12, 12, 12, 12, 1]"), 18, "can.adc_bits[6]",
                "must be within [2, 16]");
  expect_single(with_can("adc_bits = 12.0"), 18, "can.adc_bits", "expected an integer or an");
  expect_single(with_can("adc_range_v = 0"), 18, "can.adc_range_v", "must be > 0");
  expect_single(with_can("adc_range_v = [10.0, 10.0]"), 18, "can.adc_range_v",
                "expected a number or an array of 7 numbers, got an array of 2 elements");
  expect_single(with_can("sensitivity_v_per_g = [0.2, 0.2, 0.2, 0.2, 0.2, 0.2, -0.2]"), 18,
                "can.sensitivity_v_per_g[6]", "must be > 0");
  const auto d = with_can("interfce = \"can0\"");
  expect_single(d, 18, "can.interfce", "unknown key in [can] (did you mean \"interface\"?)");
  EXPECT_NE(d[0].message.find("allowed: interface, output_interface, node_id"),
            std::string::npos);
  // Per cluster: the ADC keys, with the cluster's index.
  expect_single(diagnostics_of(std::string(kValid) + "adc_bits = 20\n"), 17,
                "cluster[0].adc_bits", "must be within [2, 16]");
  expect_single(diagnostics_of(std::string(kValid) + "sensitivity_v_per_g = \"x\"\n"), 17,
                "cluster[0].sensitivity_v_per_g", "expected a number or an array of 7");
  // [can] of the wrong shape.
  expect_single(diagnostics_of("can = 1\n" + std::string(kValid)), 1, "can",
                "expected a table ([can])");
}

// ------------------------------------------------------------------------------------------
// Live-mode keys: [can] interfaces / deadline_s / output_every, [daemon], cluster calibration

TEST(ConfigLive, Defaults) {
  const Config c = parse_config(kValid, "config.toml");
  ASSERT_EQ(c.can.interfaces.size(), 1u);
  EXPECT_EQ(c.can.interfaces[0], "can0");
  EXPECT_DOUBLE_EQ(c.can.deadline_s, 0.005);
  EXPECT_EQ(c.can.output_every, 1);
  EXPECT_EQ(c.daemon.sched_fifo_priority, 0);
  EXPECT_FALSE(c.daemon.mlockall);
  EXPECT_TRUE(c.daemon.cpu_affinity.empty());
  EXPECT_DOUBLE_EQ(c.daemon.stats_period_s, 10.0);
  EXPECT_TRUE(c.clusters[0].calibration_file.empty());
}

TEST(ConfigLive, EveryKeyIsRead) {
  const std::string text = std::string(kValid) +
                           "calibration = \"cal/one.toml\"\n"  // 17
                           "[can]\n"
                           "interfaces = [\"vcan0\", \"vcan1\"]\n"
                           "output_interface = \"vcan2\"\n"
                           "deadline_s = 0.002\n"
                           "output_every = 4\n"
                           "[daemon]\n"
                           "sched_fifo_priority = 40\n"
                           "mlockall = true\n"
                           "cpu_affinity = [1, 0]\n"
                           "stats_period_s = 2.5\n";
  const Config c = parse_config(text, "/etc/gyroless/main.toml");
  ASSERT_EQ(c.can.interfaces.size(), 2u);
  EXPECT_EQ(c.can.interfaces[1], "vcan1");
  EXPECT_EQ(c.can.interface, "vcan0");  // the first one
  EXPECT_EQ(c.can.output_iface(), "vcan2");
  EXPECT_DOUBLE_EQ(c.can.deadline_s, 0.002);
  EXPECT_EQ(c.can.output_every, 4);
  EXPECT_EQ(c.daemon.sched_fifo_priority, 40);
  EXPECT_TRUE(c.daemon.mlockall);
  EXPECT_EQ(c.daemon.cpu_affinity, (std::vector<int>{1, 0}));
  EXPECT_DOUBLE_EQ(c.daemon.stats_period_s, 2.5);
  // Relative to the configuration file's directory.
  EXPECT_EQ(c.clusters[0].calibration_file, std::filesystem::path("/etc/gyroless/cal/one.toml"));
  const Config abs = parse_config(std::string(kValid) + "calibration = \"/var/cal.toml\"\n",
                                  "dir/c.toml");
  EXPECT_EQ(abs.clusters[0].calibration_file, std::filesystem::path("/var/cal.toml"));
  const Config rel = parse_config(std::string(kValid) + "calibration = \"c1.toml\"\n",
                                  "c.toml");
  EXPECT_EQ(rel.clusters[0].calibration_file, std::filesystem::path("c1.toml"));
  // The single interface keeps working and fills the list.
  const Config one = parse_config(std::string(kValid) + "[can]\ninterface = \"vcan5\"\n", "c");
  EXPECT_EQ(one.can.interfaces, (std::vector<std::string>{"vcan5"}));
}

TEST(ConfigLive, ErrorsNameTheirLine) {
  const auto with = [](const std::string& table, const std::string& body) {
    return diagnostics_of(std::string(kValid) + "[" + table + "]\n" + body);  // body at 18
  };
  expect_single(with("can", "interfaces = []"), 18, "can.interfaces", "at least one");
  expect_single(with("can", "interfaces = \"vcan0\""), 18, "can.interfaces",
                "expected an array of interface names");
  expect_single(with("can", "interfaces = [\"vcan0\", 3]"), 18, "can.interfaces[1]",
                "expected a string");
  expect_single(with("can", "interfaces = [\"vcan0\", \"vcan0\"]"), 18, "can.interfaces[1]",
                "listed twice");
  expect_single(with("can", "interfaces = [\"a b\"]"), 18, "can.interfaces[0]",
                "not an interface name");
  expect_single(with("can", "interface = \"vcan0\"\ninterfaces = [\"vcan1\"]"), 19,
                "can.interfaces", "either interface or interfaces");
  expect_single(with("can", "deadline_s = 0"), 18, "can.deadline_s", "must be within");
  expect_single(with("can", "output_every = 0"), 18, "can.output_every", "[1, 10000]");
  expect_single(with("daemon", "sched_fifo_priority = 100"), 18, "daemon.sched_fifo_priority",
                "[0, 99]");
  expect_single(with("daemon", "mlockall = 1"), 18, "daemon.mlockall", "expected a boolean");
  expect_single(with("daemon", "cpu_affinity = 1"), 18, "daemon.cpu_affinity",
                "expected an array of CPU numbers");
  expect_single(with("daemon", "cpu_affinity = [0, -1]"), 18, "daemon.cpu_affinity[1]",
                "[0, 1023]");
  expect_single(with("daemon", "cpu_affinity = [0, 0]"), 18, "daemon.cpu_affinity[1]",
                "listed twice");
  expect_single(with("daemon", "stats_period_s = 0"), 18, "daemon.stats_period_s", "> 0");
  expect_single(with("daemon", "stats = 1"), 18, "daemon.stats",
                "unknown key in [daemon] (did you mean \"stats_period_s\"?)");
  expect_single(diagnostics_of(std::string(kValid) + "calibration = \"\"\n"), 17,
                "cluster[0].calibration", "must name a file");
  expect_single(diagnostics_of(std::string(kValid) + "calibration = 1\n"), 17,
                "cluster[0].calibration", "expected a string");
}

TEST(Config, NamesTables) {
  EXPECT_EQ(kMethodNames.size(), 5u);
  EXPECT_EQ(parse_method("closed-form"), Method::kClosedForm);
  EXPECT_EQ(parse_method("GLS"), std::nullopt);
  EXPECT_EQ(parse_fusion("information"), FusionMethod::kInformation);
}

}  // namespace
}  // namespace gyroless

namespace gyroless {
namespace {

TEST(ConfigFilter, OffByDefaultWithTheDocumentedValues) {
  const Config c = parse_config(kValid, "config.toml");
  const FilterOptions& f = c.filter;
  EXPECT_EQ(f.mode, FilterMode::kOff);
  EXPECT_DOUBLE_EQ(f.jerk_radps3, 1e4);
  EXPECT_DOUBLE_EQ(f.bandwidth_hz, 10.0);
  EXPECT_DOUBLE_EQ(f.sustained_crackle_radps5, 3e11);
  EXPECT_DOUBLE_EQ(f.innovation_false_alarm, 1e-4);
  EXPECT_DOUBLE_EQ(f.reset_gap_s, 0.05);
}

TEST(ConfigFilter, EveryKeyIsRead) {
  for (const auto& [name, mode] : {std::pair{"off", FilterMode::kOff},
                                   std::pair{"forward", FilterMode::kForward},
                                   std::pair{"smoother", FilterMode::kSmoother}}) {
    const Config c = parse_config(std::string(kValid) + "\n[filter]\nmode = \"" + name +
                                      "\"\njerk_radps3 = 2e4\nbandwidth_hz = 25\n"
                                      "sustained_crackle_radps5 = 3e10\n"
                                      "innovation_false_alarm = 1e-6\nreset_gap_s = 0.2\n",
                                  "config.toml");
    EXPECT_EQ(c.filter.mode, mode) << name;
    EXPECT_DOUBLE_EQ(c.filter.jerk_radps3, 2e4);
    EXPECT_DOUBLE_EQ(c.filter.bandwidth_hz, 25.0);
    EXPECT_DOUBLE_EQ(c.filter.sustained_crackle_radps5, 3e10);
    EXPECT_DOUBLE_EQ(c.filter.innovation_false_alarm, 1e-6);
    EXPECT_DOUBLE_EQ(c.filter.reset_gap_s, 0.2);
  }
}

TEST(ConfigFilter, TheRollAngleHasItsOwnCanAerospaceIdentifier) {
  EXPECT_EQ(parse_config(kValid, "config.toml").can.output.canas.roll_angle, 312);
  EXPECT_EQ(parse_config(std::string(kValid) + "\n[can]\nroll_angle_id = 0\n", "config.toml")
                .can.output.canas.roll_angle, 0);
  const std::string base = std::string(kValid) + "\n[can]\n";  // [can] on line 18
  expect_single(diagnostics_of(base + "roll_angle_id = 303\n"), 19, "can.roll_angle_id",
                "already used by rate_ids[1] (q)");
  expect_single(diagnostics_of(base + "rate_ids = [312, 303, 305]\n"), 19, "can.rate_ids",
                "default roll_angle_id");
  expect_single(diagnostics_of(base + "roll_angle_id = 2032\n"), 19, "can.roll_angle_id", "2031");
}

// The filter on sensors assumed to have static errors, without a calibration file: a warning
// at the mode key (the filter cannot average static errors away); none with the filter off,
// on white errors only, or with every cluster calibrated.
TEST(ConfigFilter, OnUncalibratedSensorsItWarnsAtTheModeKey) {
  const std::string forward = "\n[filter]\nmode = \"forward\"\n";  // mode on line 19
  const Config c = parse_config(std::string(kValid) + forward, "config.toml");
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_EQ(c.warnings[0].line, 19);
  EXPECT_EQ(c.warnings[0].key_path, "filter.mode");
  const std::string m = c.warnings[0].to_string();
  EXPECT_EQ(m.rfind("config.toml:19:", 0), 0u) << m;
  EXPECT_NE(m.find("cluster(s) 1 have no calibration file"), std::string::npos) << m;
  EXPECT_NE(m.find("scale 0.03, cross-axis 0.01, bias 0"), std::string::npos) << m;
  EXPECT_TRUE(parse_config(kValid, "config.toml").warnings.empty());
  std::string white = kValid;
  white.replace(white.find("scale_sigma = 0.03"), 18, "scale_sigma = 0.0");
  white.replace(white.find("cross_axis_sigma = 0.01"), 23, "cross_axis_sigma = 0.0");
  EXPECT_TRUE(parse_config(white + forward, "config.toml").warnings.empty());
  std::string calibrated = std::string(kValid) + "calibration = \"c1.cal.toml\"\n" + forward;
  EXPECT_TRUE(parse_config(calibrated, "config.toml").warnings.empty());
}

TEST(ConfigFilter, BadValuesNameTheirLine) {
  const std::string base = std::string(kValid) + "\n[filter]\n";  // [filter] on line 18
  expect_single(diagnostics_of(base + "mode = \"kalman\"\n"), 19, "filter.mode",
                "off, forward, smoother");
  expect_single(diagnostics_of(base + "jerk_radps3 = 0\n"), 19, "filter.jerk_radps3", "rad/s^3");
  expect_single(diagnostics_of(base + "bandwidth_hz = -1\n"), 19, "filter.bandwidth_hz", "Hz");
  expect_single(diagnostics_of(base + "sustained_crackle_radps5 = 0.5\n"), 19,
                "filter.sustained_crackle_radps5", "rad/s^5");
  expect_single(diagnostics_of(base + "innovation_false_alarm = 0.5\n"), 19,
                "filter.innovation_false_alarm", "0.1");
  expect_single(diagnostics_of(base + "reset_gap_s = 0\n"), 19, "filter.reset_gap_s", "s");
  const auto unknown = diagnostics_of(base + "gap_s = 1\n");
  ASSERT_EQ(unknown.size(), 1u);
  EXPECT_NE(unknown[0].message.find("reset_gap_s"), std::string::npos) << unknown[0].to_string();
}

TEST(ConfigFdir, OnByDefaultWithTheDocumentedValues) {
  const Config c = parse_config(kValid, "config.toml");
  const FdirOptions& f = c.estimator.fdir;
  EXPECT_TRUE(f.enabled);
  EXPECT_DOUBLE_EQ(f.false_alarm, 1e-7);
  EXPECT_EQ(f.isolate_failures, 3);
  EXPECT_EQ(f.isolate_window, 8);
  EXPECT_EQ(f.readmit_samples, 200);
  EXPECT_EQ(f.latch_after, 3);
  EXPECT_EQ(f.stuck_samples, 8);
  EXPECT_TRUE(c.can.intake.exclude_flagged_sensors);  // status bits leave the sensor out
}

TEST(ConfigFdir, EveryKeyIsReadAndOffRestoresFrameRejection) {
  const Config c = parse_config(std::string(kValid) +
                                    "\n[fdir]\nenabled = false\nfalse_alarm = 1e-9\n"
                                    "isolate_failures = 4\nisolate_window = 16\n"
                                    "readmit_samples = 50\nlatch_after = 0\nstuck_samples = 0\n",
                                "config.toml");
  const FdirOptions& f = c.estimator.fdir;
  EXPECT_FALSE(f.enabled);
  EXPECT_DOUBLE_EQ(f.false_alarm, 1e-9);
  EXPECT_EQ(f.isolate_failures, 4);
  EXPECT_EQ(f.isolate_window, 16);
  EXPECT_EQ(f.readmit_samples, 50);
  EXPECT_EQ(f.latch_after, 0);
  EXPECT_EQ(f.stuck_samples, 0);
  EXPECT_FALSE(c.can.intake.exclude_flagged_sensors);
}

TEST(ConfigFdir, BadValuesNameTheirLine) {
  const std::string base = std::string(kValid) + "\n[fdir]\n";  // [fdir] on line 18
  expect_single(diagnostics_of(base + "false_alarm = 0.5\n"), 19, "fdir.false_alarm", "0.01");
  expect_single(diagnostics_of(base + "isolate_window = 0\n"), 19, "fdir.isolate_window", "1");
  expect_single(diagnostics_of(base + "isolate_failures = 9\nisolate_window = 8\n"), 19,
                "fdir.isolate_failures", "isolate_window");
  expect_single(diagnostics_of(base + "latch_after = -1\n"), 19, "fdir.latch_after", "0");
  expect_single(diagnostics_of(base + "enabled = 1\n"), 19, "fdir.enabled", "boolean");
  const auto unknown = diagnostics_of(base + "readmit = 5\n");
  ASSERT_EQ(unknown.size(), 1u);
  EXPECT_NE(unknown[0].message.find("readmit_samples"), std::string::npos)
      << unknown[0].to_string();
}

}  // namespace
}  // namespace gyroless
