// Calibration files applied through the configuration: a cluster whose sensors have a known
// sensitivity matrix, bias and vibration amplitude error gives the exact rates once its
// calibration file is named in the config, and a wrong file is rejected with its line.
#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/pipeline/calibrations.hpp"
#include "gyroless/pipeline/pipeline.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

namespace gyroless {
namespace {

namespace fs = std::filesystem;

struct Files {
  fs::path dir;
  Files() {
    dir = fs::temp_directory_path() /
          ("gyroless-cal-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
           "-" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir);
  }
  ~Files() { fs::remove_all(dir); }
  fs::path write(const std::string& name, const std::string& text) const {
    const fs::path p = dir / name;
    std::ofstream(p) << text;
    return p;
  }
};

/// A fit result with the paper's error levels drawn from a fixed seed (3 % scale, 1 %
/// cross-axis and misalignment, 0.05 m/s^2 bias) and an amplitude x frequency factor.
calibration::CalibrationResult known_errors(std::uint16_t id) {
  std::mt19937_64 rng(20261214);
  std::normal_distribution<double> n01(0.0, 1.0);
  calibration::CalibrationResult r;
  r.cluster_id = id;
  for (auto& s : r.sensors) {
    Mat3 e;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) e(a, b) = (a == b ? 0.03 : 0.01) * n01(rng);
    s.sensitivity = Mat3::Identity() + e;
    s.bias_mps2 = Vec3(n01(rng), n01(rng), n01(rng)) * 0.05;
    s.scale_factor = s.sensitivity.diagonal();
  }
  r.vibration_factor = Vec3(1.01, 0.985, 1.02);
  r.termination = "CONVERGENCE";
  return r;
}

/// y = S_i f_i + b_i for every sensor: what the miscalibrated cluster outputs.
Channels distort(const calibration::CalibrationResult& r, const Channels& f) {
  Channels y = f;
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    y.segment<3>(3 * i) = r.sensors[ui].sensitivity * f.segment<3>(3 * i) + r.sensors[ui].bias_mps2;
  }
  return y;
}

std::string config_text(const std::string& calibration_line) {
  std::string t = test::two_cluster_toml("gls");
  const std::string anchor = "frequency_hz = 1024.0\n[[cluster]]\nid = 2\n";
  t.replace(t.find(anchor), anchor.size(),
            "frequency_hz = 1024.0\n" + calibration_line + "[[cluster]]\nid = 2\n");
  return t;
}

/// Runs both clusters through a pipeline for 16 instants; cluster 1 outputs `y1(c, t)`.
template <typename F>
Vec3 worst_rate_error(const Config& cfg, F y1, const test::Motion& m) {
  Pipeline p(cfg);
  double worst = 0.0;
  int usable = 0;
  for (int k = 0; k < 16; ++k) {
    const double t = test::sample_time(k);
    p.push(1, t, y1(cfg.clusters[0], t));
    const auto r = p.push(2, t, test::exact_sample(cfg.clusters[1], t, m));
    (void)r;
    if (const Estimate* e = p.flush(); e != nullptr && e->usable()) {
      worst = std::max(worst, (e->w - m.w).cwiseAbs().maxCoeff());
      ++usable;
    }
  }
  EXPECT_GE(usable, 12) << "too few usable estimates to judge";
  return Vec3::Constant(worst);
}

TEST(Calibrations, CorrectedClusterGivesTheExactRates) {
  Files files;
  const calibration::CalibrationResult truth = known_errors(1);
  calibration::CalibrationFileInfo info;
  info.recording = "table.log";
  info.recording_sha256 = std::string(64, '0');
  info.created_utc = "2026-12-14T00:00:00Z";
  files.write("cluster-1.cal.toml", calibration::format_calibration_file(truth, info));
  const fs::path cfg_path = files.write("gyro.toml", config_text("calibration = \"cluster-1.cal.toml\"\n"));

  Config cfg = load_config(cfg_path);
  const Config nominal = cfg;  // what the cluster would assume without the calibration
  ASSERT_TRUE(apply_calibrations(cfg).empty());
  ASSERT_EQ(calibrated_clusters(cfg), 1u);
  EXPECT_FALSE(cfg.clusters[1].correction.has_value());
  for (int j = 0; j < 3; ++j) {
    EXPECT_DOUBLE_EQ(cfg.clusters[0].geometry.amplitude_m[j],
                     nominal.clusters[0].geometry.amplitude_m[j] * truth.vibration_factor[j]);
  }

  const test::Motion m;
  // The real cluster: vibration amplitudes off by the factor, every sensor miscalibrated.
  const auto raw = [&](const ClusterConfig& c, double t) {
    ClusterConfig real = c;
    real.geometry = cfg.clusters[0].geometry;  // the true amplitudes
    return distort(truth, test::exact_sample(real, t, m));
  };
  // Noise-free data: with the calibration the estimate is exact to round-off ...
  EXPECT_LT(worst_rate_error(cfg, raw, m)[0], 1e-8);
  // ... and without it the same data are visibly wrong (the test can fail).
  EXPECT_GT(worst_rate_error(nominal, raw, m)[0], 1e-3);
}

TEST(Calibrations, WrongFileIsRejectedAndTheConfigurationKept) {
  Files files;
  calibration::CalibrationFileInfo info;
  info.recording = "table.log";
  info.recording_sha256 = std::string(64, '0');
  info.created_utc = "2026-12-14T00:00:00Z";
  // A calibration of cluster 7 named for cluster 1.
  files.write("other.cal.toml", calibration::format_calibration_file(known_errors(7), info));
  const std::string text = config_text("calibration = \"other.cal.toml\"\n");
  const fs::path cfg_path = files.write("gyro.toml", text);
  Config cfg = load_config(cfg_path);
  const auto problems = apply_calibrations(cfg);
  ASSERT_EQ(problems.size(), 1u);
  const std::string msg = problems[0].to_string();
  EXPECT_NE(msg.find("gyro.toml:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("other.cal.toml"), std::string::npos) << msg;
  EXPECT_NE(msg.find("cluster 1"), std::string::npos) << msg;
  // At the `calibration` key (FILE:LINE:COLUMN), not the [[cluster]] header.
  EXPECT_EQ(problems[0].line, cfg.clusters[0].calibration_line);
  EXPECT_GT(problems[0].line, cfg.clusters[0].line);
  EXPECT_EQ(problems[0].column, 1);
  EXPECT_EQ(calibrated_clusters(cfg), 0u);

  // A missing file names itself too.
  const fs::path missing = files.write("gyro2.toml", config_text("calibration = \"nope.cal.toml\"\n"));
  Config cfg2 = load_config(missing);
  const auto p2 = apply_calibrations(cfg2);
  ASSERT_EQ(p2.size(), 1u);
  EXPECT_NE(p2[0].to_string().find("nope.cal.toml"), std::string::npos) << p2[0].to_string();
}

}  // namespace
}  // namespace gyroless
