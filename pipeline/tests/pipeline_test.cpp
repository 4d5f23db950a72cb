// Pipeline: sample-instant assembly, estimation + fusion of two clusters, missing clusters,
// dropped samples, counters, the hint, and no allocation per sample.
#include "gyroless/pipeline/pipeline.hpp"
#include "gyroless/pipeline/health.hpp"

#include "test_support.hpp"

#include <gtest/gtest.h>

#include "counting_allocator.hpp"  // core/tests: counts every operator new

namespace gyroless {
namespace {

using test::exact_sample;
using test::Motion;
using test::sample_time;

Config config_for(const std::string& method, const std::string& fusion = "information") {
  return parse_config(test::two_cluster_toml(method, fusion), "test.toml");
}

void expect_estimate(const Estimate& e, const Motion& m, double tol_w, double tol_a) {
  EXPECT_TRUE(e.usable()) << describe_flags(e.flags);
  EXPECT_LT((e.w - m.w).cwiseAbs().maxCoeff(), tol_w) << e.w.transpose();
  EXPECT_LT((e.alpha - m.alpha).cwiseAbs().maxCoeff(), tol_a) << e.alpha.transpose();
}

TEST(Pipeline, ConfigNamesAgreeWithTheEstimator) {
  for (const auto name : kMethodNames) {
    const auto m = parse_method(name);
    ASSERT_TRUE(m);
    EXPECT_EQ(parse_method(name), m);
    EXPECT_EQ(std::string_view(to_string(*m)), name);
  }
  for (const auto name : kFusionNames) {
    const auto f = parse_fusion(name);
    ASSERT_TRUE(f);
    EXPECT_EQ(parse_fusion(name), f);
    EXPECT_EQ(std::string_view(to_string(*f)), name);
  }
}

TEST(Pipeline, InstantCompletesWhenALaterTimeArrives) {
  const Config cfg = config_for("gls");
  Pipeline p(cfg);
  const Motion m;
  const ClusterConfig& a = cfg.clusters[0];
  const ClusterConfig& b = cfg.clusters[1];
  EXPECT_EQ(p.cluster_count(), 2u);
  EXPECT_EQ(p.cluster_index(1), 0);
  EXPECT_EQ(p.cluster_index(2), 1);
  EXPECT_EQ(p.cluster_index(3), -1);

  auto r = p.push(1, sample_time(0), exact_sample(a, sample_time(0), m));
  EXPECT_EQ(r.status, PushStatus::kAccepted);
  EXPECT_EQ(r.emitted, nullptr);
  r = p.push(2, sample_time(0), exact_sample(b, sample_time(0), m));
  EXPECT_EQ(r.status, PushStatus::kAccepted);
  EXPECT_EQ(r.emitted, nullptr);
  r = p.push(2, sample_time(1), exact_sample(b, sample_time(1), m));  // order within: any
  ASSERT_NE(r.emitted, nullptr);
  const Estimate first = *r.emitted;
  EXPECT_EQ(first.t, sample_time(0));
  EXPECT_EQ(first.clusters, 2);
  EXPECT_EQ(first.flags & kFlagDegraded, 0u) << describe_flags(first.flags);
  expect_estimate(first, m, 1e-10, 1e-8);
  EXPECT_TRUE(p.present(0));
  EXPECT_TRUE(p.present(1));
  // Each cluster's own estimate, in the body frame, is right too (cluster 2 is rotated).
  expect_estimate(p.cluster_estimate(0), m, 1e-9, 1e-7);
  expect_estimate(p.cluster_estimate(1), m, 1e-9, 1e-7);

  const double t1 = sample_time(1) + 0.5e-9;  // same instant, within the tolerance
  r = p.push(1, t1, exact_sample(a, t1, m));
  EXPECT_EQ(r.status, PushStatus::kAccepted);
  EXPECT_EQ(r.emitted, nullptr);
  const Estimate* last = p.flush();
  ASSERT_NE(last, nullptr);
  EXPECT_EQ(last->t, sample_time(1));
  EXPECT_EQ(last->clusters, 2);
  expect_estimate(*last, m, 1e-9, 1e-7);
  EXPECT_EQ(p.flush(), nullptr);  // nothing pending

  EXPECT_EQ(p.counters().samples, 4u);
  EXPECT_EQ(p.counters().outputs, 2u);
  EXPECT_EQ(p.counters().outputs_good, 2u);
  EXPECT_EQ(p.counters().dropped(), 0u);
  ASSERT_EQ(p.cluster_counters().size(), 2u);
  EXPECT_EQ(p.cluster_counters()[0].id, 1);
  EXPECT_EQ(p.cluster_counters()[0].samples, 2u);
  EXPECT_EQ(p.cluster_counters()[1].samples, 2u);
  EXPECT_EQ(p.cluster_counters()[1].missing, 0u);
}

TEST(Pipeline, MissingClusterGivesADegradedEstimate) {
  const Config cfg = config_for("gls");
  Pipeline p(cfg);
  const Motion m;
  p.push(1, sample_time(0), exact_sample(cfg.clusters[0], sample_time(0), m));
  const auto r = p.push(1, sample_time(1), exact_sample(cfg.clusters[0], sample_time(1), m));
  ASSERT_NE(r.emitted, nullptr);
  EXPECT_EQ(r.emitted->clusters, 1);
  EXPECT_NE(r.emitted->flags & kFlagDegraded, 0u) << describe_flags(r.emitted->flags);
  EXPECT_EQ(r.emitted->quality, Quality::kDegraded);
  expect_estimate(*r.emitted, m, 1e-9, 1e-7);
  EXPECT_TRUE(p.present(0));
  EXPECT_FALSE(p.present(1));
  EXPECT_EQ(p.cluster_counters()[1].missing, 1u);
  EXPECT_EQ(p.counters().outputs_degraded, 1u);

  // Only cluster 2 in the next instant.
  p.flush();
  p.push(2, sample_time(2), exact_sample(cfg.clusters[1], sample_time(2), m));
  const Estimate* e = p.flush();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->clusters, 1);
  EXPECT_NE(e->flags & kFlagDegraded, 0u);
  expect_estimate(*e, m, 1e-9, 1e-7);
  EXPECT_EQ(p.cluster_counters()[0].missing, 1u);
}

TEST(Pipeline, FusionCombinesBothClusters) {
  // The two clusters see different rates (one is off by 0.01 rad/s): the fused estimate lies
  // between them, strictly inside, i.e. both contributed.
  const Config cfg = config_for("gls", "mean");
  Pipeline p(cfg);
  Motion m;
  Motion m2 = m;
  m2.w.x() += 0.01;
  p.push(1, sample_time(0), exact_sample(cfg.clusters[0], sample_time(0), m));
  p.push(2, sample_time(0), exact_sample(cfg.clusters[1], sample_time(0), m2));
  const Estimate* e = p.flush();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->clusters, 2);
  EXPECT_NEAR(e->w.x(), m.w.x() + 0.005, 1e-9);  // the plain mean
  EXPECT_NEAR(e->w.y(), m.w.y(), 1e-9);
}

TEST(Pipeline, DroppedSamples) {
  const Config cfg = config_for("closed-form");
  Pipeline p(cfg);
  const Motion m;
  const Channels y = exact_sample(cfg.clusters[0], sample_time(5), m);
  EXPECT_EQ(p.push(9, sample_time(5), y).status, PushStatus::kUnknownCluster);
  EXPECT_EQ(p.push(1, std::nan(""), y).status, PushStatus::kTimeNotFinite);
  EXPECT_EQ(p.push(1, sample_time(5), y).status, PushStatus::kAccepted);
  EXPECT_EQ(p.push(1, sample_time(5) + 1e-10, y).status, PushStatus::kDuplicate);
  EXPECT_EQ(p.push(2, sample_time(4), y).status, PushStatus::kTimeBackwards);
  const auto r = p.push(2, sample_time(6), y);
  EXPECT_EQ(r.status, PushStatus::kAccepted);
  ASSERT_NE(r.emitted, nullptr);
  ASSERT_NE(p.flush(), nullptr);
  // An instant that was already emitted cannot take more samples.
  EXPECT_EQ(p.push(1, sample_time(6), y).status, PushStatus::kTimeBackwards);
  EXPECT_EQ(p.counters().unknown_cluster, 1u);
  EXPECT_EQ(p.counters().time_not_finite, 1u);
  EXPECT_EQ(p.counters().duplicates, 1u);
  EXPECT_EQ(p.counters().time_backwards, 2u);
  EXPECT_EQ(p.counters().dropped(), 5u);
  EXPECT_EQ(p.counters().samples, 2u);
}

TEST(Pipeline, InvalidSamplesStillGiveAnOutputRow) {
  const Config cfg = config_for("gls");
  Pipeline p(cfg);
  Channels y = Channels::Constant(std::nan(""));
  p.push(1, 0.0, y);
  p.push(2, 0.0, y);
  const Estimate* e = p.flush();
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->quality, Quality::kInvalid);
  EXPECT_EQ(e->t, 0.0);
  EXPECT_EQ(p.cluster_counters()[0].invalid, 1u);
  EXPECT_EQ(p.cluster_counters()[1].invalid, 1u);
  EXPECT_EQ(p.counters().outputs_invalid, 1u);
}

TEST(Pipeline, FixedOnlyUsesThePreviousFusedRateAsTheHint) {
  // fixed-only cannot tell w from -w; with the hint the sign follows the first usable fused
  // rate of the previous instant, in each cluster's own frame.
  const Config cfg = config_for("fixed-only");
  Pipeline p(cfg);
  const Motion m;
  int hinted = 0;
  Estimate last;
  for (int k = 0; k < 6; ++k) {
    for (std::size_t c = 0; c < 2; ++c) {
      const auto r =
          p.push(cfg.clusters[c].id, sample_time(k), exact_sample(cfg.clusters[c], sample_time(k), m));
      if (r.emitted != nullptr) {
        last = *r.emitted;
        if (last.flags & kFlagSignFromHint) ++hinted;
      }
    }
  }
  EXPECT_GT(hinted, 0) << describe_flags(last.flags);
  // All later instants agree with the first in sign.
  EXPECT_GT(last.w.dot(m.w), 0.0);
}

TEST(Pipeline, PushAndFlushDoNotAllocate) {
  for (const char* method : {"gls", "ml", "closed-form", "fixed-only", "merhav", "gls+forward"}) {
    const bool filtered = std::string(method) == "gls+forward";
    Config cfg = config_for(filtered ? "gls" : method);
    if (filtered) cfg.filter.mode = FilterMode::kForward;  // the motion-model filter too
    Pipeline p(cfg);
    EXPECT_EQ(p.filtering(), filtered);
    const Motion m;
    std::vector<Channels> ya;
    std::vector<Channels> yb;
    for (int k = 0; k < 64; ++k) {
      ya.push_back(exact_sample(cfg.clusters[0], sample_time(k), m));
      yb.push_back(exact_sample(cfg.clusters[1], sample_time(k), m));
    }
    const long before = test::allocation_count();
    std::uint64_t emitted = 0;
    for (int k = 0; k < 64; ++k) {
      if (p.push(1, sample_time(k), ya[static_cast<std::size_t>(k)]).emitted) ++emitted;
      if (k % 5 != 3 && p.push(2, sample_time(k), yb[static_cast<std::size_t>(k)]).emitted) {
        ++emitted;
      }
    }
    if (p.flush()) ++emitted;
    const long after = test::allocation_count();
    EXPECT_EQ(after - before, 0) << method;
    EXPECT_EQ(emitted, 64u) << method;
  }
}

TEST(Pipeline, TheForwardFilterIsCausalAndOffChangesNothing) {
  // mode = "off" gives the per-sample estimates exactly; "forward" gives the filter's, with the
  // first flagged filter-reset, a roll angle that integrates p, and its output for the first
  // instants the same whether or not later samples follow.
  const Config off = config_for("gls");
  Config fwd = off;
  fwd.filter.mode = FilterMode::kForward;
  const Motion m;
  const auto run = [&](const Config& cfg, int n) {
    Pipeline p(cfg);
    std::vector<Estimate> out;
    std::vector<double> roll;
    for (int k = 0; k < n; ++k) {
      for (const auto& c : cfg.clusters) {
        if (const auto* e = p.push(c.id, sample_time(k), exact_sample(c, sample_time(k), m)).emitted) {
          out.push_back(*e);
          roll.push_back(p.roll().rad);
        }
      }
    }
    if (const auto* e = p.flush()) {
      out.push_back(*e);
      roll.push_back(p.roll().rad);
    }
    return std::pair{out, roll};
  };
  Config plain = off;
  plain.filter = FilterOptions{};
  const auto [a, ra] = run(off, 30);
  const auto [b, rb] = run(plain, 30);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].w, b[k].w);
    EXPECT_EQ(a[k].cov, b[k].cov);
    EXPECT_TRUE(std::isnan(ra[k]));  // no filter, no roll angle
  }
  const auto [f30, r30] = run(fwd, 30);
  const auto [f12, r12] = run(fwd, 12);
  ASSERT_EQ(f30.size(), 30u);
  EXPECT_TRUE(f30[0].flags & kFlagFilterReset);
  for (std::size_t k = 1; k < f30.size(); ++k) EXPECT_FALSE(f30[k].flags & kFlagFilterReset) << k;
  for (std::size_t k = 0; k + 1 < f12.size(); ++k) {  // (the last of f12 came from flush)
    EXPECT_EQ(f12[k].w, f30[k].w) << k;
    EXPECT_EQ(r12[k], r30[k]) << k;
  }
  // The samples hold w fixed while claiming alpha != 0 (not a consistent motion): the roll
  // angle is p t to within what alpha_x could have added, alpha_x t^2 / 2.
  const double t_end = f30.back().t;
  EXPECT_NEAR(r30.back(), m.w.x() * t_end, 0.5 * std::abs(m.alpha.x()) * t_end * t_end);
}

TEST(Pipeline, CountsWhatTheFilterDidAndFindsAMotionItsModelDoesNotExplain) {
  // A constant rate (alpha = 0, which the model predicts exactly): the filter fuses every
  // estimate after its start and opens on none. Samples that hold w fixed while claiming an
  // alpha of a few hundred rad/s^2 (no motion does that: w would move by 0.2 rad/s per sample)
  // leave the model on most steps, and filter_activity says so.
  Config cfg = config_for("gls");
  cfg.filter.mode = FilterMode::kForward;
  const auto run = [&](const Motion& m, int n) {
    Pipeline p(cfg);
    for (int k = 0; k < n; ++k)
      for (const auto& c : cfg.clusters) p.push(c.id, sample_time(k), exact_sample(c, sample_time(k), m));
    p.flush();
    return p.counters();
  };
  Motion steady;
  steady.alpha = Vec3::Zero();
  const PipelineCounters good = run(steady, 400);
  EXPECT_EQ(good.filter_fused, 400u);
  EXPECT_EQ(good.filter_restarts, 1u);  // its start
  EXPECT_EQ(good.filter_opened, 0u);
  EXPECT_FALSE(filter_activity(good, PipelineCounters{}).model_unexplained());

  Motion inconsistent;
  inconsistent.alpha *= 100.0;  // 300-520 rad/s^2, and w does not move
  const PipelineCounters bad = run(inconsistent, 400);
  EXPECT_EQ(bad.filter_fused, 400u);
  const FilterActivity a = filter_activity(bad, PipelineCounters{});
  std::printf("inconsistent samples: %llu of %llu fused estimates opened, %llu restarts\n",
              static_cast<unsigned long long>(a.opened), static_cast<unsigned long long>(a.fused),
              static_cast<unsigned long long>(a.restarts));
  EXPECT_TRUE(a.model_unexplained());
  // Between two readings: only what happened since the first (and all of it after a reload,
  // where the counters start again).
  PipelineCounters half = bad;
  half.filter_fused = 200;
  half.filter_opened = a.opened / 2;
  half.filter_restarts = 1;
  const FilterActivity since = filter_activity(bad, half);
  EXPECT_EQ(since.fused, 200u);
  EXPECT_EQ(since.opened, a.opened - a.opened / 2);
  EXPECT_EQ(filter_activity(half, bad).fused, half.filter_fused);  // fewer: started again
  // Too few estimates to judge.
  EXPECT_FALSE((FilterActivity{FilterActivity::kMinFused - 1, FilterActivity::kMinFused - 1, 0}).model_unexplained());
}

TEST(Pipeline, PushWithAMeasuredPhaseUsesItInsteadOfTheConfiguredOne) {
  // The sensors' drive runs 0.7 rad ahead of what the configuration says; the frame's phase
  // tells the truth. ML works at any phase.
  const Config cfg = config_for("ml");
  const Motion m;
  ClusterConfig shifted = cfg.clusters[0];
  shifted.geometry.phase_rad = Vec3(0.7, 0.7, 0.7);
  Pipeline with_phase(cfg);
  Pipeline without(cfg);
  const Estimate* a = nullptr;
  const Estimate* b = nullptr;
  const long before = test::allocation_count();
  for (int k = 0; k < 4; ++k) {
    const double t = sample_time(k) + 1e-4;  // off phase lock
    const Channels y = exact_sample(shifted, t, m);
    const Vec3 phase = shifted.geometry.phase_at(t);
    if (auto r = with_phase.push(1, t, y, phase); r.emitted) a = r.emitted;
    if (auto r = without.push(1, t, y); r.emitted) b = r.emitted;
  }
  EXPECT_EQ(test::allocation_count() - before, 0);  // the overload does not allocate either
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  EXPECT_LT((a->w - m.w).cwiseAbs().maxCoeff(), 1e-6) << a->w.transpose();
  EXPECT_GT((b->w - m.w).cwiseAbs().maxCoeff(), 1e-2) << b->w.transpose();
  // With the configured phase passed in, both overloads agree exactly.
  Pipeline p1(cfg);
  Pipeline p2(cfg);
  const double t = sample_time(3);
  const Channels y = exact_sample(cfg.clusters[0], t, m);
  p1.push(1, t, y);
  p2.push(1, t, y, cfg.clusters[0].geometry.phase_at(t));
  const Estimate e1 = *p1.flush();
  const Estimate e2 = *p2.flush();
  EXPECT_EQ(e1.w, e2.w);
  EXPECT_EQ(e1.alpha, e2.alpha);
}

TEST(Pipeline, AFaultySensorIsIsolatedReportedAndTheClusterKeepsContributing) {
  // [fdir] on (the configuration's default): cluster 1's F2 reads 2 g too much on y from
  // instant 10. Its estimates go on without F2, flagged sensor-isolated; the event is reported
  // once; the health entry shows F2 in the problem mask and the state sensor fault.
  const Config cfg = config_for("gls", "mean");
  ASSERT_TRUE(cfg.estimator.fdir.enabled);
  Pipeline p(cfg);
  HealthTracker health(cfg);
  const Motion m;
  std::size_t isolated_events = 0, flagged = 0, both = 0, emitted = 0;
  const auto take = [&](const Estimate* e) {
    if (e == nullptr) return;  // the events are those of the instant just completed
    for (const auto& ev : p.fdir_events()) {
      EXPECT_EQ(ev.cluster, 1);
      EXPECT_EQ(ev.event.sensor, 2);
      if (ev.event.kind == FdirEvent::Kind::kIsolated) ++isolated_events;
    }
    ++emitted;
    flagged += (e->flags & kFlagSensorIsolated) != 0;
    both += e->clusters == 2;
    if (e->t >= sample_time(20)) {
      EXPECT_NE(e->flags & kFlagSensorIsolated, 0u) << e->t;
      EXPECT_LT((e->w - m.w).cwiseAbs().maxCoeff(), 1e-6) << e->w.transpose();
    }
    if (e->t < sample_time(10)) {
      EXPECT_EQ(e->flags & kFlagSensorIsolated, 0u) << e->t;
    }
  };
  for (int k = 0; k < 60; ++k) {
    const double t = sample_time(k);
    Channels y1 = exact_sample(cfg.clusters[0], t, m);
    if (k >= 10) y1[3 * 2 + 1] += 2.0 * 9.80665;
    take(p.push(1, t, y1).emitted);
    take(p.push(2, t, exact_sample(cfg.clusters[1], t, m)).emitted);
    health.good_sample(0, t);
    health.good_sample(1, t);
  }
  take(p.flush());
  EXPECT_EQ(emitted, 60u);
  EXPECT_EQ(both, 60u);  // the cluster is never dropped
  EXPECT_GE(flagged, 40u);
  EXPECT_EQ(isolated_events, 1u);
  EXPECT_EQ(p.isolated_sensors(0), 1u << 2);
  EXPECT_EQ(p.isolated_sensors(1), 0u);
  const auto entries = health.update(sample_time(60), p, {});
  ASSERT_EQ(entries.size(), 2u);
  EXPECT_EQ(entries[0].state, can::ClusterState::kSensorFault);
  EXPECT_EQ(entries[0].problem_mask, 1u << 2);
  EXPECT_EQ(entries[1].state, can::ClusterState::kOk);
  EXPECT_EQ(entries[1].problem_mask, 0u);
}

TEST(Pipeline, RejectsAConfigWithoutClusters) {
  Config cfg = config_for("gls");
  cfg.clusters.clear();
  EXPECT_THROW(Pipeline{cfg}, std::invalid_argument);
}

}  // namespace
}  // namespace gyroless
