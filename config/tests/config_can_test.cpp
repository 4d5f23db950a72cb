// The [can] table: its defaults without it, every key, and the errors with their lines.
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

}  // namespace
}  // namespace gyroless
