// The plan file, the encoder frame, SHA-256 and the calibration file loader
// (docs/calibration.md). The recording reader's bad input is recording_io_test.cpp.
#include "io_test_support.hpp"

#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/calibration/plan.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/sha256.hpp"
#include "gyroless/calibration/simulate.hpp"
#include "gyroless/can/candump.hpp"
#include "gyroless/can/sample.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>


namespace gyroless::calibration {
namespace {

using namespace io_test;

// ---- plan ---------------------------------------------------------------------------------

TEST(Plan, RoundTripsAndConvertsUnitsAtTheEdge) {
  const std::string text = good_plan_text();
  const TestPlan p = parse_plan_text(text, "plan.toml");
  EXPECT_EQ(p.mounts.size(), 3u);
  EXPECT_EQ(p.segments.size(), 24u);
  EXPECT_NEAR(p.segments[0].tilt_rad, kPi / 2.0, 1e-12);
  EXPECT_EQ(p.segments[0].line, line_of(text, "[[segment]]"));
  const std::string deg = "format_version = 1\ncluster_id = 3\n[[mount]]\nname = \"a\"\n"
                          "axis = \"-y\"\n[[segment]]\nmount = \"a\"\nstart_s = 1\nend_s = 2\n"
                          "tilt_deg = 45\nrate_deg_s = 180\n";
  const TestPlan q = parse_plan_text(deg, "deg.toml");
  EXPECT_EQ(q.cluster_id, 3);
  EXPECT_NEAR(q.segments[0].rate_radps, kPi, 1e-12);
  EXPECT_NEAR(q.segments[0].tilt_rad, kPi / 4.0, 1e-12);
  EXPECT_TRUE((q.mounts[0].table_from_cluster * -Vec3::UnitY()).isApprox(Vec3::UnitZ()));
  for (const char* a : {"+x", "-x", "+y", "-y", "+z", "-z"}) {
    const Mat3 r = *axis_mount_rotation(a);
    const Vec3 e = (a[0] == '+' ? 1.0 : -1.0) * Vec3::Unit(a[1] - 'x');
    EXPECT_TRUE((r * e).isApprox(Vec3::UnitZ())) << a;
  }
}

TEST(Plan, ErrorsNameFileAndLine) {
  const std::string text = good_plan_text();
  struct Case {
    std::string text;
    std::string needle;  // the line that must be named
    std::string why;
  };
  const int seg = line_of(text, "[[segment]]");
  const std::vector<Case> cases = {
      {replace(text, "mount = \"axis+x\"\nstart_s", "mount = \"nope\"\nstart_s"),
       "mount = \"nope\"", "which no [[mount]] defines"},
      {replace(text, "rate_rad_s = 0\n", "rate_rad_s = 0\nrate_deg_s = 0\n"), "[[segment]]",
       "exactly one of"},
      {replace(text, "rate_rad_s = 0\n", ""), "[[segment]]", "exactly one of"},
      {replace(text, "tilt_deg = 90\n", "tilt_deg = 90\nspeed = 3\n"), "speed = 3",
       "unknown key"},
      {replace(text, "format_version = 1", "format_version = 2"), "format_version",
       "outside 1 .. 1"},
      {replace(text, "axis = \"+x\"", "axis = \"x\""), "axis = \"x\"", "is not one of"},
      {replace(text, "end_s = 0.7", "end_s = 1.0"), "", "overlaps"},
      {replace(text, "local_g_mps2 = 9.80665", "local_g_mps2 = 1"), "local_g_mps2",
       "not a local gravity"},
      {text + "[[mount]]\nname = \"spare\"\naxis = \"-z\"\n", "name = \"spare\"", "used by no segment"},
      {replace(text, "cluster_id = 1", "cluster_id = [1"), "", ""},  // TOML syntax
  };
  (void)seg;
  for (const Case& c : cases) {
    CalibrationError::Kind kind{};
    const std::string w = error_of([&] { parse_plan_text(c.text, "plan.toml"); }, &kind);
    EXPECT_EQ(kind, CalibrationError::Kind::kPlan) << w;
    EXPECT_NE(w.find(c.why), std::string::npos) << w;
    if (!c.needle.empty() && c.needle != "[[segment]]") {
      int line = line_of(c.text, c.needle);
      if (c.needle == "name = \"spare\"") line -= 1;  // the [[mount]] header
      EXPECT_EQ(w.rfind("plan.toml:" + std::to_string(line) + ":", 0), 0u) << w;
    } else {
      EXPECT_EQ(w.rfind("plan.toml:", 0), 0u) << w;
    }
  }
  CalibrationError::Kind kind{};
  const std::string missing = error_of([] { parse_plan("/nonexistent/plan.toml"); }, &kind);
  EXPECT_EQ(kind, CalibrationError::Kind::kInput);
  EXPECT_NE(missing.find("/nonexistent/plan.toml"), std::string::npos);
}

// ---- small pieces -------------------------------------------------------------------------

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(EncoderFrame, RoundTripAndRejections) {
  EncoderReading r;
  r.counter = 513;
  r.angle_valid = true;
  r.rate_valid = true;
  r.angle_rad = 4.0;
  r.rate_radps = -12.345678;
  const can::Frame f = make_encoder_frame(7, r);
  EXPECT_EQ(f.id, 0x03400007u);
  ASSERT_TRUE(can::is_well_formed(f));
  std::string why;
  const auto d = decode_encoder_frame(f, 7, &why);
  ASSERT_TRUE(d) << why;
  EXPECT_EQ(d->counter, 513);
  EXPECT_NEAR(d->angle_rad, 4.0, 2.0 * kPi / 4294967296.0);
  EXPECT_NEAR(d->rate_radps, -12.345678, 1e-6);
  EXPECT_FALSE(decode_encoder_frame(f, 8, &why));  // another table: not ours, no reason
  EXPECT_TRUE(why.empty());
  can::Frame bad = f;
  bad.data[0] = 2;
  EXPECT_FALSE(decode_encoder_frame(bad, 7, &why));
  EXPECT_NE(why.find("version"), std::string::npos);
  bad = f;
  bad.data[1] |= 0x80;
  why.clear();
  EXPECT_FALSE(decode_encoder_frame(bad, 7, &why));
  EXPECT_NE(why.find("reserved"), std::string::npos);
}

// ---- calibration file ---------------------------------------------------------------------

TEST(CalibrationFile, RoundTripAndCorrection) {
  const CalibrationResult r = small_fit();
  CalibrationFileInfo info;
  info.recording = "table.log";
  info.recording_sha256 = std::string(64, 'a');
  info.created_utc = utc_now();
  const std::string text = format_calibration_file(r, info);
  const ClusterCalibration c = load_calibration_text(text, "c.toml", 4);
  EXPECT_EQ(c.cluster_id, 4);
  EXPECT_EQ(c.format_version, 1);
  EXPECT_EQ(c.recording_sha256, info.recording_sha256);
  Channels y;
  for (int k = 0; k < kChannels; ++k) y[k] = 0.37 * k - 3.0;
  Channels corrected = y;
  c.correct(corrected);
  for (std::size_t i = 0; i < kSensors; ++i) {
    EXPECT_EQ(c.sensitivity[i], r.sensors[i].sensitivity);  // 17 digits: exact
    const Vec3 expect = r.sensors[i].sensitivity.inverse() *
                        (y.segment<3>(3 * static_cast<Eigen::Index>(i)) - r.sensors[i].bias_mps2);
    EXPECT_TRUE(corrected.segment<3>(3 * static_cast<Eigen::Index>(i)).isApprox(expect, 1e-14));
  }
  const ClusterGeometry g = c.corrected_geometry(ClusterGeometry{});
  ASSERT_TRUE(r.spacing_m);
  ASSERT_TRUE(c.spacing_m);
  for (int j = 0; j < 3; ++j) {
    EXPECT_DOUBLE_EQ(g.amplitude_m[j], 0.00254 * r.vibration_factor[j]);
    EXPECT_EQ(g.spacing_m[j], (*r.spacing_m)[j]);  // the fitted lever arms reach the daemon
    EXPECT_EQ(c.spacing_sigma_m[j], r.spacing_sigma_m[j]);
  }
  // A file without [geometry] (written before the spacings were fitted) keeps the configured.
  const std::string no_geo = text.substr(0, text.find("[geometry]")) +
                             text.substr(text.find("[sensor.F0]"));
  const ClusterCalibration old = load_calibration_text(no_geo, "old.toml", 4);
  EXPECT_FALSE(old.spacing_m);
  EXPECT_EQ(old.corrected_geometry(ClusterGeometry{}).spacing_m, ClusterGeometry{}.spacing_m);
  const SensorUncertainty raw{};
  const SensorUncertainty u = c.residual_uncertainty(raw);
  EXPECT_EQ(u.noise_mps2, raw.noise_mps2);
  EXPECT_EQ(u.adc_lsb_mps2, raw.adc_lsb_mps2);
  EXPECT_GT(u.scale_sigma, 0.0);
  EXPECT_LT(u.scale_sigma, 0.003);  // far below the raw 3 %
  EXPECT_GT(u.cross_axis_sigma, 0.0);
  EXPECT_LT(u.cross_axis_sigma, 0.003);
  EXPECT_GT(u.bias_sigma_mps2, 0.0);
}

TEST(CalibrationFile, LoaderErrorsNameFileLineAndReason) {
  const std::string text = format_calibration_file(small_fit(), CalibrationFileInfo{});
  struct Case {
    std::string text;
    std::string needle;
    std::string why;
  };
  const std::string first_s = text.substr(text.find("sensitivity = ["));
  const std::string first_line = first_s.substr(0, first_s.find('\n'));
  const std::string first_b = text.substr(text.find("bias_mps2 = ["));
  const std::string b_line = first_b.substr(0, first_b.find('\n'));
  const std::string first_sp = text.substr(text.find("spacing_m = ["));
  const std::string sp_line = first_sp.substr(0, first_sp.find('\n'));
  const std::vector<Case> cases = {
      {replace(text, "cluster_id = 4", "cluster_id = 5"), "cluster_id = 5", "calibration of cluster 5"},
      {replace(text, "format_version = 1", "format_version = 2"), "format_version", "not supported"},
      {replace(text, b_line + "\n", ""), "[sensor.F0]", "missing key \"bias_mps2\""},
      {replace(text, b_line, "bias_mps2 = [nan, 0, 0]"), "bias_mps2 = [nan", "must be finite"},
      {replace(text, first_line, "sensitivity = [1, 0, 0, 0, 1, 0, 0, 0, 0]"),
       "sensitivity = [1, 0, 0, 0, 1, 0, 0, 0, 0]", "singular"},
      {replace(text, sp_line, "spacing_m = [0.05, -0.05, 0.05]"), "spacing_m = [0.05, -0.05",
       "spacing_m must be > 0"},
  };
  for (const Case& c : cases) {
    CalibrationError::Kind kind{};
    const std::string w = error_of([&] { load_calibration_text(c.text, "c.toml", 4); }, &kind);
    EXPECT_EQ(kind, CalibrationError::Kind::kFile) << w;
    EXPECT_NE(w.find(c.why), std::string::npos) << w;
    EXPECT_EQ(w.rfind("c.toml:" + std::to_string(line_of(c.text, c.needle)) + ":", 0), 0u) << w;
  }
  CalibrationError::Kind kind{};
  error_of([] { load_calibration("/nonexistent/c.toml", 1); }, &kind);
  EXPECT_EQ(kind, CalibrationError::Kind::kInput);
}

}  // namespace
}  // namespace gyroless::calibration
