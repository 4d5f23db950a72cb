// The live daemon's processing without sockets: sample assembly by counter, the deadline,
// stale clusters coming and going, late and duplicate frames, output averaging, health
// frames, and no allocation per frame in steady state.
#include "gyroless/daemon/engine.hpp"

#include "gyroless/can/ids.hpp"
#include "gyroless/can/sample.hpp"
#include "test_support.hpp"  // pipeline/tests

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

#include "counting_allocator.hpp"  // core/tests

namespace gyroless {
namespace {

/// Records what the engine sends (fixed capacity: no allocation while recording).
class FakeSink final : public OutputSink {
 public:
  void begin_burst() noexcept override { ++bursts; }
  void send(const can::Frame& f) noexcept override {
    if (count < frames.size()) frames[count] = f;
    ++count;
    ++(*sent);
  }
  std::array<can::Frame, 4096> frames{};
  std::size_t count{0};
  std::size_t bursts{0};
  std::uint64_t* sent{nullptr};

  /// The rate-state frames sent since `from`.
  std::vector<can::RateState> rate_states(std::size_t from = 0) const {
    std::vector<can::RateState> out;
    for (std::size_t i = from; i < std::min(count, frames.size()); ++i) {
      can::RateState s;
      if (can::decode_rate_state(frames[i], s) == can::Reject::kNone) out.push_back(s);
    }
    return out;
  }
  std::vector<can::Health> healths() const {
    std::vector<can::Health> out;
    for (std::size_t i = 0; i < std::min(count, frames.size()); ++i) {
      can::Health h;
      if (can::decode_health(frames[i], h) == can::Reject::kNone) out.push_back(h);
    }
    return out;
  }
};

class Recorder final : public EngineObserver {
 public:
  void cluster_stale(std::size_t, std::uint16_t id, bool stale) noexcept override {
    if (events.size() < events.capacity()) events.push_back({id, stale});
  }
  void rejected(std::uint16_t, can::Reject why) noexcept override { last_reject = why; }
  struct Event {
    std::uint16_t id;
    bool stale;
  };
  Recorder() { events.reserve(64); }
  std::vector<Event> events;
  can::Reject last_reject{can::Reject::kNone};
};

/// The CAN FD sample frame of cluster c at instant k (the exact motion of test_support).
can::Frame sample_frame(const ClusterConfig& c, int k) {
  const double t = test::sample_time(k) + 1.0;  // away from 0
  const Channels y = test::exact_sample(c, t, test::Motion{});
  can::SamplePayload p;
  p.counter = static_cast<std::uint16_t>(k);
  p.timestamp_us = static_cast<std::uint32_t>(std::llround(t * 1e6));
  const Vec3 phase = c.geometry.phase_at(t);
  for (int j = 0; j < 3; ++j) p.phase[static_cast<std::size_t>(j)] = can::phase_to_fraction(phase[j]);
  for (std::size_t ch = 0; ch < can::kSampleChannels; ++ch) {
    p.counts[ch] = static_cast<std::int16_t>(
        std::lround(y[static_cast<Eigen::Index>(ch)] / c.scale.lsb_mps2[ch]));
  }
  return can::make_sample_frame(c.id, p);
}

struct Fixture {
  explicit Fixture(const std::string& extra = "")
      : config(parse_config(test::two_cluster_toml("gls") + extra, "engine.toml")) {
    sink.sent = &counters.frames_out;
    engine = std::make_unique<Engine>(config, counters, sink, &observer, now);
  }
  void frame(std::size_t cluster, int k) { engine->on_frame(sample_frame(config.clusters[cluster], k), now); }
  Config config;
  LiveCounters counters;
  FakeSink sink;
  Recorder observer;
  double now{100.0};
  std::unique_ptr<Engine> engine;
};

TEST(Engine, ACompleteSetIsFusedAtOnce) {
  Fixture f("[can]\nhealth_period_s = 1000\n");
  f.engine->on_tick(f.now);  // the first health frame
  const std::size_t after_health = f.sink.count;
  f.frame(0, 0);
  EXPECT_EQ(f.counters.estimates, 0u);
  EXPECT_GT(f.engine->deadline(), f.now);
  f.frame(1, 0);
  EXPECT_EQ(f.counters.sets_complete, 1u);
  EXPECT_EQ(f.counters.estimates, 1u);
  EXPECT_LT(f.engine->deadline(), 0.0);  // nothing pending
  const auto rs = f.sink.rate_states(after_health);
  ASSERT_EQ(rs.size(), 1u);
  EXPECT_EQ(rs[0].clusters_fused, 2);
  EXPECT_EQ(rs[0].quality, Quality::kGood);
  // Six CANaerospace messages + the rate state.
  EXPECT_EQ(f.sink.count - after_health, 7u);
  const test::Motion m;
  EXPECT_NEAR(rs[0].w[0], m.w.x(), 0.05);
  EXPECT_NEAR(rs[0].w[2], m.w.z(), 0.05);
}

TEST(Engine, AnIncompleteSetIsFusedDegradedAtTheDeadline) {
  Fixture f("[can]\ndeadline_s = 0.002\nhealth_period_s = 1000\n");
  f.engine->on_tick(f.now);
  const std::size_t base = f.sink.count;
  f.frame(0, 0);
  f.frame(1, 0);  // both seen once
  f.now += 0.0005;
  f.frame(0, 1);  // cluster 2's sample 1 never comes
  f.engine->on_tick(f.now + 0.001);
  EXPECT_EQ(f.counters.sets_deadline, 0u);  // not yet
  f.now += 0.0021;
  f.engine->on_tick(f.now);
  EXPECT_EQ(f.counters.sets_deadline, 1u);
  const auto rs = f.sink.rate_states(base);
  ASSERT_EQ(rs.size(), 2u);
  EXPECT_EQ(rs[1].clusters_fused, 1);
  EXPECT_EQ(rs[1].quality, Quality::kDegraded);
  EXPECT_NE(rs[1].flags & kFlagDegraded, 0u);
  // Its sample arriving now is late: dropped and counted.
  f.frame(1, 1);
  EXPECT_EQ(f.counters.late, 1u);
  EXPECT_EQ(f.counters.estimates, 2u);
}

TEST(Engine, ALaterSetSupersedesAnIncompleteOne) {
  Fixture f("[can]\ndeadline_s = 1.0\n");
  f.frame(0, 0);
  f.frame(1, 0);
  f.frame(0, 1);
  f.frame(0, 2);  // set 1 never got cluster 2; set 2 begins
  EXPECT_EQ(f.counters.sets_superseded, 1u);
  f.frame(0, 2);  // the same frame again: a counter repeat, rejected by the intake
  EXPECT_EQ(f.counters.rejected.total(), 1u);
  EXPECT_EQ(f.observer.last_reject, can::Reject::kCounterRepeat);
}

TEST(Engine, AStaleClusterIsNotWaitedForAndComesBack) {
  Fixture f("[can]\nstale_timeout_s = 0.01\ndeadline_s = 0.005\nhealth_period_s = 1000\n");
  int k = 0;
  for (; k < 5; ++k) {
    f.frame(0, k);
    f.frame(1, k);
    f.now += 0.001;
  }
  EXPECT_EQ(f.counters.sets_complete, 5u);
  // Cluster 2 goes silent: the sets wait for it until the deadline...
  f.frame(0, k++);
  f.now += 0.006;
  f.engine->on_tick(f.now);
  EXPECT_EQ(f.counters.sets_deadline, 1u);
  // ...until it is stale: then a set is complete with cluster 1 alone.
  for (int i = 0; i < 12; ++i) {
    f.now += 0.001;
    f.frame(0, k++);
    f.engine->on_tick(f.now);
  }
  EXPECT_TRUE(f.engine->stale(1));
  EXPECT_FALSE(f.engine->stale(0));
  ASSERT_EQ(f.observer.events.size(), 1u);
  EXPECT_EQ(f.observer.events[0].id, 2);
  EXPECT_TRUE(f.observer.events[0].stale);
  const std::uint64_t complete = f.counters.sets_complete;
  f.frame(0, k++);
  EXPECT_EQ(f.counters.sets_complete, complete + 1);
  // It comes back on its own: waited for again from its first good sample.
  f.now += 0.001;
  f.frame(1, k);
  EXPECT_FALSE(f.engine->stale(1));
  ASSERT_EQ(f.observer.events.size(), 2u);
  EXPECT_FALSE(f.observer.events[1].stale);
  f.frame(0, k);
  EXPECT_EQ(f.counters.sets_complete, complete + 2);
  const auto rs = f.sink.rate_states();
  EXPECT_EQ(rs.back().clusters_fused, 2);
  EXPECT_EQ(f.counters.missing, static_cast<std::uint64_t>(k - 5));  // cluster 2's counter gap
}

TEST(Engine, AClusterTreatedAsStaleIsReportedStaleEvenWithoutATick) {
  // A daemon working through a backlog may not tick for longer than the stale timeout. The
  // sets it completes without a silent cluster must still report that cluster stale, and its
  // return (seen in a HIL run under load: sets completed, no "stale", no "samples again").
  Fixture f("[can]\nstale_timeout_s = 0.01\ndeadline_s = 2.0\nhealth_period_s = 1000\n");
  int k = 0;
  for (; k < 5; ++k) {
    f.frame(0, k);
    f.frame(1, k);
    f.now += 0.001;
  }
  for (int i = 0; i < 20; ++i) {  // cluster 2 silent for 20 ms: no tick at all
    f.frame(0, k++);
    f.now += 0.001;
  }
  EXPECT_TRUE(f.engine->stale(1));
  ASSERT_EQ(f.observer.events.size(), 1u);
  EXPECT_EQ(f.observer.events[0].id, 2);
  EXPECT_TRUE(f.observer.events[0].stale);
  EXPECT_GE(f.counters.sets_complete, 5u + 8u);  // complete from cluster 1 alone once stale
  f.frame(1, k);  // back
  ASSERT_EQ(f.observer.events.size(), 2u);
  EXPECT_FALSE(f.observer.events[1].stale);
}

TEST(Engine, ANeverSeenClusterIsWaitedForOnlyDuringTheFirstStaleTimeout) {
  Fixture f("[can]\nstale_timeout_s = 0.01\ndeadline_s = 0.004\n");
  f.frame(0, 0);
  EXPECT_EQ(f.counters.estimates, 0u);  // waits for cluster 2
  f.now += 0.005;
  f.engine->on_tick(f.now);
  EXPECT_EQ(f.counters.sets_deadline, 1u);
  // Cluster 1 goes on sending; 11 ms after the first traffic cluster 2 is stale.
  for (int k = 1; k <= 3; ++k) {
    f.now += 0.002;
    f.frame(0, k);
    f.engine->on_tick(f.now);
  }
  EXPECT_TRUE(f.engine->stale(1));
  const std::uint64_t complete = f.counters.sets_complete;
  f.frame(0, 4);
  EXPECT_EQ(f.counters.sets_complete, complete + 1);
}

TEST(Engine, ANeverSeenClusterCountsFromTheFirstTrafficNotFromTheStart) {
  // The bus starts 50 ms after the daemon (5 stale timeouts): the clusters that send second
  // are still waited for, so the first set is complete.
  Fixture f("[can]\nstale_timeout_s = 0.01\ndeadline_s = 1.0\n");
  f.now += 0.05;
  f.engine->on_tick(f.now);
  EXPECT_FALSE(f.engine->stale(0));
  EXPECT_FALSE(f.engine->stale(1));
  f.frame(0, 0);
  EXPECT_EQ(f.counters.estimates, 0u);  // waits for cluster 2
  f.frame(1, 0);
  EXPECT_EQ(f.counters.sets_complete, 1u);
  EXPECT_EQ(f.sink.rate_states().back().clusters_fused, 2);
}

TEST(Engine, AfterAWholeBusOutageTheFirstSetWaitsForEveryCluster) {
  // Both clusters silent for 10 stale timeouts (a bus outage): both stale. When the traffic
  // returns, the cluster that happens to send second is waited for again, so the first set
  // back is complete (it used to be fused from the first cluster alone, the second one late).
  Fixture f("[can]\nstale_timeout_s = 0.01\ndeadline_s = 1.0\nhealth_period_s = 1000\n");
  f.frame(0, 0);
  f.frame(1, 0);
  EXPECT_EQ(f.counters.sets_complete, 1u);
  for (int i = 0; i < 10; ++i) {
    f.now += 0.01;
    f.engine->on_tick(f.now);
  }
  EXPECT_TRUE(f.engine->stale(0));
  EXPECT_TRUE(f.engine->stale(1));
  f.frame(0, 50);
  EXPECT_EQ(f.counters.sets_complete, 1u);  // waits for cluster 2
  f.frame(1, 50);
  EXPECT_EQ(f.counters.sets_complete, 2u);
  EXPECT_EQ(f.counters.late, 0u);
  EXPECT_EQ(f.sink.rate_states().back().clusters_fused, 2);
  // A single silent cluster is still not waited for once stale.
  for (int i = 0; i < 3; ++i) {
    f.now += 0.006;
    f.frame(0, 51 + i);
    f.engine->on_tick(f.now);
  }
  EXPECT_TRUE(f.engine->stale(1));
  EXPECT_FALSE(f.engine->stale(0));
}

TEST(Engine, OutputEveryAveragesEstimates) {
  Fixture f("[can]\noutput_every = 4\nhealth_period_s = 1000\n");
  f.engine->on_tick(f.now);
  const std::size_t base = f.sink.count;
  for (int k = 0; k < 12; ++k) {
    f.frame(0, k);
    f.frame(1, k);
    f.now += 0.0005;
  }
  EXPECT_EQ(f.counters.estimates, 12u);
  EXPECT_EQ(f.counters.published, 3u);
  const auto rs = f.sink.rate_states(base);
  ASSERT_EQ(rs.size(), 3u);
  EXPECT_EQ(rs[0].counter + 1, rs[1].counter);
  // The average's time is the mean of the 4 instants: 1.5 sample periods after the first.
  const double t0 = test::sample_time(0) + 1.0;
  EXPECT_NEAR(rs[0].timestamp_us * 1e-6, std::fmod(t0 + 1.5 / 2048.0, 4294.967296), 2e-6);
}

TEST(Engine, TheForwardFilterSendsItsRollAngleAfterEachRateState) {
  // With output_every = 2, each output's roll angle is the mean of its two estimates' (at
  // their mean time), right after the rate-state frame with the same counter and time.
  Fixture f("[can]\noutput_every = 2\nhealth_period_s = 1000\n[filter]\nmode = \"forward\"\n");
  f.engine->on_tick(f.now);
  const std::size_t base = f.sink.count;
  for (int k = 0; k < 12; ++k) {
    f.frame(0, k);
    f.frame(1, k);
    f.now += 0.0005;
  }
  ASSERT_EQ(f.counters.published, 6u);
  std::vector<can::RollState> rolls;
  for (std::size_t i = base; i < f.sink.count; ++i) {
    can::RollState r;
    if (can::decode_roll_state(f.sink.frames[i], r) != can::Reject::kNone) continue;
    can::RateState s;
    ASSERT_EQ(can::decode_rate_state(f.sink.frames[i - 1], s), can::Reject::kNone) << i;
    EXPECT_EQ(r.counter, s.counter);
    EXPECT_EQ(r.timestamp_us, s.timestamp_us);
    rolls.push_back(r);
  }
  ASSERT_EQ(rolls.size(), 6u);
  // The motion's p is constant: the angle at an output's mean time t is p (t - t_first).
  const double p = test::Motion{}.w.x();
  const double t_first = test::sample_time(0) + 1.0;
  for (std::size_t n = 0; n < rolls.size(); ++n) {
    const double t = t_first + (2.0 * static_cast<double>(n) + 0.5) / 2048.0;
    EXPECT_NEAR(rolls[n].roll, p * (t - t_first), 0.02 * p * (t - t_first)) << n;
    EXPECT_GT(rolls[n].roll_sigma, 0.0F);
    if (n > 0) {
      EXPECT_GE(rolls[n].roll_sigma, rolls[n - 1].roll_sigma);  // it integrates
    }
  }
  // Without the filter: no roll-state frame, and no roll-angle message.
  Fixture off("[can]\nhealth_period_s = 1000\n");
  for (int k = 0; k < 3; ++k) {
    off.frame(0, k);
    off.frame(1, k);
  }
  for (std::size_t i = 0; i < off.sink.count; ++i) {
    EXPECT_NE(can::classify(off.sink.frames[i]).type, can::FrameType::kRollState);
    EXPECT_FALSE(!off.sink.frames[i].extended && off.sink.frames[i].id == 312u);
  }
}

TEST(Engine, HealthFramesCarryStateAndCounters) {
  Fixture f("[can]\nhealth_period_s = 0.1\n");
  f.engine->on_tick(f.now);
  auto h = f.sink.healths();
  ASSERT_EQ(h.size(), 1u);
  EXPECT_EQ(h[0].state, can::DaemonState::kStarting);
  EXPECT_EQ(h[0].clusters_configured, 2);
  EXPECT_EQ(h[0].entries[0].state, can::ClusterState::kUnseen);
  for (int k = 0; k < 3; ++k) {
    f.frame(0, k);
    f.frame(1, k);
  }
  f.now += 0.05;
  f.engine->on_tick(f.now);
  EXPECT_EQ(f.sink.healths().size(), 1u);  // not due yet
  f.now += 0.051;
  f.engine->on_tick(f.now);
  h = f.sink.healths();
  ASSERT_EQ(h.size(), 2u);
  // 0.1 s after the last estimate with a 0.05 s stale timeout: no output, clusters stale.
  EXPECT_EQ(h[1].state, can::DaemonState::kNoOutput);
  EXPECT_EQ(h[1].frames_received, 6u);
  EXPECT_EQ(h[1].estimates_published, 3u);
  EXPECT_EQ(h[1].entries[1].state, can::ClusterState::kStale);
  const can::DaemonState stopping = can::DaemonState::kStopping;
  f.engine->send_health(f.now, &stopping);
  EXPECT_EQ(f.sink.healths().back().state, can::DaemonState::kStopping);
}

TEST(Engine, AReloadContinuesTheOutputCounters) {
  Fixture f("[can]\nhealth_period_s = 1000\n");
  for (int k = 0; k < 3; ++k) {
    f.frame(0, k);
    f.frame(1, k);
  }
  auto next = std::make_unique<Engine>(f.config, f.counters, f.sink, &f.observer, f.now,
                                       f.engine.get());
  f.engine = std::move(next);
  f.frame(0, 3);
  f.frame(1, 3);
  const auto rs = f.sink.rate_states();
  ASSERT_EQ(rs.size(), 4u);
  for (std::size_t i = 1; i < rs.size(); ++i) EXPECT_EQ(rs[i].counter, rs[i - 1].counter + 1);
  // Other output settings: a new encoder, counting from the start again.
  Config other = f.config;
  other.can.output.node_id = 9;
  Engine fresh(other, f.counters, f.sink, &f.observer, f.now, f.engine.get());
  fresh.on_frame(sample_frame(other.clusters[0], 4), f.now);
  fresh.on_frame(sample_frame(other.clusters[1], 4), f.now);
  EXPECT_EQ(f.counters.published, 5u);
}

TEST(Engine, NoAllocationPerFrameInSteadyState) {
  Fixture f("[can]\nhealth_period_s = 0.01\noutput_every = 2\n");
  int k = 0;
  const auto run = [&](int n) {
    for (int i = 0; i < n; ++i, ++k) {
      f.frame(0, k);
      if (k % 7 != 3) f.frame(1, k);  // some incomplete sets: deadline path
      f.now += 0.0005;
      f.engine->on_tick(f.now);
      if (k % 7 == 3) {
        f.now += 0.006;
        f.engine->on_tick(f.now);
      }
    }
  };
  run(50);  // warm-up: estimator windows, first health frames
  f.sink.count = 0;
  const long before = test::allocation_count();
  run(400);
  const long after = test::allocation_count();
  EXPECT_EQ(after, before) << "allocations in steady state";
  EXPECT_GT(f.counters.sets_deadline, 40u);
  EXPECT_GT(f.counters.health_frames, 10u);
}

}  // namespace
}  // namespace gyroless
