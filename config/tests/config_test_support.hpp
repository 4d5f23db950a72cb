// What the configuration tests share (config_test.cpp, config_can_test.cpp,
// config_live_test.cpp, config_filter_fdir_test.cpp): a valid minimal file to splice errors
// into, and the diagnostics it then gives.
#pragma once

#include "gyroless/config/config.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace gyroless::config_test {

// A valid minimal file; tests splice errors into copies of it. Line numbers matter.
inline constexpr const char* kValid =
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

inline std::vector<ConfigDiagnostic> diagnostics_of(const std::string& text) {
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
inline std::string replace_line(const std::string& text, int line, const std::string& replacement) {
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

inline void expect_single(const std::vector<ConfigDiagnostic>& d, int line, const std::string& key,
                          const std::string& message_part) {
  std::string all;
  for (const auto& x : d) all += x.to_string() + "\n";
  ASSERT_EQ(d.size(), 1u) << all;
  EXPECT_EQ(d[0].file, "config.toml");
  EXPECT_EQ(d[0].line, line) << d[0].to_string();
  EXPECT_EQ(d[0].key_path, key) << d[0].to_string();
  EXPECT_NE(d[0].message.find(message_part), std::string::npos) << d[0].to_string();
}

}  // namespace gyroless::config_test
