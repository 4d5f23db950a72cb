// The live-mode keys: [can] interfaces, deadline_s and output_every, [daemon], and a cluster's
// calibration file.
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

}  // namespace
}  // namespace gyroless
