// gyroless-cal end to end: simulate -> calibrate -> load, and its exit codes.
#include "gyroless/calibration/calibration_file.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace gyroless::calibration {
namespace {

namespace fs = std::filesystem;

int run(const std::string& args, const fs::path& err) {
  const std::string cmd = std::string(GYROLESS_CAL_PATH) + " " + args + " 2>" + err.string();
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gyroless-cal-test-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(Cli, SimulateCalibrateLoad) {
  const fs::path err = dir_ / "err.txt";
  ASSERT_EQ(run("-q simulate --out " + dir_.string() + " --segment-s 0.5 --seed 3 --cluster 2",
                err), 0) << slurp(err);
  ASSERT_TRUE(fs::exists(dir_ / "table.log"));
  ASSERT_TRUE(fs::exists(dir_ / "plan.toml"));
  ASSERT_TRUE(fs::exists(dir_ / "truth.toml"));
  const fs::path out = dir_ / "cluster-2.cal.toml";
  const fs::path report = dir_ / "report.md";
  const std::string common = "--recording " + (dir_ / "table.log").string() + " --plan " +
                             (dir_ / "plan.toml").string();
  ASSERT_EQ(run(common + " --cluster 2 --output " + out.string() + " --report " + report.string(),
                err), 0) << slurp(err);
  const std::string log = slurp(err);
  EXPECT_NE(log.find("iteration"), std::string::npos) << log;  // progress on stderr
  const ClusterCalibration c = load_calibration(out, 2);
  EXPECT_EQ(c.cluster_id, 2);
  EXPECT_EQ(c.recording_sha256.size(), 64u);
  const std::string rep = slurp(report);
  EXPECT_NE(rep.find(c.recording_sha256), std::string::npos);
  EXPECT_NE(rep.find("chi2/dof"), std::string::npos);
  EXPECT_NE(rep.find("CONVERGENCE"), std::string::npos);
  EXPECT_NE(rep.find("calibrated abs(g)"), std::string::npos);
  const std::string cal = slurp(out);
  EXPECT_NE(cal.find("format_version = 1"), std::string::npos);
  EXPECT_NE(cal.find("plan = \"plan.toml\""), std::string::npos);
  EXPECT_NE(cal.find("created_utc = \"20"), std::string::npos);

  // Exit codes: wrong cluster (78), missing option (64), no such recording (66),
  // an unobservable plan (65); nothing is written on failure.
  const fs::path out2 = dir_ / "x.cal.toml";
  EXPECT_EQ(run(common + " --cluster 3 --output " + out2.string(), err), 78);
  EXPECT_NE(slurp(err).find("the plan is for cluster 2"), std::string::npos) << slurp(err);
  EXPECT_EQ(run(common + " --output " + out2.string(), err), 64);
  EXPECT_EQ(run("--recording /nonexistent.log --plan " + (dir_ / "plan.toml").string() +
                    " --cluster 2 --output " + out2.string(), err), 66);
  const fs::path one = dir_ / "one";
  ASSERT_EQ(run("-q simulate --out " + one.string() + " --segment-s 0.3 --mounts 1 --cluster 2",
                err), 0);
  EXPECT_EQ(run("--recording " + (one / "table.log").string() + " --plan " +
                    (one / "plan.toml").string() + " --cluster 2 --output " + out2.string(), err),
            65);
  EXPECT_NE(slurp(err).find("unobservable"), std::string::npos) << slurp(err);
  EXPECT_FALSE(fs::exists(out2));
  EXPECT_EQ(run("--help", err), 0);

  // An output that is an input (the recording, the plan) or a special file is refused before
  // anything is written (exit 73); a FIFO or a device as an input is refused unread (66).
  const std::string plan_before = slurp(dir_ / "plan.toml");
  for (const fs::path& bad : {dir_ / "plan.toml", dir_ / "table.log"}) {
    EXPECT_EQ(run(common + " --cluster 2 --output " + bad.string(), err), 73) << bad;
    EXPECT_NE(slurp(err).find(bad.string() + ": refusing to write the output: it is the input"),
              std::string::npos)
        << slurp(err);
  }
  EXPECT_EQ(run(common + " --cluster 2 --output " + out2.string() + " --report " +
                    (dir_ / "plan.toml").string(), err), 73);
  EXPECT_EQ(slurp(dir_ / "plan.toml"), plan_before);
  EXPECT_EQ(run(common + " --cluster 2 --output /dev/null", err), 73);
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  EXPECT_EQ(run("--recording /dev/zero --plan " + (dir_ / "plan.toml").string() +
                    " --cluster 2 --output " + out2.string(), err), 66);
  EXPECT_NE(slurp(err).find("/dev/zero: cannot use as recording: it is a character device"),
            std::string::npos)
      << slurp(err);
  EXPECT_FALSE(fs::exists(out2));
}

}  // namespace
}  // namespace gyroless::calibration
