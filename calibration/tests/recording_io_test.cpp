// The recording reader on bad input: the wrong cluster, saturated and empty segments, corrupt
// frames, the sensor clock's wrap, and the table encoder against the data (docs/calibration.md).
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

// ---- recordings: bad input ----------------------------------------------------------------

TEST(Recording, WrongClusterIsAnErrorThatNamesBoth) {
  const Sim s = simulate();
  const TestPlan other = parse_plan_text(good_plan_text(0.5, 9), "plan9.toml");
  CalibrationError::Kind kind{};
  const std::string w = error_of([&] { read_recording_text(s.log, "table.log", other); }, &kind);
  EXPECT_EQ(kind, CalibrationError::Kind::kData);
  EXPECT_NE(w.find("no sample frames of cluster 9"), std::string::npos) << w;
  EXPECT_NE(w.find("cluster(s) 1"), std::string::npos) << w;
  const std::string e = error_of([&] { read_recording_text("", "empty.log", s.plan); });
  EXPECT_NE(e.find("empty.log: no sample frames at all"), std::string::npos) << e;
}

TEST(Recording, SaturatedSegmentsAreNamedWithTheirPlanLine) {
  // A +-25 g ADC cannot hold the vibrators' Coriolis term at 25 rad/s (~80 g).
  std::string text = replace(good_plan_text(), "sensitivity_v_per_g = 0.0125", "sensitivity_v_per_g = 0.2");
  const TestPlan plan = parse_plan_text(text, "plan.toml");
  const TableTruth truth = draw_table_truth(plan, kPaper, 2, 0);
  const std::string log = simulate_recording(plan, truth, TableSimOptions{});
  const std::string w = error_of([&] { read_recording_text(log, "table.log", plan); });
  EXPECT_NE(w.find("saturated"), std::string::npos) << w;
  // The first 25 rad/s segment of the first mount is the 7th segment.
  EXPECT_NE(w.find(plan.describe_segment(6)), std::string::npos) << w;
  EXPECT_EQ(w.find(plan.describe_segment(0) + ":"), std::string::npos) << w;  // static ones fine
  EXPECT_NE(w.find("table.log:"), std::string::npos) << w;  // the first saturated line
}

TEST(Recording, SegmentWithoutDataIsAnError) {
  const Sim s = simulate();
  const std::string text = good_plan_text() +
                           "[[segment]]\nmount = \"axis+z\"\nstart_s = 500\nend_s = 501\n"
                           "tilt_deg = 90\nrate_rad_s = 0\n";
  const TestPlan plan = parse_plan_text(text, "plan.toml");
  const std::string w = error_of([&] { read_recording_text(s.log, "table.log", plan); });
  EXPECT_NE(w.find(plan.describe_segment(24) + ": only 0 samples"), std::string::npos) << w;
}

TEST(Recording, CorruptFramesAreCountedAndWarnedNotFitted) {
  Sim s = simulate();
  // Flip a data byte of 5 frames (the CRC catches them) and add a garbage line.
  std::size_t pos = 0;
  int flipped = 0;
  for (int k = 0; k < 4000 && flipped < 5; ++k) {
    pos = s.log.find('\n', pos + 1);
    if (k % 700 == 699) {
      const std::size_t hash = s.log.rfind("##1", pos);
      char& c = s.log[hash + 40];
      c = c == '0' ? '1' : '0';
      ++flipped;
    }
  }
  s.log += "this is not a candump line\n";
  const Recording rec = read_recording_text(s.log, "table.log", s.plan);
  EXPECT_EQ(rec.report.rejected, 5u);
  EXPECT_EQ(rec.report.bad_lines, 1u);
  bool warned = false;
  for (const std::string& w : rec.report.warnings) warned = warned || w.find("rejected") != std::string::npos;
  EXPECT_TRUE(warned);
  const CalibrationResult r = calibrate(s.plan, rec.segments);
  EXPECT_EQ(r.termination, "CONVERGENCE");
}

TEST(Recording, ASegmentWithFivePercentCorruptFramesIsAnErrorNamingIt) {
  // A bad CRC hides the frame's own time stamp: it is placed in its segment by its candump
  // line time. 5 % of one segment's frames corrupted: more than the 1 % allowed, exit 65
  // (kData) naming that segment and the first corrupt line; 1 in 200 (0.5 %) only warns, and
  // the warning names the segment.
  for (const std::size_t every : {std::size_t{20}, std::size_t{200}}) {
    Sim s = simulate();
    const std::size_t k = 6;
    const PlanSegment& seg = s.plan.segments[k];
    std::size_t pos = 0, n = 0, flipped = 0, first_line = 0, line = 0;
    while (pos < s.log.size()) {
      const std::size_t end = s.log.find('\n', pos);
      ++line;
      const double t = std::strtod(s.log.c_str() + pos + 1, nullptr);  // "(sss.uuuuuu) ..."
      const std::size_t hash = s.log.find("##1", pos);
      // Clear of the edges: which segment a frame on an edge belongs to is not the point.
      if (t > seg.start_s + 0.001 && t < seg.end_s - 0.001 && hash < end && n++ % every == 0) {
        char& c = s.log[hash + 40];
        c = c == '0' ? '1' : '0';
        ++flipped;
        if (first_line == 0) first_line = line;
      }
      pos = end == std::string::npos ? s.log.size() : end + 1;
    }
    ASSERT_GT(flipped, 4u) << every;
    const std::string where = "table.log:" + std::to_string(first_line);
    if (every == 20) {
      CalibrationError::Kind kind{};
      const std::string w = error_of([&] { read_recording_text(s.log, "table.log", s.plan); }, &kind);
      EXPECT_EQ(kind, CalibrationError::Kind::kData);
      EXPECT_NE(w.find(s.plan.describe_segment(k) + ": " + std::to_string(flipped) + " of "),
                std::string::npos) << w;
      EXPECT_NE(w.find("rejected by the intake (first at " + where + ")"), std::string::npos) << w;
      EXPECT_EQ(w.find(s.plan.describe_segment(k + 1) + ":"), std::string::npos) << w;
    } else {
      const Recording rec = read_recording_text(s.log, "table.log", s.plan);
      EXPECT_EQ(rec.report.rejected, flipped);
      EXPECT_EQ(rec.report.segments[k].rejected, flipped);
      bool named = false;
      for (const std::string& w : rec.report.warnings)
        named = named || (w.find(s.plan.describe_segment(k) + ": " + std::to_string(flipped)) == 0 &&
                          w.find(where) != std::string::npos);
      EXPECT_TRUE(named);
    }
  }
}

TEST(Recording, PlanTimesContinueAcrossAWrapOfTheSensorClock) {
  // The sensor's 32-bit microsecond clock wraps in the middle of segment 3: every sample
  // frame's stamp (and its log line time) is shifted by 2^32 us - t_wrap, and the plan's times
  // are written on the extended clock (the same shift, no modulo). Every segment must get the
  // samples it gets unshifted, and a frame rejected after the wrap (a counter jump with a valid
  // CRC) must be counted in its own segment from its own raw stamp.
  const Sim s = simulate();
  const std::size_t straddling = 3, late = 6;
  const double t_wrap = 0.5 * (s.plan.segments[straddling].start_s + s.plan.segments[straddling].end_s);
  const std::uint64_t shift_us = (std::uint64_t{1} << 32) - static_cast<std::uint64_t>(std::llround(t_wrap * 1e6));
  const PlanSegment& late_seg = s.plan.segments[late];
  std::string shifted;
  bool inserted = false;
  std::size_t pos = 0;
  char buf[can::kMaxCandumpLine];
  while (pos < s.log.size()) {
    const std::size_t end = std::min(s.log.find('\n', pos), s.log.size());
    can::LogRecord rec;
    ASSERT_EQ(can::parse_candump_line(std::string_view(s.log).substr(pos, end - pos), rec),
              can::LogError::kNone);
    pos = end + 1;
    can::SamplePayload p;
    ASSERT_EQ(can::decode_sample_payload(s.plan.cluster_id, rec.frame.payload(), p), can::Reject::kNone);
    const double t = static_cast<double>(p.timestamp_us) * 1e-6;
    p.timestamp_us = static_cast<std::uint32_t>((p.timestamp_us + shift_us) & 0xFFFFFFFFu);
    rec.timestamp_us += shift_us;
    rec.frame = can::make_sample_frame(s.plan.cluster_id, p);
    shifted.append(buf, can::format_candump_line(rec, buf));
    shifted += '\n';
    if (!inserted && t > 0.5 * (late_seg.start_s + late_seg.end_s)) {
      p.counter = static_cast<std::uint16_t>(p.counter + 1000);  // valid CRC, out of sequence
      rec.frame = can::make_sample_frame(s.plan.cluster_id, p);
      shifted.append(buf, can::format_candump_line(rec, buf));
      shifted += '\n';
      inserted = true;
    }
  }
  ASSERT_TRUE(inserted);
  TestPlan plan = s.plan;
  for (PlanSegment& seg : plan.segments) {
    seg.start_s += static_cast<double>(shift_us) * 1e-6;
    seg.end_s += static_cast<double>(shift_us) * 1e-6;
  }
  const double wrap_s = static_cast<double>(std::uint64_t{1} << 32) * 1e-6;
  ASSERT_LT(plan.segments[straddling].start_s, wrap_s);
  ASSERT_GT(plan.segments[straddling].end_s, wrap_s);
  const Recording ref = read_recording_text(s.log, "table.log", s.plan);
  const Recording rec = read_recording_text(shifted, "table.log", plan);
  ASSERT_EQ(rec.report.segments.size(), ref.report.segments.size());
  for (std::size_t k = 0; k < ref.report.segments.size(); ++k) {
    // A sample exactly on a segment's edge may fall either side once the times are ~4295 s
    // (the double's last bit): one sample either way, no more.
    EXPECT_LE(std::abs(static_cast<long>(rec.report.segments[k].samples) -
                       static_cast<long>(ref.report.segments[k].samples)), 1) << "segment " << k;
    EXPECT_EQ(rec.report.segments[k].rejected, k == late ? 1u : 0u) << "segment " << k;
  }
  EXPECT_EQ(rec.report.rejected, 1u);
}

TEST(Recording, TheEncoderRateIsAMeasurementAndTheDataAgree) {
  TableSimOptions so;
  so.encoder = true;
  so.rate_error = 0.02;  // the table really turns 2 % faster than the plan says
  const Sim s = simulate(1.0, 1, so);
  const Recording rec = read_recording_text(s.log, "table.log", s.plan);
  EXPECT_GT(rec.report.encoder_frames, 0u);
  std::size_t from_encoder = 0;
  for (std::size_t k = 0; k < s.plan.segments.size(); ++k) {
    const SegmentReport& sr = rec.report.segments[k];
    if (s.plan.segments[k].is_static()) continue;
    EXPECT_EQ(sr.rate_source, "encoder");
    EXPECT_NEAR(sr.rate_radps, 1.02 * s.plan.segments[k].rate_radps, 1e-5);
    ASSERT_TRUE(rec.segments[k].encoder_rate_radps);
    EXPECT_GE(rec.segments[k].encoder_rate_sigma_radps, 1e-6);  // the frame's resolution
    ++from_encoder;
  }
  EXPECT_EQ(from_encoder, 12u);
  bool warned = false;
  for (const std::string& w : rec.report.warnings) warned = warned || w.find("using the encoder") != std::string::npos;
  EXPECT_TRUE(warned);
  const CalibrationResult r = calibrate(s.plan, rec.segments, {}, statistics_source(s.plan, rec));
  EXPECT_NEAR(r.chi2_per_dof(), 1.0, 5.0 * std::sqrt(2.0 / r.dof));
  for (std::size_t k = 0; k < s.plan.segments.size(); ++k) {
    const SegmentFit& f = r.segments[k];
    if (s.plan.segments[k].is_static()) continue;
    ASSERT_TRUE(f.rate_fitted);
    ASSERT_TRUE(f.encoder_rate_radps);
    // The encoder (1 urad/s) is far more precise than the data: the fit stays on it.
    EXPECT_NEAR(f.rate_radps, *f.encoder_rate_radps, 5.0 * f.encoder_rate_sigma_radps);
    EXPECT_LE(f.rate_sigma_radps, f.encoder_rate_sigma_radps * r.sigma_scale * 1.0001);
  }
  for (const std::string& w : r.warnings) EXPECT_EQ(w.find("sigma apart"), std::string::npos) << w;
  // Without the encoder frames the rates come from the data (gravity turning in the cluster
  // frame), and the 2 % the plan is off by is reported per segment.
  const Sim t = simulate(1.0, 1, [] { TableSimOptions o; o.rate_error = 0.02; return o; }());
  const Recording trec = read_recording_text(t.log, "t.log", t.plan);
  const CalibrationResult fitted = calibrate(t.plan, trec.segments, {}, statistics_source(t.plan, trec));
  EXPECT_GE(fitted.passes, 2);
  EXPECT_NEAR(fitted.chi2_per_dof(), 1.0, 5.0 * std::sqrt(2.0 / fitted.dof));
  EXPECT_TRUE(fitted.model.failures.empty());
  std::size_t named = 0;
  for (const std::string& w : fitted.warnings) named += w.find("the plan says") != std::string::npos;
  EXPECT_EQ(named, 12u);
  for (std::size_t k = 0; k < t.plan.segments.size(); ++k) {
    if (t.plan.segments[k].is_static()) continue;
    const SegmentFit& f = fitted.segments[k];
    EXPECT_NEAR(f.rate_radps, 1.02 * t.plan.segments[k].rate_radps, 4.0 * f.rate_sigma_radps);
  }
  // Without the rebuild (one pass, rates to first order only), a 2 % correction is beyond the
  // linear reach: a warning, never a silent fit.
  const CalibrationResult once = calibrate(t.plan, trec.segments);
  bool beyond = false;
  for (const std::string& w : once.warnings) beyond = beyond || w.find("not exact") != std::string::npos;
  EXPECT_TRUE(beyond);
}

TEST(Recording, AnEncoderThatDisagreesWithTheDataIsNamed) {
  // The encoder's scale is 0.5 % off (it reports rate / 1.005) while the table turns at the
  // plan's rate: the data and the encoder disagree by far more than their sigmas.
  TableSimOptions so;
  so.encoder = true;
  const Sim s = simulate(1.0, 1, so);
  Recording rec = read_recording_text(s.log, "table.log", s.plan);
  for (auto& seg : rec.encoder)
    for (EncoderAtTime& e : seg) e.reading.rate_radps /= 1.005;
  std::vector<double> rates;
  for (const PlanSegment& ps : s.plan.segments) rates.push_back(ps.rate_radps);
  const std::vector<SegmentStatistics> stats = statistics_at(s.plan, rec, rates);
  // With an encoder sigma of 1e-2 rad/s (20x the data's on these 1 s segments) the fit stays
  // with the data, and every rotating segment is named as disagreeing.
  std::vector<SegmentStatistics> loose = stats;
  for (SegmentStatistics& st : loose)
    if (st.encoder_rate_radps) st.encoder_rate_sigma_radps = 1e-2;
  const CalibrationResult r = calibrate(s.plan, loose);
  std::size_t named = 0;
  for (const std::string& w : r.warnings) named += w.find("sigma apart") != std::string::npos;
  EXPECT_GE(named, 10u);
  // With the encoder's own 1 urad/s the fit must follow it, and the data cannot: the model
  // check refuses the fit rather than write a calibration on a wrong encoder.
  CalibrationError::Kind kind{};
  const std::string w = error_of([&] { (void)calibrate(s.plan, stats); }, &kind);
  EXPECT_EQ(kind, CalibrationError::Kind::kModel) << w;
}

}  // namespace
}  // namespace gyroless::calibration
