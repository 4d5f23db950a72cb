// The replay pacing core without a socket: deadlines, lateness statistics, ENOBUFS retries and
// drops, actions, against a fake clock whose sleeps are exact (so lateness is what the sink's
// own time costs, which the fake sets).
#include "gyroless/hil/pacing.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace gyroless::hil {
namespace {

class FakeClock final : public PacingClock {
 public:
  std::int64_t now{1'000'000};
  std::int64_t oversleep{0};  // every sleep ends this late
  std::vector<std::int64_t> sleeps;
  std::int64_t now_ns() noexcept override { return now; }
  void sleep_until_ns(std::int64_t d) noexcept override {
    sleeps.push_back(d);
    if (d + oversleep > now) now = d + oversleep;
  }
};

class FakeSink final : public FrameSink {
 public:
  FakeClock* clock{nullptr};
  std::int64_t cost_ns{0};          // time each send takes
  int nobufs_next{0};               // the next this-many sends fail with ENOBUFS
  bool fail_all{false};
  std::vector<std::int64_t> sent_at;
  SinkResult send(const can::Frame&) noexcept override {
    clock->now += cost_ns;
    if (fail_all) return {SinkStatus::kError, 100};
    if (nobufs_next > 0) {
      --nobufs_next;
      return {SinkStatus::kNoBuffer, 105};
    }
    sent_at.push_back(clock->now);
    return {SinkStatus::kSent, 0};
  }
};

std::vector<PacedFrame> frames_at(std::initializer_list<std::uint64_t> us) {
  std::vector<PacedFrame> v;
  for (auto t : us) v.push_back({t, can::Frame{}});
  return v;
}

TEST(Deadline, OffsetsScaleWithSpeed) {
  EXPECT_EQ(deadline_ns(1000, 5'000'000, 5'000'000, 1.0), 1000);
  EXPECT_EQ(deadline_ns(1000, 5'000'000, 5'000'500, 1.0), 1000 + 500'000);
  EXPECT_EQ(deadline_ns(1000, 5'000'000, 5'000'500, 2.0), 1000 + 250'000);
  EXPECT_EQ(deadline_ns(1000, 5'000'000, 5'000'500, 0.5), 1000 + 1'000'000);
  // Before the first frame: due at once.
  EXPECT_EQ(deadline_ns(1000, 5'000'000, 4'000'000, 1.0), 1000);
  // Absolute: a long log does not accumulate rounding (1e6 frames of 500 us at speed 3).
  EXPECT_EQ(deadline_ns(0, 0, 500'000'000'000ull, 3.0), 166'666'666'666'667);
}

TEST(Lateness, QuantilesByNearestRank) {
  LatenessStats s;
  EXPECT_EQ(s.quantile_ns(0.99), 0);
  for (int i = 1; i <= 100; ++i) s.add(i * 10);
  EXPECT_EQ(s.count(), 100u);
  EXPECT_EQ(s.max_ns(), 1000);
  EXPECT_EQ(s.quantile_ns(0.99), 990);  // the 99th of 100 sorted values
  EXPECT_EQ(s.quantile_ns(0.5), 500);
  EXPECT_EQ(s.quantile_ns(1.0), 1000);
  EXPECT_EQ(s.quantile_ns(0.0), 10);
  EXPECT_DOUBLE_EQ(s.mean_ns(), 505.0);
  LatenessStats one;
  one.add(-3);  // early (cannot happen with real sleeps, but must not break the max)
  EXPECT_EQ(one.max_ns(), -3);
}

TEST(Play, SendsEachFrameAtItsAbsoluteDeadline) {
  FakeClock clock;
  FakeSink sink;
  sink.clock = &clock;
  sink.cost_ns = 7'000;  // each send takes 7 us: must not push later deadlines back
  const auto frames = frames_at({100, 600, 600, 1100, 5100});
  PacingSettings s;
  std::vector<PacedAction> none;
  std::vector<std::int64_t> real;
  const PacingStats st = play(frames, none, clock, sink, s, &real);
  ASSERT_EQ(sink.sent_at.size(), 5u);
  const std::int64_t start = 1'000'000;
  EXPECT_EQ(sink.sent_at[0], start + 7'000);
  EXPECT_EQ(sink.sent_at[1], start + 500'000 + 7'000);
  // Same stamp: sent right after the previous one, 7 us late.
  EXPECT_EQ(sink.sent_at[2], start + 500'000 + 14'000);
  EXPECT_EQ(sink.sent_at[3], start + 1'000'000 + 7'000);
  EXPECT_EQ(sink.sent_at[4], start + 5'000'000 + 7'000);
  EXPECT_EQ(st.sent, 5u);
  EXPECT_EQ(st.dropped, 0u);
  EXPECT_EQ(st.lateness.max_ns(), 7'000);
  EXPECT_EQ(st.lateness.count(), 5u);
  EXPECT_NEAR(st.log_span_s, 0.005, 1e-12);
  for (auto r : real) EXPECT_GT(r, 0);
}

TEST(Play, SpeedFactorAndOversleepShowAsLateness) {
  FakeClock clock;
  clock.oversleep = 30'000;
  FakeSink sink;
  sink.clock = &clock;
  const auto frames = frames_at({0, 1000, 2000});
  PacingSettings s;
  s.speed = 4.0;
  std::vector<PacedAction> none;
  const PacingStats st = play(frames, none, clock, sink, s);
  ASSERT_EQ(sink.sent_at.size(), 3u);
  EXPECT_EQ(sink.sent_at[1], 1'000'000 + 250'000 + 30'000);
  EXPECT_EQ(sink.sent_at[2], 1'000'000 + 500'000 + 30'000);
  EXPECT_EQ(st.lateness.max_ns(), 30'000);
  EXPECT_EQ(st.lateness.quantile_ns(0.99), 30'000);
}

// A sink that answers from a script, then "sent".
class ScriptSink final : public FrameSink {
 public:
  FakeClock* clock{nullptr};
  std::vector<SinkStatus> script;
  std::size_t calls{0};
  std::uint64_t sent{0};
  SinkResult send(const can::Frame&) noexcept override {
    const SinkStatus s = calls < script.size() ? script[calls] : SinkStatus::kSent;
    ++calls;
    if (s == SinkStatus::kSent) ++sent;
    return {s, s == SinkStatus::kSent ? 0 : 105};
  }
};

TEST(Play, NoBufferIsRetriedWithinTheBudgetThenDropped) {
  FakeClock clock;
  ScriptSink sink;
  sink.clock = &clock;
  const auto N = SinkStatus::kNoBuffer;
  const auto S = SinkStatus::kSent;
  // Frame 0: 3 x ENOBUFS then sent. Frame 1: ENOBUFS for longer than the 1 ms budget (the first
  // try and 10 retries 0.1 ms apart). Frame 2: sent.
  sink.script = {N, N, N, S, N, N, N, N, N, N, N, N, N, N, N, S};
  const auto frames = frames_at({0, 100'000, 200'000});
  PacingSettings s;
  s.retry_wait_ns = 100'000;
  s.retry_budget_ns = 1'000'000;
  std::vector<PacedAction> none;
  const PacingStats st = play(frames, none, clock, sink, s);
  EXPECT_EQ(st.sent, 2u);
  EXPECT_EQ(st.dropped, 1u);
  EXPECT_EQ(st.first_errnum, 105);
  EXPECT_EQ(st.retries, 13u);
  EXPECT_EQ(sink.calls, 16u);
}

TEST(Play, OtherErrorsAreCountedNotRetried) {
  FakeClock clock;
  FakeSink sink;
  sink.clock = &clock;
  sink.fail_all = true;
  const auto frames = frames_at({0, 10});
  std::vector<PacedAction> none;
  const PacingStats st = play(frames, none, clock, sink, PacingSettings{});
  EXPECT_EQ(st.sent, 0u);
  EXPECT_EQ(st.errors, 2u);
  EXPECT_EQ(st.retries, 0u);
  EXPECT_EQ(st.first_errnum, 100);
}

TEST(Play, ActionsRunAtTheirLogTimeBetweenFrames) {
  FakeClock clock;
  FakeSink sink;
  sink.clock = &clock;
  const auto frames = frames_at({0, 1000, 2000, 3000});
  std::vector<std::int64_t> at;
  std::vector<PacedAction> actions = {
      {1500, [&] { at.push_back(clock.now); }, "down"},
      {2500, [&] { at.push_back(clock.now); }, "up"},
      {9000, [&] { at.push_back(clock.now); }, "after the last frame"}};
  const PacingStats st = play(frames, actions, clock, sink, PacingSettings{});
  ASSERT_EQ(at.size(), 3u);
  EXPECT_EQ(at[0], 1'000'000 + 1'500'000);
  EXPECT_EQ(at[1], 1'000'000 + 2'500'000);
  EXPECT_EQ(at[2], 1'000'000 + 9'000'000);
  EXPECT_EQ(st.actions, 3u);
  EXPECT_EQ(st.sent, 4u);
}

TEST(MonotonicClock, NeverWakesBeforeTheDeadline) {
  MonotonicClock c(20'000);
  for (int i = 0; i < 20; ++i) {
    const std::int64_t d = c.now_ns() + 200'000;
    c.sleep_until_ns(d);
    EXPECT_GE(c.now_ns(), d);
  }
  // A deadline in the past returns at once.
  const std::int64_t before = c.now_ns();
  c.sleep_until_ns(before - 1'000'000);
  EXPECT_GE(c.now_ns(), before);
}

}  // namespace
}  // namespace gyroless::hil
