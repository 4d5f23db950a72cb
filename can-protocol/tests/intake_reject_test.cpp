// SampleIntake: every malformed frame is rejected with its kind, counted, and harmless to the
// good frames around it.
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

}  // namespace
}  // namespace gyroless::can
