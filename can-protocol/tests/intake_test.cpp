// SampleIntake: good streams over CAN FD and classic CAN, every rejection kind with its
// counter, and that no bad frame stops the good frames around it.
#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

namespace gyroless::can {
namespace {

constexpr double kPaperLsb = 10.0 / 4096.0 / (0.2 / 9.80665);  // 0.11971 m/s^2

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

class Intake : public ::testing::Test {
 protected:
  std::mt19937 rng{5};
  std::vector<ClusterSpec> specs = test::paper_clusters({1, 2}, 1000.0);
  SampleIntake intake{specs};
  Sample out;

  SamplePayload sample(std::uint32_t k) {
    std::mt19937 r(k);  // the same k always gives the same content
    return test::stream_sample(k, r);
  }
  IntakeResult push(const Frame& f) { return intake.push(f, out); }
  IntakeResult push_fd(std::uint16_t cluster, const SamplePayload& s) {
    return push(make_sample_frame(cluster, s));
  }
  // Pushes all segments; returns the last result.
  IntakeResult push_classic(std::uint16_t cluster, const SamplePayload& s) {
    IntakeResult r;
    for (const Frame& f : test::segments(cluster, s)) r = push(f);
    return r;
  }
  void expect_sample(const IntakeResult& r, std::uint16_t cluster, const SamplePayload& s) {
    ASSERT_EQ(r.disposition, Disposition::kSample) << reject_name(r.reject);
    EXPECT_EQ(r.reject, Reject::kNone);
    EXPECT_EQ(out.cluster_id, cluster);
    EXPECT_EQ(out.counter, s.counter);
    EXPECT_EQ(out.counts, s.counts);
    for (std::size_t c = 0; c < kSampleChannels; ++c) {
      EXPECT_DOUBLE_EQ(out.y[static_cast<Eigen::Index>(c)], s.counts[c] * kPaperLsb);
    }
    for (std::size_t j = 0; j < 3; ++j) {
      EXPECT_DOUBLE_EQ(out.phase_rad[static_cast<Eigen::Index>(j)], phase_from_fraction(s.phase[j]));
    }
  }
  // A rejection of kind `kind`, counted once overall and once for `cluster` (if known).
  void expect_reject(const IntakeResult& r, Reject kind) {
    EXPECT_EQ(r.disposition, Disposition::kRejected);
    EXPECT_EQ(r.reject, kind) << reject_name(r.reject) << " instead of " << reject_name(kind);
  }
};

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
TEST_F(Intake, EveryMalformedFrameIsRejectedCountedAndHarmless) {
  std::uint32_t k = 0;
  std::size_t expected_rejects = 0;
  const auto good = [&] {
    const SamplePayload s = sample(k++);
    expect_sample(push_fd(1, s), 1, s);
  };
  const auto bad = [&](const Frame& f, Reject kind) {
    const std::uint64_t before = intake.counters().rejected[kind];
    expect_reject(push(f), kind);
    EXPECT_EQ(intake.counters().rejected[kind], before + 1) << reject_name(kind);
    ++expected_rejects;
  };
  good();
  // Wrong length: every FD length but 64, and every classic segment length but 8.
  for (const int n : {0, 1, 8, 12, 16, 20, 24, 32, 48}) {
    const auto len = static_cast<std::uint8_t>(n);
    Frame f = make_sample_frame(1, sample(k));
    f.len = len;
    for (std::size_t b = len; b < f.data.size(); ++b) f.data[b] = 0;
    bad(f, Reject::kWrongLength);
    good();
  }
  for (std::uint8_t len = 0; len < 8; ++len) {
    Frame f = test::segments(1, sample(k))[0];
    f.len = len;
    bad(f, Reject::kWrongLength);
    good();
  }
  // Wrong format: FD sample sent classic, segment sent as FD, remote frames.
  {
    Frame f = make_sample_frame(1, sample(k));
    f.fd = false;
    f.fd_flags = 0;
    f.len = 8;
    bad(f, Reject::kWrongFormat);
    good();
    Frame g = test::segments(1, sample(k))[0];
    g.fd = true;
    bad(g, Reject::kWrongFormat);
    good();
    Frame rtr;
    rtr.extended = true;
    rtr.remote = true;
    rtr.id = sample_id(1);
    bad(rtr, Reject::kWrongFormat);
    good();
  }
  // Unknown version (with a CRC that is right for it).
  {
    SamplePayload s = sample(k);
    s.version = 2;
    bad(make_sample_frame(1, s), Reject::kUnknownVersion);
    good();
  }
  // Bad CRC.
  {
    Frame f = make_sample_frame(1, sample(k));
    f.data[30] ^= 0x10;
    bad(f, Reject::kBadCrc);
    good();
    f = make_sample_frame(1, sample(k));
    f.id = sample_id(2);  // delivered under another cluster's id
    bad(f, Reject::kBadCrc);
    good();
  }
  // Unknown cluster, FD and classic.
  bad(make_sample_frame(3, sample(k)), Reject::kUnknownCluster);
  good();
  bad(test::segments(3, sample(k))[0], Reject::kUnknownCluster);
  good();
  // Counter repeat: the last good frame again (a replay).
  bad(make_sample_frame(1, sample(k - 1)), Reject::kCounterRepeat);
  good();
  // Counter jump: an old frame replayed.
  bad(make_sample_frame(1, sample(k - 5)), Reject::kCounterJump);
  good();
  // Timestamp not advancing although the counter does.
  {
    SamplePayload s = sample(k);
    s.timestamp_us = sample(k - 1).timestamp_us;
    bad(make_sample_frame(1, s), Reject::kTimestampBackwards);
    good();
    // ... or advancing by far more than one sample period (a torn timestamp).
    s = sample(k);
    s.timestamp_us += 65536;
    bad(make_sample_frame(1, s), Reject::kTimestampJump);
    ++k;  // that sample is lost, counted by the next frame's counter
    good();
  }
  // Drive not phase locked.
  {
    SamplePayload s = sample(k);
    s.status = static_cast<std::uint16_t>(s.status & ~kStatusDriveLocked);
    bad(make_sample_frame(1, s), Reject::kPhaseUnlocked);
    ++k;  // a genuine member of the sequence: it consumed its counter
    good();
  }
  // Impossible phase: x phase off by 0.5 rad.
  {
    SamplePayload s = sample(k);
    s.phase[0] = phase_to_fraction(phase_from_fraction(s.phase[0]) + 0.5);
    bad(make_sample_frame(1, s), Reject::kImpossiblePhase);
    ++k;
    good();
  }
  // Count outside the 12-bit range.
  {
    SamplePayload s = sample(k);
    s.counts[7] = 2048;
    bad(make_sample_frame(1, s), Reject::kCountOutOfRange);
    ++k;
    good();
    s = sample(k);
    s.counts[0] = -2049;
    bad(make_sample_frame(1, s), Reject::kCountOutOfRange);
    ++k;
    good();
  }
  // Saturation: a status bit, or a count at the rail.
  {
    SamplePayload s = sample(k);
    s.status = static_cast<std::uint16_t>(s.status | status_saturated(3));
    bad(make_sample_frame(1, s), Reject::kSaturated);
    EXPECT_EQ(intake.cluster_counters()[0].problem_mask, 1u << 3);
    ++k;
    good();
    s = sample(k);
    s.counts[20] = 2047;
    bad(make_sample_frame(1, s), Reject::kSaturated);
    EXPECT_EQ(intake.cluster_counters()[0].problem_mask, 1u << 6);
    ++k;
    good();
    s = sample(k);
    s.counts[0] = -2048;
    bad(make_sample_frame(1, s), Reject::kSaturated);
    ++k;
    good();
  }
  // Sensor self-test fault.
  {
    SamplePayload s = sample(k);
    s.status = static_cast<std::uint16_t>(s.status | status_fault(5));
    bad(make_sample_frame(1, s), Reject::kSensorFault);
    EXPECT_EQ(intake.cluster_counters()[0].problem_mask, 1u << 5);
    ++k;
    good();
  }
  // Classic segments: missing, duplicate, out of order.
  {
    auto seg = test::segments(1, sample(k));
    for (int i = 0; i < 3; ++i) ASSERT_EQ(push(seg[static_cast<std::size_t>(i)]).disposition, Disposition::kPending);
    bad(seg[4], Reject::kSegmentMissing);
    ++k;  // that sample is lost
    good();
    seg = test::segments(1, sample(k));
    ASSERT_EQ(push(seg[0]).disposition, Disposition::kPending);
    bad(seg[0], Reject::kSegmentDuplicate);
    for (std::size_t i = 1; i < 7; ++i) ASSERT_EQ(push(seg[i]).disposition, Disposition::kPending);
    expect_sample(push(seg[7]), 1, sample(k));  // the duplicate did not hurt
    ++k;
    bad(test::segments(1, sample(k))[5], Reject::kSegmentOutOfOrder);
    good();
  }
  const IntakeCounters& c = intake.counters();
  EXPECT_EQ(c.rejected_total(), expected_rejects);
  // All but the two unknown-cluster frames are counted per cluster (one went to cluster 2).
  EXPECT_EQ(intake.cluster_counters()[0].rejected + intake.cluster_counters()[1].rejected,
            expected_rejects - 2);
  EXPECT_EQ(intake.cluster_counters()[1].by_kind[Reject::kBadCrc], 1u);
  EXPECT_EQ(c.rejected[Reject::kUnknownCluster], 2u);
  for (std::size_t kind = 1; kind < kRejectKinds; ++kind) {
    if (kind == static_cast<std::size_t>(Reject::kBadField)) continue;  // output frames only
    EXPECT_GT(c.rejected.counts[kind], 0u) << reject_name(static_cast<Reject>(kind));
  }
  EXPECT_EQ(c.missing, 2u);  // the torn frame's sample and the one whose segment 3 was lost
  EXPECT_EQ(c.abandoned, 1u);
}

TEST_F(Intake, GapsAreAcceptedAndCounted) {
  expect_sample(push_fd(1, sample(0)), 1, sample(0));
  expect_sample(push_fd(1, sample(4)), 1, sample(4));
  EXPECT_EQ(out.missing_before, 3u);
  expect_sample(push_fd(1, sample(104)), 1, sample(104));  // max_counter_gap = 100
  EXPECT_EQ(out.missing_before, 99u);
  // Beyond max_counter_gap the timestamp must confirm the advance: 101 counter steps but one
  // sample period of time is a jump (and a resynchronisation candidate).
  SamplePayload torn = sample(205);
  torn.timestamp_us = sample(105).timestamp_us;
  expect_reject(push_fd(1, torn), Reject::kCounterJump);
  EXPECT_EQ(intake.counters().missing, 102u);
  // A long loss (a receive queue that overflowed, an outage) on the sequence's timeline is
  // accepted, and every lost sample is counted: 700 here, and 3000 across a counter wrap.
  expect_sample(push_fd(1, sample(805)), 1, sample(805));
  EXPECT_EQ(out.missing_before, 700u);
  expect_sample(push_fd(1, sample(805 + 65536 + 3001)), 1, sample(805 + 65536 + 3001));
  EXPECT_EQ(out.missing_before, 65536u + 3000u);
  EXPECT_EQ(out.timestamp_us, sample(805 + 65536 + 3001).timestamp_us);
  EXPECT_EQ(intake.counters().missing, 102u + 700u + 65536u + 3000u);
  EXPECT_EQ(intake.cluster_counters()[0].missing, intake.counters().missing);
  EXPECT_EQ(intake.cluster_counters()[0].resyncs, 0u);
}

TEST_F(Intake, ATornTimestampCostsOnlyItsOwnFrame) {
  // Counter in sequence, valid CRC, timestamp 65 536 us ahead: rejected, and the sequence, its
  // clock extension and every later frame are untouched (it used to be accepted, which made
  // the next 100 frames timestamp-backwards and then put the cluster 2^32 us ahead for good).
  const auto no_f = test::paper_clusters({1});
  for (const std::uint32_t t0 : {1000u, 0xFFFFFFFFu - 30000u}) {  // also across the clock wrap
    SampleIntake plain(no_f);
    const auto at = [&](std::uint32_t k) {
      std::mt19937 r(k);
      return test::stream_sample(k, r, 1000.0, 500, t0);
    };
    const std::uint64_t base = t0;
    for (std::uint32_t k = 0; k < 200; ++k) {
      SamplePayload s = at(k);
      if (k == 50) {
        s.timestamp_us += 65536;
        expect_reject(plain.push(make_sample_frame(1, s), out), Reject::kTimestampJump);
        continue;
      }
      expect_sample(plain.push(make_sample_frame(1, s), out), 1, s);
      EXPECT_EQ(out.timestamp_us, base + 500ull * k) << k;
      EXPECT_EQ(out.missing_before, k == 51 ? 1u : 0u) << k;
    }
    EXPECT_EQ(plain.counters().rejected_total(), 1u);
    EXPECT_EQ(plain.counters().missing, 1u);
    EXPECT_EQ(plain.cluster_counters()[0].resyncs, 0u);
  }
}

TEST_F(Intake, AClockThatWasSetIsFollowedAfterOneFrame) {
  // The counter goes on but the sensor clock jumps (it was set): one frame is rejected, the
  // next one continues it as a new sequence; the extended time moves forward, never back.
  for (std::uint32_t k = 0; k < 20; ++k) expect_sample(push_fd(1, sample(k)), 1, sample(k));
  const std::uint64_t before = out.timestamp_us;
  for (std::uint32_t k = 20; k < 40; ++k) {
    SamplePayload s = sample(k);
    s.timestamp_us -= 5'000'000;  // 5 s back
    const IntakeResult r = push_fd(1, s);
    if (k == 20) {
      expect_reject(r, Reject::kTimestampBackwards);
      continue;
    }
    ASSERT_EQ(r.disposition, Disposition::kSample) << k << " " << reject_name(r.reject);
    EXPECT_GT(out.timestamp_us, before);
    EXPECT_EQ(out.timestamp_us % (1ull << 32), s.timestamp_us);  // congruent to the sensor's
  }
  EXPECT_EQ(intake.cluster_counters()[0].resyncs, 1u);
  EXPECT_EQ(intake.counters().rejected_total(), 1u);
}

TEST_F(Intake, CounterWrapsAround) {
  for (std::uint32_t k = 65530; k < 65545; ++k) {
    const SamplePayload s = sample(k);  // counter = k mod 2^16
    expect_sample(push_fd(1, s), 1, s);
  }
  EXPECT_EQ(intake.counters().rejected_total(), 0u);
}

TEST_F(Intake, ResynchronisesAfterARestartButNotForOneStaleFrame) {
  for (std::uint32_t k = 1000; k < 1010; ++k) expect_sample(push_fd(1, sample(k)), 1, sample(k));
  // One stale frame from long ago: rejected, the good sequence continues.
  expect_reject(push_fd(1, sample(10)), Reject::kCounterJump);
  for (std::uint32_t k = 1010; k < 1015; ++k) expect_sample(push_fd(1, sample(k)), 1, sample(k));
  // The sensor restarts: counter 0, timestamps from 1000 us again.
  expect_reject(push_fd(1, sample(0)), Reject::kCounterJump);
  expect_sample(push_fd(1, sample(1)), 1, sample(1));
  EXPECT_EQ(intake.cluster_counters()[0].resyncs, 1u);
  for (std::uint32_t k = 2; k < 10; ++k) expect_sample(push_fd(1, sample(k)), 1, sample(k));
  EXPECT_EQ(intake.counters().rejected[Reject::kCounterJump], 2u);
}

TEST_F(Intake, TimestampIsExtendedAcrossTheU32Wrap) {
  // No phase check here: the helper derives the phase from the wrapped timestamp.
  const auto no_f = test::paper_clusters({1});
  SampleIntake plain(no_f);
  std::uint64_t last = 0;
  for (std::uint32_t k = 0; k < 40; ++k) {
    std::mt19937 r(k);
    // 500 us steps starting 10 ms before the wrap.
    SamplePayload s = test::stream_sample(k, r, 1000.0, 500, 0xFFFFFFFFu - 9999u);
    expect_sample(plain.push(make_sample_frame(1, s), out), 1, s);
    if (k > 0) {
      EXPECT_EQ(out.timestamp_us, last + 500);
    }
    last = out.timestamp_us;
  }
  EXPECT_GT(last, 0xFFFFFFFFull);
}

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

TEST_F(Intake, ResetForgetsSequenceAndPartialPayloads) {
  expect_sample(push_fd(1, sample(10)), 1, sample(10));
  const std::uint64_t before = out.timestamp_us;
  const auto seg = test::segments(2, sample(3));
  ASSERT_EQ(push(seg[0]).disposition, Disposition::kPending);
  intake.reset();
  expect_sample(push_fd(1, sample(0)), 1, sample(0));  // no "jump": the sequence restarted
  EXPECT_GT(out.timestamp_us, before);  // but the extended clock never goes back
  EXPECT_EQ(out.timestamp_us % (1ull << 32), sample(0).timestamp_us);
  EXPECT_EQ(push(seg[1]).reject, Reject::kSegmentOutOfOrder);  // the partial payload is gone
  EXPECT_EQ(intake.counters().samples, 2u);
}

TEST_F(Intake, AnOutageKeepsTheSequenceAndCountsItsLoss) {
  // After a bus-off or an interface outage the daemon abandons partial payloads only: the
  // first frame after the outage is accepted on the timeline and the lost samples counted.
  for (std::uint32_t k = 0; k < 10; ++k) expect_sample(push_fd(1, sample(k)), 1, sample(k));
  const auto seg = test::segments(1, sample(10));
  ASSERT_EQ(push(seg[0]).disposition, Disposition::kPending);
  intake.reset_reassembly();
  EXPECT_EQ(push(seg[1]).reject, Reject::kSegmentOutOfOrder);
  expect_sample(push_fd(1, sample(1010)), 1, sample(1010));
  EXPECT_EQ(out.missing_before, 1000u);  // 10 .. 1009
  EXPECT_EQ(out.timestamp_us, sample(1010).timestamp_us);
}

}  // namespace
}  // namespace gyroless::can
