// The end-to-end tests' harness: runs the built gyrolessd binary (GYROLESSD_PATH) on files in a
// per-test directory and collects its exit code and output (gyrolessd_test.cpp,
// gyrolessd_filter_test.cpp, candump_replay_test.cpp).
#pragma once

#include "gyroless/config/config.hpp"
#include "gyroless/pipeline/rates_csv.hpp"
#include "gyroless/pipeline/samples_csv.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <array>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

#ifndef GYROLESSD_PATH
#error "GYROLESSD_PATH must be defined (the built gyrolessd)"
#endif

namespace gyroless::e2e {

namespace fs = std::filesystem;
using test::csv_row;
using test::exact_sample;
using test::Motion;
using test::sample_time;

struct Result {
  int code{-1};
  std::string output;  // stdout and stderr
};

inline std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (const char c : s) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

inline Result run_gyrolessd(const std::vector<std::string>& args) {
  std::string cmd = shell_quote(GYROLESSD_PATH);
  for (const auto& a : args) cmd += " " + shell_quote(a);
  cmd += " 2>&1";
  Result r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

inline std::vector<std::string> lines_of(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

inline std::vector<double> fields_of(const std::string& line) {
  std::vector<double> out;
  std::size_t start = 0;
  while (start <= line.size()) {
    std::size_t end = line.find(',', start);
    if (end == std::string::npos) end = line.size();
    double v = std::numeric_limits<double>::quiet_NaN();
    std::from_chars(line.data() + start, line.data() + end, v);
    out.push_back(v);
    start = end + 1;
  }
  return out;
}

/// Replaces line `line` (1-based) of `text`.
inline std::string replace_line(const std::string& text, int line, const std::string& replacement) {
  std::istringstream in(text);
  std::string out;
  std::string l;
  for (int n = 1; std::getline(in, l); ++n) {
    if (n == line) {
      if (!replacement.empty()) out += replacement + "\n";
    } else {
      out += l + "\n";
    }
  }
  return out;
}

class Gyrolessd : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    dir_ = fs::temp_directory_path() /
           ("gyrolessd_test_" + std::to_string(::getpid()) + "_" + name);
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    config_ = dir_ / "config.toml";
    samples_ = dir_ / "SAMPLES.csv";
    rates_ = dir_ / "RATES.csv";
    partial_ = dir_ / "RATES.csv.partial";
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  /// Writes the configuration and returns it parsed (the same numbers gyrolessd will use).
  Config write_config(const std::string& text) {
    std::ofstream(config_) << text;
    return load_config(config_);
  }
  /// Exact rows of `instants` sample instants, both clusters, in time order.
  std::vector<std::string> exact_rows(const Config& cfg, int instants, double* y_max = nullptr) {
    std::vector<std::string> rows;
    double m = 0.0;
    for (int k = 0; k < instants; ++k) {
      for (const auto& c : cfg.clusters) {
        const Channels y = exact_sample(c, sample_time(k), motion_);
        m = std::max(m, y.cwiseAbs().maxCoeff());
        rows.push_back(csv_row(sample_time(k), c.id, y));
      }
    }
    if (y_max != nullptr) *y_max = m;
    return rows;
  }
  void write_samples(const std::vector<std::string>& rows) {
    std::ofstream out(samples_, std::ios::binary);
    out << kSamplesHeader << "\n";
    for (const auto& r : rows) out << r << "\n";
  }
  Result run_replay() {
    return run_gyrolessd({"--config", config_.string(), "--replay", samples_.string(), "--output",
                          rates_.string()});
  }

  fs::path dir_;
  fs::path config_;
  fs::path samples_;
  fs::path rates_;
  fs::path partial_;
  Motion motion_;
};

}  // namespace gyroless::e2e
