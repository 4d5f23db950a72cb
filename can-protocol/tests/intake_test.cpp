// SampleIntake: the ADC scale, its setup, good streams over CAN FD and classic CAN, and the
// options that turn content checks off or exclude flagged sensors. Every rejection kind is
// intake_reject_test.cpp; the sequence counter and the timestamps intake_sequence_test.cpp.
#include "intake_test_support.hpp"

#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

namespace gyroless::can {
namespace {

using namespace intake_test;

TEST(AdcScale, PaperValues) {
  EXPECT_NEAR(adc_lsb_mps2(12, 10.0, 0.2), 0.1197, 1e-4);
  EXPECT_DOUBLE_EQ(adc_lsb_mps2(12, 10.0, 0.2), kPaperLsb);
  const ChannelScale s = ChannelScale::paper();
  for (std::size_t c = 0; c < kSampleChannels; ++c) {
    EXPECT_DOUBLE_EQ(s.lsb_mps2[c], kPaperLsb);
    EXPECT_EQ(s.min_count[c], -2048);
    EXPECT_EQ(s.max_count[c], 2047);
  }
  ChannelScale mixed = ChannelScale::paper();
  mixed.set_sensor(6, 16, 5.0, 0.1);
  EXPECT_DOUBLE_EQ(mixed.lsb_mps2[18], 5.0 / 65536.0 / (0.1 / 9.80665));
  EXPECT_EQ(mixed.min_count[20], -32768);
  EXPECT_EQ(mixed.max_count[20], 32767);
  EXPECT_DOUBLE_EQ(mixed.lsb_mps2[17], kPaperLsb);
}

TEST(SampleIntakeSetup, RejectsBadConfigurations) {
  EXPECT_THROW(SampleIntake({}), std::invalid_argument);
  auto dup = test::paper_clusters({1, 2, 1});
  EXPECT_THROW(SampleIntake{dup}, std::invalid_argument);
  auto bad_lsb = test::paper_clusters({1});
  bad_lsb[0].scale.lsb_mps2[4] = 0.0;
  EXPECT_THROW(SampleIntake{bad_lsb}, std::invalid_argument);
  auto bad_range = test::paper_clusters({1});
  bad_range[0].scale.min_count[0] = 10;
  bad_range[0].scale.max_count[0] = 9;
  EXPECT_THROW(SampleIntake{bad_range}, std::invalid_argument);
  auto bad_f = test::paper_clusters({1});
  bad_f[0].frequency_hz[1] = -1.0;
  EXPECT_THROW(SampleIntake{bad_f}, std::invalid_argument);
  IntakeOptions o;
  o.max_counter_gap = 0;
  const auto ok = test::paper_clusters({1});
  EXPECT_THROW(SampleIntake(ok, o), std::invalid_argument);
  o = {};
  o.phase_tolerance_rad = 0.0;
  EXPECT_THROW(SampleIntake(ok, o), std::invalid_argument);
}

TEST_F(Intake, GoodFdStream) {
  for (std::uint32_t k = 0; k < 100; ++k) {
    const SamplePayload s = sample(k);
    expect_sample(push_fd(1, s), 1, s);
    EXPECT_EQ(out.cluster_index, 0u);
    EXPECT_EQ(out.timestamp_us, s.timestamp_us);
    EXPECT_DOUBLE_EQ(out.t, s.timestamp_us * 1e-6);
    EXPECT_EQ(out.missing_before, 0u);
    expect_sample(push_fd(2, s), 2, s);
    EXPECT_EQ(out.cluster_index, 1u);
  }
  EXPECT_EQ(intake.counters().samples, 200u);
  EXPECT_EQ(intake.counters().rejected_total(), 0u);
  EXPECT_EQ(intake.cluster_counters()[0].samples, 100u);
  EXPECT_EQ(intake.cluster_counters()[1].frames, 100u);
  const ClusterSample cs = out.cluster_sample();
  EXPECT_EQ(cs.t, out.t);
  EXPECT_EQ(cs.y, out.y);
  EXPECT_EQ(cs.phase_rad, out.phase_rad);
}

TEST_F(Intake, GoodClassicStreamInterleavedWithFd) {
  for (std::uint32_t k = 0; k < 50; ++k) {
    const SamplePayload s = sample(k);
    const auto seg = test::segments(1, s);
    for (std::size_t i = 0; i < 7; ++i) {
      const IntakeResult r = push(seg[i]);
      EXPECT_EQ(r.disposition, Disposition::kPending);
      EXPECT_TRUE(r.known_cluster);
      expect_sample(push_fd(2, sample(1000 + 8 * k + static_cast<std::uint32_t>(i))), 2,
                    sample(1000 + 8 * k + static_cast<std::uint32_t>(i)));
    }
    expect_sample(push(seg[7]), 1, s);
  }
  EXPECT_EQ(intake.counters().samples, 50u + 350u);
  EXPECT_EQ(intake.counters().rejected_total(), 0u);
}

TEST_F(Intake, ForeignAndOwnOutputFramesAreIgnored) {
  Frame std_frame;
  std_frame.id = 303;
  std_frame.len = 8;
  Frame err;
  err.error = true;
  err.id = 4;
  Frame other;
  other.extended = true;
  other.id = 0x18FEF100;  // J1939-style traffic
  other.len = 8;
  const Frame rs = make_rate_state(1, RateState{});
  const Frame health = make_health(1, Health{});
  for (const Frame& f : {std_frame, err, other, rs, health}) {
    const IntakeResult r = push(f);
    EXPECT_EQ(r.disposition, Disposition::kIgnored);
    EXPECT_EQ(r.reject, Reject::kNone);
  }
  EXPECT_EQ(intake.counters().ignored, 5u);
  EXPECT_EQ(intake.counters().error_frames, 1u);
  EXPECT_EQ(intake.counters().rejected_total(), 0u);
}

// Each malformed frame sits between good ones; the good ones must all be accepted.

TEST_F(Intake, OptionsTurnContentChecksOff) {
  IntakeOptions o;
  o.require_drive_lock = false;
  o.reject_saturated = false;
  o.reject_sensor_fault = false;
  SampleIntake lenient(specs, o);
  SamplePayload s = sample(0);
  s.status = static_cast<std::uint16_t>(kStatusFaultMask | kStatusSaturatedMask);
  s.counts[0] = 2047;
  ASSERT_EQ(lenient.push(make_sample_frame(1, s), out).disposition, Disposition::kSample);
  EXPECT_EQ(out.status, s.status);
  EXPECT_EQ(lenient.cluster_counters()[0].problem_mask, 0x7F);
  // Without frequencies there is no phase check.
  auto no_f = test::paper_clusters({1});
  SampleIntake unchecked(no_f);
  ASSERT_EQ(unchecked.push(make_sample_frame(1, sample(0)), out).disposition, Disposition::kSample);
  SamplePayload odd = sample(1);
  odd.phase[2] = phase_to_fraction(phase_from_fraction(odd.phase[2]) + 2.0);
  EXPECT_EQ(unchecked.push(make_sample_frame(1, odd), out).disposition, Disposition::kSample);
}

TEST_F(Intake, FlaggedSensorsLeaveTheSampleNotTheFrameWhenExcluding) {
  // [fdir] enabled: a status bit takes its whole sensor out, a count at the rail its axis; the
  // frame is rejected only when nothing is left, and the rest of it is used as it came.
  IntakeOptions o;
  o.exclude_flagged_sensors = true;
  SampleIntake fdir(specs, o);
  std::uint32_t k = 0;
  SamplePayload s = sample(k++);
  s.status = static_cast<std::uint16_t>(s.status | status_saturated(3) | status_fault(5));
  s.counts[3 * 1 + 2] = 2047;  // F1.z at the rail
  ASSERT_EQ(fdir.push(make_sample_frame(1, s), out).disposition, Disposition::kSample);
  EXPECT_EQ(out.excluded_channels, (7u << 9) | (7u << 15) | (1u << 5));
  EXPECT_EQ(out.cluster_sample().excluded_channels, out.excluded_channels);
  EXPECT_EQ(fdir.cluster_counters()[0].problem_mask, (1u << 3) | (1u << 5) | (1u << 1));
  EXPECT_DOUBLE_EQ(out.y[0], s.counts[0] * kPaperLsb);  // the rest is the frame's
  // A clean frame again: nothing excluded.
  ASSERT_EQ(fdir.push(make_sample_frame(1, sample(k++)), out).disposition, Disposition::kSample);
  EXPECT_EQ(out.excluded_channels, 0u);
  // Every sensor flagged: nothing usable, the frame is rejected.
  s = sample(k++);
  s.status = static_cast<std::uint16_t>(s.status | kStatusSaturatedMask);
  expect_reject(fdir.push(make_sample_frame(1, s), out), Reject::kSaturated);
  s = sample(k++);
  s.status = static_cast<std::uint16_t>(s.status | kStatusFaultMask);
  expect_reject(fdir.push(make_sample_frame(1, s), out), Reject::kSensorFault);
  // reject_saturated = false: saturated values are used as they are, not left out.
  IntakeOptions keep = o;
  keep.reject_saturated = false;
  SampleIntake lenient(specs, keep);
  s = sample(0);
  s.status = static_cast<std::uint16_t>(s.status | status_saturated(2));
  s.counts[0] = 2047;
  ASSERT_EQ(lenient.push(make_sample_frame(1, s), out).disposition, Disposition::kSample);
  EXPECT_EQ(out.excluded_channels, 0u);
}

TEST_F(Intake, PhaseCheckToleratesASmallGapAndRealJitter) {
  expect_sample(push_fd(1, sample(0)), 1, sample(0));
  expect_sample(push_fd(1, sample(3)), 1, sample(3));  // gap of 2 samples: still checked
  SamplePayload s = sample(4);
  s.phase[1] = phase_to_fraction(phase_from_fraction(s.phase[1]) + 0.05);  // within 0.1 rad
  expect_sample(push_fd(1, s), 1, s);
  // A frame far behind its phase reference is not checked (the prediction would be poor).
  expect_sample(push_fd(1, sample(50)), 1, sample(50));
}

TEST_F(Intake, RepeatedSegmentZeroFramesAreAllCounted) {
  // 1000 segment-0 frames of different samples, never completed: each one abandons the
  // previous partial payload, counted as a segment-missing rejection (they used to vanish:
  // neither rejected nor missing). Identical repeats are duplicates.
  for (std::uint32_t k = 0; k < 1000; ++k) {
    const IntakeResult r = push(test::segments(1, sample(k))[0]);
    EXPECT_EQ(r.disposition, Disposition::kPending);
    EXPECT_EQ(r.abandoned_partial, k > 0);
  }
  EXPECT_EQ(intake.counters().rejected[Reject::kSegmentMissing], 999u);
  EXPECT_EQ(intake.counters().abandoned, 999u);
  const Frame same = test::segments(1, sample(2000))[0];
  ASSERT_EQ(push(same).disposition, Disposition::kPending);  // abandons sample 999's
  for (int i = 0; i < 1000; ++i) expect_reject(push(same), Reject::kSegmentDuplicate);
  EXPECT_EQ(intake.counters().rejected_total(), 1000u + 1000u);
}

}  // namespace
}  // namespace gyroless::can
