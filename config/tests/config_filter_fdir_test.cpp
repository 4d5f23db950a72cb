// The [filter] and [fdir] tables: their documented defaults, every key, and the errors with
// their lines.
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

TEST(ConfigFilter, OffByDefaultWithTheDocumentedValues) {
  const Config c = parse_config(kValid, "config.toml");
  const FilterOptions& f = c.filter;
  EXPECT_EQ(f.mode, FilterMode::kOff);
  EXPECT_DOUBLE_EQ(f.jerk_radps3, 1e4);
  EXPECT_DOUBLE_EQ(f.bandwidth_hz, 10.0);
  EXPECT_DOUBLE_EQ(f.sustained_crackle_radps5, 3e11);
  EXPECT_DOUBLE_EQ(f.innovation_false_alarm, 1e-4);
  EXPECT_DOUBLE_EQ(f.reset_gap_s, 0.05);
  EXPECT_DOUBLE_EQ(f.static_bias_time_s, 0.02);
}

TEST(ConfigFilter, EveryKeyIsRead) {
  for (const auto& [name, mode] : {std::pair{"off", FilterMode::kOff},
                                   std::pair{"forward", FilterMode::kForward},
                                   std::pair{"smoother", FilterMode::kSmoother}}) {
    const Config c = parse_config(std::string(kValid) + "\n[filter]\nmode = \"" + name +
                                      "\"\njerk_radps3 = 2e4\nbandwidth_hz = 25\n"
                                      "sustained_crackle_radps5 = 3e10\n"
                                      "innovation_false_alarm = 1e-6\nreset_gap_s = 0.2\n"
                                      "static_bias_time_s = 0\n",
                                  "config.toml");
    EXPECT_EQ(c.filter.mode, mode) << name;
    EXPECT_DOUBLE_EQ(c.filter.jerk_radps3, 2e4);
    EXPECT_DOUBLE_EQ(c.filter.bandwidth_hz, 25.0);
    EXPECT_DOUBLE_EQ(c.filter.sustained_crackle_radps5, 3e10);
    EXPECT_DOUBLE_EQ(c.filter.innovation_false_alarm, 1e-6);
    EXPECT_DOUBLE_EQ(c.filter.reset_gap_s, 0.2);
    EXPECT_DOUBLE_EQ(c.filter.static_bias_time_s, 0.0);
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
  expect_single(diagnostics_of(base + "static_bias_time_s = -0.01\n"), 19, "filter.static_bias_time_s",
                "0 (off) or within [0.005, 10] s");
  expect_single(diagnostics_of(base + "static_bias_time_s = 0.001\n"), 19, "filter.static_bias_time_s",
                "0 (off) or within [0.005, 10] s");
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
