// End to end: gyrolessd --replay of a candump log (docs/file-formats.md, "candump input"):
// a clean log, the same log with corrupted / repeated / truncated lines mixed in, and the
// candump output log read back and decoded.
#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/config/config.hpp"
#include "gyrolessd_fixture.hpp"  // the harness that runs gyrolessd
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <utility>
#include <string>
#include <unistd.h>
#include <vector>

namespace gyroless {
namespace {

namespace fs = std::filesystem;

using e2e::fields_of;
using e2e::lines_of;
using e2e::Result;
using e2e::run_gyrolessd;

class CandumpReplay : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("gyrolessd-candump-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    config_path_ = dir_ / "config.toml";
    // The two test clusters, driven at 1000 / 2000 Hz so that samples every 500 us (whole
    // microseconds, as on the wire) are on phase lock and the outputs fit the paper's ADC.
    std::string toml = test::two_cluster_toml("gls");
    for (const auto& [from, to] : {std::pair<std::string, std::string>{"1024.0", "1000.0"},
                                   {"2048.0", "2000.0"}}) {
      for (std::size_t at = toml.find(from); at != std::string::npos; at = toml.find(from)) {
        toml.replace(at, from.size(), to);
      }
    }
    std::ofstream(config_path_) << toml << "[can]\nnode_id = 5\nhealth_period_s = 0.01\n";
    config_ = load_config(config_path_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  /// The candump lines of `n` sample instants of both clusters (t = k * 500 us, exact
  /// outputs quantised to the configured ADC; the phase the configuration gives).
  std::vector<std::string> good_lines(
      int n, const std::function<void(int, std::uint16_t, can::SamplePayload&)>& edit = {}) const {
    std::vector<std::string> lines;
    const test::Motion m;
    for (int k = 0; k < n; ++k) {
      const std::uint32_t us = static_cast<std::uint32_t>(k) * 500u;
      const double t = us * 1e-6;
      for (const ClusterConfig& c : config_.clusters) {
        const Channels y = test::exact_sample(c, t, m);
        can::SamplePayload p;
        p.counter = static_cast<std::uint16_t>(k);
        p.timestamp_us = us;
        const Vec3 phase = c.geometry.phase_at(t);
        for (int j = 0; j < 3; ++j) {
          p.phase[static_cast<std::size_t>(j)] = can::phase_to_fraction(phase[j]);
        }
        for (std::size_t ch = 0; ch < 21; ++ch) {
          p.counts[ch] = static_cast<std::int16_t>(
              std::nearbyint(y[static_cast<Eigen::Index>(ch)] / c.scale.lsb_mps2[ch]));
        }
        if (edit) edit(k, c.id, p);
        can::LogRecord r;
        r.timestamp_us = 1700000000000000ULL + us;
        r.set_interface("vcan0");
        r.frame = can::make_sample_frame(c.id, p);
        std::array<char, can::kMaxCandumpLine> buf{};
        lines.emplace_back(buf.data(), can::format_candump_line(r, buf));
      }
    }
    return lines;
  }

  fs::path write(const std::string& name, const std::vector<std::string>& lines) const {
    const fs::path p = dir_ / name;
    std::ofstream out(p);
    for (const auto& l : lines) out << l << '\n';
    return p;
  }

  std::vector<std::string> args(const fs::path& in, const fs::path& out) const {
    return {"--config", config_path_.string(), "--replay", in.string(), "--output", out.string()};
  }

  fs::path dir_;
  fs::path config_path_;
  Config config_;
};

TEST_F(CandumpReplay, CleanLogGivesTheSameRatesAsTheFrameContents) {
  const fs::path log = write("run.log", good_lines(40));
  const Result r = run_gyrolessd(args(log, dir_ / "rates.csv"));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("candump: 80 frames"), std::string::npos) << r.output;
  const auto rows = lines_of(dir_ / "rates.csv");
  ASSERT_EQ(rows.size(), 41u);
  const test::Motion m;
  // Quantised to 0.12 m/s^2 steps: the rate is still close to the truth.
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const auto f = fields_of(rows[i]);
    EXPECT_NEAR(f[0], static_cast<double>(i - 1) * 500e-6, 1e-9);
    EXPECT_NEAR(f[1], m.w.x(), 0.5) << rows[i];
    EXPECT_EQ(f[14], 0) << rows[i];  // quality good
  }
  // Detected by content too: a log without the .log name.
  const fs::path renamed = dir_ / "run.txt";
  fs::copy_file(log, renamed);
  const Result r2 = run_gyrolessd(args(renamed, dir_ / "rates2.csv"));
  ASSERT_EQ(r2.code, 0) << r2.output;
  EXPECT_EQ(lines_of(dir_ / "rates2.csv"), rows);
}

TEST_F(CandumpReplay, BadFramesAreRejectedWithTheirLineAndGoodOnesAllUsed) {
  std::vector<std::string> lines = good_lines(20);
  const std::vector<std::string> clean = lines;
  // After line 6 (cluster 2, k = 2): a copy with one data byte flipped (CRC), line 7.
  {
    std::string bad = lines[5];
    const std::size_t at = bad.find("##") + 3 + 2 * 30;  // data byte 30 (a count)
    bad[at] = bad[at] == '0' ? '1' : '0';
    lines.insert(lines.begin() + 6, bad);
  }
  // After line 11 (cluster 2, k = 4): the same frame again (counter repeat), line 12.
  lines.insert(lines.begin() + 11, lines[10]);
  // Line 20: a truncated line (odd number of hex digits).
  {
    const std::string& src = lines[19];
    lines.insert(lines.begin() + 19, src.substr(0, src.find("##") + 3 + 5));
  }
  const fs::path log = write("mixed.log", lines);
  const fs::path clean_log = write("clean.log", clean);
  const Result r = run_gyrolessd(args(log, dir_ / "rates.csv"));
  EXPECT_EQ(r.code, 65) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "rates.csv"));
  ASSERT_TRUE(fs::exists(dir_ / "rates.csv.partial"));
  const std::string name = log.string();
  EXPECT_NE(r.output.find(name + ":7: cluster 2: rejected frame: bad-crc"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find(name + ":12: cluster 2: rejected frame: counter-repeat"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find(name + ":20: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rejected frames by kind: bad-crc 1, counter-repeat 1"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("40 samples used, 3 bad rows"), std::string::npos) << r.output;
  // Every good frame was used: the partial result equals the clean log's result.
  const Result rc = run_gyrolessd(args(clean_log, dir_ / "clean.csv"));
  ASSERT_EQ(rc.code, 0) << rc.output;
  EXPECT_EQ(lines_of(dir_ / "rates.csv.partial"), lines_of(dir_ / "clean.csv"));
}

TEST_F(CandumpReplay, ATornTimestampCostsOneInstantOfOneCluster) {
  // Cluster 1's frame of instant 100 carries a timestamp 65 536 us ahead (valid CRC, counter in
  // sequence). It is rejected, and nothing else changes: every later instant fuses both
  // clusters at its own time (it used to cost 100 frames and then put cluster 1 2^32 us ahead,
  // never fused again).
  constexpr int kInstants = 300;
  const auto lines = good_lines(kInstants, [](int k, std::uint16_t id, can::SamplePayload& p) {
    if (k == 100 && id == 1) p.timestamp_us += 65536;
  });
  const fs::path log = write("torn.log", lines);
  const Result r = run_gyrolessd(args(log, dir_ / "rates.csv"));
  EXPECT_EQ(r.code, 65) << r.output;  // a rejected frame: the result stays .partial
  EXPECT_NE(r.output.find(log.string() + ":201: cluster 1: rejected frame: timestamp-jump"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("rejected frames by kind: timestamp-jump 1"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("1 lost (counter gaps)"), std::string::npos) << r.output;
  const auto rows = lines_of(dir_ / "rates.csv.partial");
  ASSERT_EQ(rows.size(), kInstants + 1u);
  int one_cluster = 0;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const auto f = fields_of(rows[i]);
    EXPECT_NEAR(f[0], static_cast<double>(i - 1) * 500e-6, 1e-9) << rows[i];
    if (f[13] == 1) {
      ++one_cluster;
      EXPECT_EQ(i - 1, 100u) << rows[i];
    } else {
      EXPECT_EQ(f[13], 2) << rows[i];
    }
  }
  EXPECT_EQ(one_cluster, 1);
}

TEST_F(CandumpReplay, OutputLogDecodesToTheRates) {
  const fs::path log = write("run.log", good_lines(40));
  ASSERT_EQ(run_gyrolessd(args(log, dir_ / "rates.csv")).code, 0);
  const Result r = run_gyrolessd(args(log, dir_ / "out.log"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = lines_of(dir_ / "rates.csv");

  std::ifstream in(dir_ / "out.log");
  can::CandumpReader reader(in, "out.log");
  can::LogRecord rec;
  std::string error;
  std::vector<can::RateState> states;
  std::map<std::uint16_t, std::vector<float>> canas;  // id -> values (deg/s, deg/s^2)
  int health = 0;
  for (;;) {
    const auto st = reader.next(rec, error);
    if (st == can::CandumpReader::Status::kEnd) break;
    ASSERT_EQ(st, can::CandumpReader::Status::kRecord) << error;
    EXPECT_EQ(rec.interface(), "can0");
    if (rec.frame.extended && (rec.frame.id >> 16) == can::kKindRateState) {
      can::RateState s;
      ASSERT_EQ(can::decode_rate_state(rec.frame, s), can::Reject::kNone);
      EXPECT_EQ(rec.frame.id & 0xFFu, 5u);  // node_id
      EXPECT_EQ(rec.timestamp_us, s.timestamp_us);  // sample time, us
      states.push_back(s);
    } else if (rec.frame.extended && (rec.frame.id >> 16) == can::kKindHealth) {
      can::Health h;
      ASSERT_EQ(can::decode_health(rec.frame, h), can::Reject::kNone);
      EXPECT_EQ(h.clusters_configured, 2);
      EXPECT_EQ(h.entries[0].cluster_id, 1);
      EXPECT_EQ(h.entries[1].cluster_id, 2);
      ++health;
    } else {
      can::CanasMessage msg;
      ASSERT_EQ(can::decode_canas_float(rec.frame, msg), can::Reject::kNone);
      EXPECT_EQ(msg.node_id, 5);
      canas[msg.id].push_back(msg.value);
    }
  }
  // 40 estimates, health every 0.01 s of sample time over 0 .. 0.0195 s: at 0 and 0.01.
  ASSERT_EQ(states.size(), rows.size() - 1);
  EXPECT_EQ(health, 2);
  constexpr double kDeg = 180.0 / kPi;
  const std::array<std::uint16_t, 6> ids = {304, 303, 305, 1801, 1800, 1802};
  for (const auto id : ids) ASSERT_EQ(canas[id].size(), states.size()) << id;
  for (std::size_t i = 0; i < states.size(); ++i) {
    const auto f = fields_of(rows[i + 1]);
    const can::RateState& s = states[i];
    // float32 on the wire: relative 2^-24, and RATES.csv's 9 digits.
    const auto near = [](double a, double b) { return std::abs(a - b) <= 1e-7 * (1.0 + std::abs(b)); };
    for (int a = 0; a < 3; ++a) {
      const auto ua = static_cast<std::size_t>(a);
      EXPECT_TRUE(near(s.w[ua], f[1 + ua])) << i << " " << s.w[ua] << " " << f[1 + ua];
      EXPECT_TRUE(near(s.alpha[ua], f[4 + ua])) << i;
      EXPECT_TRUE(near(s.w_sigma[ua], f[7 + ua])) << i;
      EXPECT_TRUE(near(s.alpha_sigma[ua], f[10 + ua])) << i;
      EXPECT_TRUE(near(canas[ids[ua]][i], f[1 + ua] * kDeg)) << i;
      EXPECT_TRUE(near(canas[ids[3 + ua]][i], f[4 + ua] * kDeg)) << i;
    }
    EXPECT_EQ(static_cast<double>(s.quality), f[14]);
    EXPECT_EQ(static_cast<double>(s.flags), f[15]);
    EXPECT_EQ(s.timestamp_us, static_cast<std::uint32_t>(std::llround(f[0] * 1e6)));
  }
  EXPECT_EQ(canas.count(312), 0u) << "no roll angle without the filter";
}

TEST_F(CandumpReplay, WithTheForwardFilterTheRollAngleGoesOutAsCanAerospace312) {
  std::ofstream(config_path_, std::ios::app) << "\n[filter]\nmode = \"forward\"\n";
  const fs::path log = write("run.log", good_lines(40));
  ASSERT_EQ(run_gyrolessd(args(log, dir_ / "rates.csv")).code, 0);
  const Result r = run_gyrolessd(args(log, dir_ / "out.log"));
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = lines_of(dir_ / "rates.csv");
  ASSERT_EQ(rows.size(), 41u);
  std::ifstream in(dir_ / "out.log");
  can::CandumpReader reader(in, "out.log");
  can::LogRecord rec;
  std::string error;
  std::vector<float> roll_deg;
  while (reader.next(rec, error) == can::CandumpReader::Status::kRecord) {
    can::CanasMessage msg;
    if (!rec.frame.extended && can::decode_canas_float(rec.frame, msg) == can::Reject::kNone &&
        msg.id == 312) {
      EXPECT_EQ(msg.message_code, static_cast<std::uint8_t>(roll_deg.size()));
      roll_deg.push_back(msg.value);
    }
  }
  ASSERT_EQ(roll_deg.size(), 40u);
  constexpr double kDeg = 180.0 / kPi;
  for (std::size_t i = 0; i < roll_deg.size(); ++i) {
    const auto f = fields_of(rows[i + 1]);  // ..., flags, roll, sigma_roll
    ASSERT_EQ(f.size(), 18u);
    EXPECT_NEAR(roll_deg[i], f[16] * kDeg, 1e-6 * (1.0 + std::abs(f[16] * kDeg))) << i;
  }
}

}  // namespace
}  // namespace gyroless
