// End-to-end, with the motion-model filter ([filter] mode): the roll columns, the smoother
// refused where it cannot run, and the replay summary of what the filter did.
#include "gyrolessd_fixture.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

namespace gyroless {
namespace {

using namespace e2e;  // the harness

TEST_F(Gyrolessd, TheSmootherIsRefusedLiveAndForACandumpOutput) {
  // It needs the whole recording before its first estimate: live it is a configuration error
  // (78, before any socket is opened), and a replay to a candump log cannot create its output.
  write_config(test::two_cluster_toml("gls") + "\n[filter]\nmode = \"smoother\"\n");
  const Result live = run_gyrolessd({"--config", config_.string()});
  EXPECT_EQ(live.code, 78) << live.output;
  EXPECT_NE(live.output.find("runs with --replay only"), std::string::npos) << live.output;
  write_samples(exact_rows(load_config(config_), 4));
  const fs::path log = dir_ / "out.log";
  const Result replay = run_gyrolessd({"--config", config_.string(), "--replay",
                                       samples_.string(), "--output", log.string()});
  EXPECT_EQ(replay.code, 73) << replay.output;
  EXPECT_NE(replay.output.find("writes RATES.csv only"), std::string::npos) << replay.output;
  EXPECT_FALSE(fs::exists(log));
  EXPECT_FALSE(fs::exists(fs::path(log.string() + ".partial")));
}


TEST_F(Gyrolessd, TheFilterAddsTheRollColumnsAndKeepsOneRowPerInstant) {
  for (const char* mode : {"forward", "smoother"}) {
    const Config cfg =
        write_config(test::two_cluster_toml("gls") + "\n[filter]\nmode = \"" + mode + "\"\n");
    write_samples(exact_rows(cfg, 40));
    const Result r = run_replay();
    ASSERT_EQ(r.code, 0) << mode << ": " << r.output;
    std::ifstream in(rates_);
    std::string header, line;
    std::getline(in, header);
    EXPECT_EQ(header, std::string(kRatesHeader) + ",roll,sigma_roll") << mode;
    int rows = 0;
    while (std::getline(in, line)) ++rows;
    EXPECT_EQ(rows, 40) << mode;
  }
}


TEST_F(Gyrolessd, TheSummarySaysWhatTheFilterDidAndWarnsWhenItsModelExplainsNothing) {
  // A constant rate the model predicts: the summary counts the fused estimates, none opened,
  // and no warning. Samples that hold w fixed while claiming alpha of a few hundred rad/s^2
  // (what miscalibrated alpha channels look like): opened on nearly every step, a warning,
  // with the forward filter and with the smoother (whose forward pass it is).
  const std::string toml = test::two_cluster_toml("gls") + "\n[filter]\nmode = \"forward\"\n";
  const Config cfg = write_config(toml);
  motion_.alpha = Vec3::Zero();
  write_samples(exact_rows(cfg, 300));
  Result r = run_replay();
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("filter: 300 estimates fused, 0 with the process noise opened (0.0 %), 1 restarts"),
            std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("does not explain"), std::string::npos) << r.output;

  motion_.alpha = 100.0 * Motion{}.alpha;
  write_samples(exact_rows(cfg, 300));
  r = run_replay();
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("[warning] filter: the process noise was opened on"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("the motion model does not explain them"), std::string::npos) << r.output;
  // The smoother's forward pass is the same filter: the same counts and the same warning.
  write_config(test::two_cluster_toml("gls") + "\n[filter]\nmode = \"smoother\"\n");
  const Result smoothed = run_replay();
  ASSERT_EQ(smoothed.code, 0) << smoothed.output;
  const auto filter_line = [](const std::string& out) {
    const std::size_t at = out.find("filter: 300 estimates fused");
    return at == std::string::npos ? std::string() : out.substr(at, out.find('\n', at) - at);
  };
  EXPECT_FALSE(filter_line(r.output).empty()) << r.output;
  EXPECT_EQ(filter_line(smoothed.output), filter_line(r.output)) << smoothed.output;
  EXPECT_NE(smoothed.output.find("[warning] filter: the process noise was opened on"), std::string::npos)
      << smoothed.output;

  // Without the filter, no filter line.
  write_config(test::two_cluster_toml("gls"));
  r = run_replay();
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output.find("filter: "), std::string::npos) << r.output;
}

}  // namespace
}  // namespace gyroless
