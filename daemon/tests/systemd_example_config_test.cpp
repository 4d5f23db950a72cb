// The example configuration shipped with the systemd unit (/etc/gyroless/example.toml) must be
// a configuration gyrolessd accepts, on the interface docs/systemd.md says.
#include "gyroless/config/config.hpp"

#include <gtest/gtest.h>

#include <string>

namespace gyroless {
namespace {

TEST(SystemdExampleConfig, LoadsAndNamesCan0) {
  Config cfg;
  try {
    cfg = load_config(GYROLESS_EXAMPLE_TOML);
  } catch (const ConfigError& e) {
    std::string all;
    for (const auto& d : e.diagnostics()) all += d.to_string() + "\n";
    FAIL() << GYROLESS_EXAMPLE_TOML << " rejected:\n" << all;
  }
  EXPECT_EQ(cfg.can.interface, "can0");
  EXPECT_EQ(cfg.can.output_iface(), "can0");
  EXPECT_EQ(cfg.clusters.size(), 2U);
}

}  // namespace
}  // namespace gyroless
