// SampleIntake over time: gaps, torn and set timestamps, the counter's wrap, restarts, the
// 32-bit timestamp's wrap, reset and outages.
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
