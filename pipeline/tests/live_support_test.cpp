// The pieces the live daemon adds to the pipeline library: the pending-instant queries, the
// shared health bookkeeping and the output averager.
#include "gyroless/pipeline/decimate.hpp"
#include "gyroless/pipeline/health.hpp"
#include "gyroless/pipeline/period_grid.hpp"
#include "gyroless/pipeline/pipeline.hpp"

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace gyroless {
namespace {

using test::exact_sample;
using test::Motion;
using test::sample_time;

Config two_clusters() { return parse_config(test::two_cluster_toml("gls", "information"), "t.toml"); }

TEST(PipelinePending, QueriesFollowTheInstant) {
  const Config cfg = two_clusters();
  Pipeline p(cfg);
  const Motion m;
  EXPECT_FALSE(p.pending());
  EXPECT_FALSE(p.pending_has(0));
  p.push(1, sample_time(0), exact_sample(cfg.clusters[0], sample_time(0), m));
  EXPECT_TRUE(p.pending());
  EXPECT_DOUBLE_EQ(p.pending_time(), sample_time(0));
  EXPECT_TRUE(p.pending_has(0));
  EXPECT_FALSE(p.pending_has(1));
  EXPECT_TRUE(p.in_pending(sample_time(0)));
  EXPECT_FALSE(p.in_pending(sample_time(1)));
  p.push(2, sample_time(0), exact_sample(cfg.clusters[1], sample_time(0), m));
  EXPECT_TRUE(p.pending_has(1));
  const Estimate* e = p.flush();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->clusters, 2);
  EXPECT_FALSE(p.pending());
  EXPECT_FALSE(p.pending_has(0));
}

TEST(HealthTracker, StatesFollowSamplesAndTime) {
  const Config cfg = two_clusters();
  Pipeline p(cfg);
  HealthTracker h(cfg);
  ASSERT_EQ(h.size(), 2u);
  const double stale = cfg.can.stale_timeout_s;
  EXPECT_TRUE(h.stale(0, 0.0));  // never seen
  auto e = h.update(0.0, p, {});
  EXPECT_EQ(e[0].state, can::ClusterState::kUnseen);
  EXPECT_EQ(e[0].cluster_id, 1);
  EXPECT_EQ(e[1].cluster_id, 2);
  const Motion m;
  p.push(1, sample_time(0), exact_sample(cfg.clusters[0], sample_time(0), m));
  p.flush();  // cluster 2 absent from this instant
  h.good_sample(0, 10.0);
  EXPECT_FALSE(h.stale(0, 10.0 + stale * 0.5));
  EXPECT_TRUE(h.stale(0, 10.0 + stale * 1.5));
  e = h.update(10.0, p, {});
  EXPECT_EQ(e[0].state, can::ClusterState::kOk);
  EXPECT_EQ(e[1].state, can::ClusterState::kUnseen);
  h.good_sample(1, 10.0);
  e = h.update(10.0, p, {});
  EXPECT_EQ(e[1].state, can::ClusterState::kExcluded);  // seen, but not in the last instant
  e = h.update(10.0 + 2 * stale, p, {});
  EXPECT_EQ(e[0].state, can::ClusterState::kStale);
  // A rejection recorded by the intake wins.
  std::vector<can::ClusterIntakeCounters> intake(2);
  intake[0].last_reject = can::Reject::kBadCrc;
  intake[1].last_reject = can::Reject::kSaturated;
  intake[1].problem_mask = 0x41;
  e = h.update(10.0, p, intake);
  EXPECT_EQ(e[0].state, can::ClusterState::kBadFrames);
  EXPECT_EQ(e[1].state, can::ClusterState::kSensorFault);
  EXPECT_EQ(e[1].problem_mask, 0x41);
  EXPECT_EQ(daemon_state_of(Quality::kDegraded), can::DaemonState::kDegraded);
}

Estimate est(double t, double w, Quality q, std::uint32_t flags = 0, int clusters = 2) {
  Estimate e;
  e.t = t;
  e.w = Vec3(w, 2 * w, -w);
  e.alpha = Vec3(10 * w, 0, 1);
  e.cov = Mat6::Identity() * (w * w + 1.0);
  e.quality = q;
  e.flags = flags;
  e.clusters = clusters;
  return e;
}

TEST(PeriodGrid, GridTimesAreComputedNotAccumulated) {
  // Samples every 0.5 ms, a health period of 10 ms: a frame on each sample at k * 10 ms. Adding
  // 0.01 up gave 0.030000000000000002, and the frame of 0.03 came one sample late.
  PeriodGrid g(0.01);
  std::vector<int> at;
  for (int k = 0; k < 2001; ++k) {
    const double t = k * 0.0005;
    if (g.due(t)) {
      at.push_back(k);
      g.advance(t);
    }
  }
  ASSERT_EQ(at.size(), 101u);  // 0 .. 1 s
  for (std::size_t i = 0; i < at.size(); ++i) EXPECT_EQ(at[i], static_cast<int>(20 * i)) << i;
  // A gap skips the periods without an event and keeps the grid.
  PeriodGrid h(0.01);
  h.start(1.0);
  EXPECT_TRUE(h.due(1.0));
  h.advance(1.0);
  EXPECT_FALSE(h.due(1.0099));
  EXPECT_TRUE(h.due(1.0537));
  h.advance(1.0537);
  EXPECT_DOUBLE_EQ(h.next(), 1.06);
}

TEST(EstimateAverager, EveryOnePassesThrough) {
  EstimateAverager a(1);
  const Estimate in = est(1.0, 3.0, Quality::kDegraded, kFlagDegraded, 1);
  const Estimate* out = a.add(in);
  ASSERT_NE(out, nullptr);
  EXPECT_EQ(out->t, in.t);
  EXPECT_EQ(out->w, in.w);
  EXPECT_EQ(out->cov, in.cov);
  EXPECT_EQ(out->flags, in.flags);
  EXPECT_EQ(out->quality, in.quality);
  EXPECT_EQ(EstimateAverager(0).every(), 1);
}

TEST(EstimateAverager, AveragesGroupsOfN) {
  EstimateAverager a(3);
  EXPECT_EQ(a.add(est(1.0, 1.0, Quality::kGood)), nullptr);
  EXPECT_EQ(a.add(est(2.0, 2.0, Quality::kGood, kFlagSignFromHint)), nullptr);
  EXPECT_EQ(a.pending(), 2);
  const Estimate* out = a.add(est(3.0, 6.0, Quality::kGood));
  ASSERT_NE(out, nullptr);
  EXPECT_DOUBLE_EQ(out->t, 2.0);
  EXPECT_DOUBLE_EQ(out->w.x(), 3.0);
  EXPECT_DOUBLE_EQ(out->w.y(), 6.0);
  EXPECT_DOUBLE_EQ(out->alpha.x(), 30.0);
  EXPECT_DOUBLE_EQ(out->cov(0, 0), (2.0 + 5.0 + 37.0) / 3.0);  // mean of the covariances
  EXPECT_EQ(out->flags, static_cast<std::uint32_t>(kFlagSignFromHint));
  EXPECT_EQ(out->quality, Quality::kGood);
  EXPECT_EQ(a.pending(), 0);
  // Invalid members are left out of the mean and make the output degraded.
  a.add(est(4.0, 1.0, Quality::kGood));
  a.add(est(5.0, 99.0, Quality::kInvalid, kFlagInvalidInput));
  out = a.add(est(6.0, 3.0, Quality::kDegraded, kFlagDegraded, 1));
  ASSERT_NE(out, nullptr);
  EXPECT_DOUBLE_EQ(out->t, 5.0);
  EXPECT_DOUBLE_EQ(out->w.x(), 2.0);
  EXPECT_EQ(out->quality, Quality::kDegraded);
  EXPECT_EQ(out->clusters, 1);
  EXPECT_EQ(out->flags, static_cast<std::uint32_t>(kFlagInvalidInput | kFlagDegraded));
  // All invalid: invalid, at the last time.
  a.add(est(7.0, 1.0, Quality::kInvalid));
  a.add(est(8.0, 1.0, Quality::kInvalid));
  out = a.add(est(9.0, 1.0, Quality::kInvalid, kFlagNoRate));
  ASSERT_NE(out, nullptr);
  EXPECT_EQ(out->quality, Quality::kInvalid);
  EXPECT_DOUBLE_EQ(out->t, 9.0);
  EXPECT_EQ(out->flags, static_cast<std::uint32_t>(kFlagNoRate));
  a.add(est(10.0, 1.0, Quality::kGood));
  a.reset();
  EXPECT_EQ(a.pending(), 0);
}

}  // namespace
}  // namespace gyroless
