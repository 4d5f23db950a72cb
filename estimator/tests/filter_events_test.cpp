// The motion-model filter and smoother through the events of a coning flight: a spin-up and a
// kick followed without lag (the limits, over many seeds and on mirrored events), the
// axis an event is on opened alone, a slowly building lag found by its drift, and the ramp
// after a jump filtered again (docs/estimators.md section 7). Fixed seeds; the flight is
// analytic (coning_flight.hpp).
#include "coning_flight.hpp"

#include "gyroless/core/chi2.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

namespace gyroless {
namespace {

using namespace test;  // the flight and its statistics

/// The single-step innovation tests of measurement m against the filter's prediction from its
/// last fused step (recomputed densely): the NIS of q's axis alone (w_y, alpha_y: 2 dof) and of
/// all six (6 dof).
struct SingleStepNis {
  double axis_y{0.0};
  double all{0.0};
};
SingleStepNis single_step_nis(const RateFilter::Step& last, const Estimate& m) {
  const double dt = m.t - last.t;
  const RateFilter::StateMat f = RateFilter::transition(dt);
  const RateFilter::StateVec x = f * last.x;
  const RateFilter::StateMat p = f * last.p * f.transpose() + RateFilter::process_noise(dt, last.q);
  Vec6 nu;
  nu << m.w - x.segment<3>(1), m.alpha - x.segment<3>(4);
  const Mat6 s = p.block<6, 6>(1, 1) + m.cov;
  const Eigen::Vector2d n(nu[1], nu[4]);
  Eigen::Matrix2d sa;
  sa << s(1, 1), s(1, 4), s(4, 1), s(4, 4);
  return {n.dot(sa.ldlt().solve(n)), nu.dot(s.ldlt().solve(nu))};
}

TEST(Filter, FollowsASpinUpAndAKickWithoutLag) {
  // Over each event the filter's RMS must not exceed per-sample ML's there (spin-up 1.0x, kick
  // 1.5x) on any component: the innovation test opens the process noise.
  Flight flight;
  flight.events = true;
  const Flown run = fly(flight, 1, 1000, 77);
  const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
  const std::vector<Estimate> smo = estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)));
  const struct { const char* name; double from, to, limit; } events[] = {
      {"spin-up", flight.spin_up_t, flight.spin_up_window_end(), 1.0},
      {"kick", flight.kick_t, flight.kick_window_end(), 1.5}};
  for (const auto& ev : events) {
    const Vec6 base = rms(run, run.per_sample, ev.from, ev.to);
    const Vec6 rf = rms(run, fwd, ev.from, ev.to).cwiseQuotient(base);
    const Vec6 rs = rms(run, smo, ev.from, ev.to).cwiseQuotient(base);
    for (int c = 0; c < 6; ++c) {
      EXPECT_LE(rf[c], ev.limit) << ev.name << ", forward, component " << c;
      EXPECT_LE(rs[c], ev.limit) << ev.name << ", smoother, component " << c;
    }
    std::printf("%s: forward / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f; smoother %.3f %.3f "
                "%.3f | %.3f %.3f %.3f\n", ev.name, rf[0], rf[1], rf[2], rf[3], rf[4], rf[5],
                rs[0], rs[1], rs[2], rs[3], rs[4], rs[5]);
  }
}

TEST(Filter, EventsOverManySeedsOpenOnlyTheirAxis) {
  // The spin-up (p) and the kick (q) on 12 flights of other seeds, 1 and 2 clusters. On the
  // event's own axis alpha changes by ~130 of its sigmas per sample, and after each of the
  // event's jerk steps the filter must learn the new jerk and snap again: the limits
  // (1.0x spin-up, 1.5x kick) must hold on every one of these seeds (with the jerk-only model
  // the spin-up's reached 1.04; on 24 other seeds the snap model's reaches 1.01 at worst,
  // docs/estimators.md section 7). The other axes must keep filtering (opening is
  // per axis): their mean ratio on alpha stays well below 1, near the steady state's 0.34-0.40.
  Flight flight;
  flight.events = true;
  for (const int clusters : {1, 2}) {
    const int seeds = 12;
    const std::vector<WindowRatios> r = window_ratios(
        flight, clusters, seeds, 2000,
        {{flight.spin_up_t, flight.spin_up_window_end()}, {flight.kick_t, flight.kick_window_end()}}, false);
    const Vec6 mean[2] = {r[0].forward.mean, r[1].forward.mean}, worst[2] = {r[0].forward.worst, r[1].forward.worst};
    const struct { const char* name; int axis; double limit, worst; } events[2] = {{"spin-up", 0, 1.0, 1.0},
                                                                               {"kick", 1, 1.5, 1.5}};
    for (int e = 0; e < 2; ++e) {
      for (int c = 0; c < 6; ++c) {
        EXPECT_LE(mean[e][c], events[e].limit) << clusters << " clusters, " << events[e].name << ", component " << c;
        EXPECT_LE(worst[e][c], events[e].worst) << clusters << " clusters, " << events[e].name << ", component " << c;
      }
      for (int a = 0; a < 3; ++a) {
        if (a == events[e].axis) continue;
        EXPECT_LE(mean[e][3 + a], 0.75) << clusters << " clusters, " << events[e].name << ": alpha of quiet axis " << a;
      }
      std::printf("%d clusters, %s over %d seeds: forward / per-sample mean %.3f %.3f %.3f | %.3f %.3f %.3f, "
                  "worst %.3f %.3f %.3f | %.3f %.3f %.3f\n", clusters, events[e].name, seeds,
                  mean[e][0], mean[e][1], mean[e][2], mean[e][3], mean[e][4], mean[e][5],
                  worst[e][0], worst[e][1], worst[e][2], worst[e][3], worst[e][4], worst[e][5]);
    }
  }
}

TEST(Filter, MirroredEventsAreFollowedAsTheOriginals) {
  // Events the defaults were not chosen on: the kick on r instead of q, the kick of -6 rad/s,
  // and a spin-down 94 -> 30 rad/s in 10 ms. Nothing in the filter prefers an axis or a sign,
  // so each must be followed as its original is (EventsOverManySeedsOpenOnlyTheirAxis): the
  // issue's limits (1.0x spin, 1.5x kick) on every flight and every component (so on the mean
  // too), forward and smoothed, and the quiet axes filtering through the event.
  struct Variant {
    const char* name;
    Flight flight;
    bool spin;  // the spin event is the one changed (else the kick)
    int axis;   // the event's axis
  };
  std::vector<Variant> variants(3);
  variants[0] = {"kick on r", Flight{}, false, 2};
  variants[0].flight.kick_axis = 2;
  variants[1] = {"kick of -6 rad/s", Flight{}, false, 1};
  variants[1].flight.kick_radps = -6.0;
  variants[2] = {"spin-down", Flight{}, true, 0};
  variants[2].flight.spin_from = 94.0;
  variants[2].flight.spin_to = 30.0;
  for (Variant& v : variants) {
    v.flight.events = true;
    const Flight& f = v.flight;
    const double from = v.spin ? f.spin_up_t : f.kick_t;
    const double to = v.spin ? f.spin_up_window_end() : f.kick_window_end();
    const double limit = v.spin ? 1.0 : 1.5;
    for (const int clusters : {1, 2}) {
      const int seeds = 8;
      const WindowRatios r = window_ratios(f, clusters, seeds, 4000, {{from, to}}, true)[0];
      const Vec6 &mean = r.forward.mean, &worst = r.forward.worst, &worst_smoothed = r.smoothed.worst;
      for (int c = 0; c < 6; ++c) {
        EXPECT_LE(worst[c], limit) << v.name << ", " << clusters << " clusters, forward, component " << c;
        EXPECT_LE(worst_smoothed[c], limit) << v.name << ", " << clusters << " clusters, smoother, component " << c;
      }
      for (int a = 0; a < 3; ++a) {
        if (a == v.axis) continue;
        EXPECT_LE(mean[3 + a], 0.75) << v.name << ", " << clusters << " clusters: alpha of quiet axis " << a;
      }
      std::printf("%s, %d clusters, over %d seeds: forward / per-sample mean %.3f %.3f %.3f | %.3f %.3f %.3f, "
                  "worst %.3f %.3f %.3f | %.3f %.3f %.3f; smoother worst %.3f %.3f %.3f | %.3f %.3f %.3f\n",
                  v.name, clusters, seeds, mean[0], mean[1], mean[2], mean[3], mean[4], mean[5], worst[0],
                  worst[1], worst[2], worst[3], worst[4], worst[5], worst_smoothed[0], worst_smoothed[1],
                  worst_smoothed[2], worst_smoothed[3], worst_smoothed[4], worst_smoothed[5]);
    }
  }
}

TEST(Filter, SustainedCrackleEventsStayWithinTheLimitsOnTheMean) {
  // The spin-up and the kick shaped as raised cosines and as minimum-jerk quintics (same change,
  // same duration), which the defaults were not chosen on. Inside either the crackle is
  // sustained (the spin-up's: pi^4 dw / (2 T^4) = 3.1e11 rad/s^5 for the raised cosine, a ramp
  // between +-360 dw / T^4 = 2.3e12 for the quintic), and a snap model that averages over even
  // one sample lags alpha by about one per-sample sigma: during the ramp the forward filter is
  // per-sample ML at best, and on single flights its p-dot is above it (on these seeds up to
  // 1.18x; docs/estimators.md section 7 says so and why). What holds, and is held here: the
  // issue's limit for the spin-up on the mean over the seeds forward, and on every flight
  // smoothed (the smoother's openings persist backward in time too, up to 16 times the forward
  // cover: with the forward pass's openings alone the raised cosine reached 1.08x, and with the
  // forward cover backward the quintic 1.38x / 1.22x with 1 / 2 clusters); the kick's 1.5x on
  // every flight, forward and smoothed; and the quiet axes filtering through both events. The
  // smoothed minimum-jerk spin-up's worst flight here is at 0.99 (1 cluster; 0.90 on the 24
  // seeds it was chosen on): the thinnest margin of these assertions.
  const struct { const char* name; Shape shape; } shapes[] = {{"raised-cosine", Shape::kRaisedCosine},
                                                              {"minimum-jerk", Shape::kQuintic}};
  for (const auto& sh : shapes) {
    Flight flight;
    flight.events = true;
    flight.spin_up_shape = sh.shape;
    flight.kick_shape = sh.shape;
    const char* name[2] = {"spin-up", "kick"};
    for (const int clusters : {1, 2}) {
      const int seeds = 12;
      const std::vector<WindowRatios> r = window_ratios(
          flight, clusters, seeds, 6000,
          {{flight.spin_up_t, flight.spin_up_window_end()}, {flight.kick_t, flight.kick_window_end()}}, true);
      const Vec6 mean[2] = {r[0].forward.mean, r[1].forward.mean}, worst[2] = {r[0].forward.worst, r[1].forward.worst};
      const Vec6 mean_smoothed[2] = {r[0].smoothed.mean, r[1].smoothed.mean};
      const Vec6 worst_smoothed[2] = {r[0].smoothed.worst, r[1].smoothed.worst};
      for (int c = 0; c < 6; ++c) {
        EXPECT_LE(mean[0][c], 1.0) << sh.name << ", " << clusters << " clusters, spin-up, forward, component " << c;
        EXPECT_LE(worst_smoothed[0][c], 1.0) << sh.name << ", " << clusters << " clusters, spin-up, smoother, component " << c;
        EXPECT_LE(worst[1][c], 1.5) << sh.name << ", " << clusters << " clusters, kick, forward, component " << c;
        EXPECT_LE(worst_smoothed[1][c], 1.5) << sh.name << ", " << clusters << " clusters, kick, smoother, component " << c;
      }
      for (int e = 0; e < 2; ++e) {
        for (int a = 0; a < 3; ++a) {
          if (a == e) continue;  // the spin-up is on p (axis 0), the kick on q (axis 1)
          EXPECT_LE(mean[e][3 + a], 0.75) << sh.name << ", " << clusters << " clusters, " << name[e]
                                          << ": alpha of quiet axis " << a;
        }
        std::printf("%s %s, %d clusters, over %d seeds: forward / per-sample mean %.3f %.3f %.3f | "
                    "%.3f %.3f %.3f, worst %.3f %.3f %.3f | %.3f %.3f %.3f; smoother mean %.3f %.3f %.3f | "
                    "%.3f %.3f %.3f, worst %.3f %.3f %.3f | %.3f %.3f %.3f\n",
                    sh.name, name[e], clusters, seeds, mean[e][0], mean[e][1], mean[e][2], mean[e][3], mean[e][4],
                    mean[e][5], worst[e][0], worst[e][1], worst[e][2], worst[e][3], worst[e][4], worst[e][5],
                    mean_smoothed[e][0], mean_smoothed[e][1], mean_smoothed[e][2], mean_smoothed[e][3],
                    mean_smoothed[e][4], mean_smoothed[e][5], worst_smoothed[e][0], worst_smoothed[e][1],
                    worst_smoothed[e][2], worst_smoothed[e][3], worst_smoothed[e][4], worst_smoothed[e][5]);
      }
    }
  }
}

TEST(Filter, SigmaStaysHonestThroughEventsOfEachShape) {
  // Through the spin-up and the kick, smoothstep, raised cosine and minimum jerk: the
  // normalised error e / sigma of the event's own alpha (p-dot, q-dot), pooled over 12 seeds
  // and each event's samples (30 for the spin-up, 40 for the kick), must stay in the issue's
  // band (RMS 0.5-1.25), forward and smoothed (but one case, below). Pooled, because within one
  // event the smoother's errors are correlated over many samples and one flight's RMS scatters
  // widely. The smoother's openings persist backward in time as the forward pass's persist
  // forward: with the forward pass's openings alone the smoother smooths across the steps where
  // the forward filter lagged before its next alarm, and over the raised-cosine kick its q-dot's
  // e / sigma was 1.96-1.98.
  // The forward filter through a minimum-jerk kick is only held above 0.5: the kick's first
  // sample already has q-dot 12 rad/s^2 (1.6 per-sample sigmas) off the model's prediction,
  // which no test of one innovation can see, so the filter reports a sigma of 2.4-4.3
  // there on every seed: that step, with one or two where the opening had decayed, takes the
  // pooled e / sigma from 1.04-1.06 to 1.32-1.36 (docs/estimators.md section 7).
  const struct { const char* name; Shape shape; bool forward_kick_held; } shapes[] = {
      {"smoothstep", Shape::kSmoothstep, true},
      {"raised cosine", Shape::kRaisedCosine, true},
      {"minimum jerk", Shape::kQuintic, false}};
  for (const auto& sh : shapes) {
    Flight flight;
    flight.events = true;
    flight.spin_up_shape = sh.shape;
    flight.kick_shape = sh.shape;
    const double from[2] = {flight.spin_up_t, flight.kick_t};
    const double to[2] = {flight.spin_up_window_end(), flight.kick_window_end()};
    const char* event[2] = {"spin-up p-dot", "kick q-dot"};
    for (const int clusters : {1, 2}) {
      double z2[2][2] = {}, n[2][2] = {};  // [forward, smoother][event]
      for (int seed = 0; seed < 12; ++seed) {
        const Flown run = fly(flight, clusters, 1000, 6000 + static_cast<std::uint64_t>(seed));
        const std::vector<Estimate> est[2] = {
            estimates_of(forward(run.per_sample, defaults(FilterMode::kForward))),
            estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)))};
        for (int m = 0; m < 2; ++m)
          for (int e = 0; e < 2; ++e)
            for_each_error(run, est[m], from[e], to[e], [&](std::size_t k, const Vec6& err) {
              z2[m][e] += err[3 + e] * err[3 + e] / est[m][k].cov(3 + e, 3 + e);
              n[m][e] += 1.0;
            });
      }
      for (int m = 0; m < 2; ++m)
        for (int e = 0; e < 2; ++e) {
          const double spread = std::sqrt(z2[m][e] / n[m][e]);
          const char* mode = m == 0 ? "forward" : "smoother";
          EXPECT_GT(spread, 0.5) << sh.name << ", " << clusters << " clusters, " << mode << ", " << event[e];
          if (m == 1 || e == 0 || sh.forward_kick_held) {
            EXPECT_LT(spread, 1.25) << sh.name << ", " << clusters << " clusters, " << mode << ", " << event[e];
          }
          std::printf("%s, %d clusters, %s: e/sigma of the %s over 12 seeds %.3f\n", sh.name, clusters, mode,
                      event[e], spread);
        }
    }
  }
}

TEST(Filter, TheRampAfterAJumpIsFilteredAgain) {
  // A spin-up at constant p-dot: a jump of 6 400 rad/s^2 in one sample (opened by ~2^49), then
  // a ramp the model predicts exactly. The opening must not persist at the jump's size
  // (halving, it would take 49 samples, longer than the ramp): inside the ramp, from 3 ms
  // after its start to 2 ms before its end, the filter is back below per-sample ML on p
  // (about 0.45x, as in steady flight; with the jump's opening kept, 0.96-0.98x) and on p-dot.
  Flight flight;
  flight.events = true;
  flight.spin_up_shape = Shape::kLinear;
  const double from = flight.spin_up_t + 0.003, to = flight.spin_up_t + flight.spin_up_s - 0.002;
  for (const int clusters : {1, 2}) {
    const int seeds = 12;
    Vec6 mean = Vec6::Zero();
    for (int seed = 0; seed < seeds; ++seed) {
      const Flown run = fly(flight, clusters, 500, 3000 + static_cast<std::uint64_t>(seed));
      const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
      mean += rms(run, fwd, from, to).cwiseQuotient(rms(run, run.per_sample, from, to)) / seeds;
    }
    EXPECT_LE(mean[0], 0.6) << clusters << " clusters: p inside the ramp";
    EXPECT_LE(mean[3], 0.9) << clusters << " clusters: p-dot inside the ramp";
    std::printf("%d clusters, inside a constant-p-dot spin-up over %d seeds: forward / per-sample "
                "%.3f %.3f %.3f | %.3f %.3f %.3f\n", clusters, seeds, mean[0], mean[1], mean[2],
                mean[3], mean[4], mean[5]);
  }
}

TEST(Filter, AnEventOnOneAxisIsFoundByThatAxisAlone) {
  // A step in one axis's alpha whose own innovation (2 dof) is alarming while the 6-dof NIS,
  // where it is diluted, is not: the filter must open that axis, and only it. Each measurement
  // of a quiet flight is fused; at one step q-dot gets the offset that puts its axis's NIS at
  // 22 (the 2-dof alarm point is 18.4, the 6-dof one 27.9).
  const FilterOptions options = defaults(FilterMode::kForward);
  const double axis_limit = chi2_threshold(2, options.innovation_false_alarm);
  const double all_limit = chi2_threshold(6, options.innovation_false_alarm);
  const Flown run = fly(Flight{}, 1, 400, 41);
  int tested = 0;
  for (std::size_t at = 200; at < 400 && tested < 20; at += 9) {
    RateFilter filter(options);
    for (std::size_t k = 0; k < at; ++k) filter.update(run.per_sample[k]);
    // The prediction of step `at`, as the filter makes it.
    const RateFilter::Step& last = filter.last_step();
    if (last.q.maxCoeff() != last.q.minCoeff()) continue;  // an opened step: not quiet
    Estimate m = run.per_sample[at];
    if (single_step_nis(last, m).all > 6.0) continue;  // a quiet step (its NIS below its mean + 0)
    double lo = 0.0, hi = 1e4;                         // q-dot offset with the axis NIS at 22
    for (int i = 0; i < 100; ++i) {
      Estimate t = m;
      t.alpha.y() += 0.5 * (lo + hi);
      (single_step_nis(last, t).axis_y < 22.0 ? lo : hi) = 0.5 * (lo + hi);
    }
    m.alpha.y() += lo;
    const SingleStepNis nis = single_step_nis(last, m);
    ASSERT_GT(nis.axis_y, axis_limit);
    if (nis.all >= all_limit) continue;  // this one the 6-dof test finds as well
    const FilteredEstimate out = filter.update(m);
    const Vec3 q = filter.last_step().q;
    EXPECT_GT(out.inflation, 1.0) << "step " << at;
    EXPECT_GT(q.y(), q.x()) << "step " << at;
    EXPECT_EQ(q.x(), q.z()) << "step " << at;  // the other axes keep filtering
    ++tested;
  }
  EXPECT_GE(tested, 10);
}

TEST(Filter, ALagThatBuildsSlowlyIsFoundBeforeItIsAnOutlier) {
  // The slow start of an event: from one step on, q-dot's measurement leaves the quiet flight
  // by b k^2 after k steps (constant snap), which the filter follows only with a lag that
  // grows by less than an outlier per step. Its axis's fading-mean innovation must open that
  // axis while neither the axis's own single-step NIS (2 dof) nor the 6-dof NIS is alarming.
  const FilterOptions options = defaults(FilterMode::kForward);
  const double axis_limit = chi2_threshold(2, options.innovation_false_alarm);
  const double all_limit = chi2_threshold(6, options.innovation_false_alarm);
  const Flown run = fly(Flight{}, 1, 600, 43);
  const double b = 0.1;  // rad/s^2 per step^2: 1/75 of per-sample alpha's sigma
  int found_early = 0, starts = 0;
  for (std::size_t at = 200; at < 500; at += 30, ++starts) {
    RateFilter filter(options);
    for (std::size_t k = 0; k < at; ++k) filter.update(run.per_sample[k]);
    bool opened = false;
    for (std::size_t k = at; k < at + 80 && !opened; ++k) {
      Estimate m = run.per_sample[k];
      const double steps = static_cast<double>(k - at + 1);
      m.alpha.y() += b * steps * steps;
      const SingleStepNis nis = single_step_nis(filter.last_step(), m);  // before the update
      filter.update(m);
      const Vec3 q = filter.last_step().q;
      if (q.y() > q.x()) {
        opened = true;
        if (nis.axis_y < axis_limit && nis.all < all_limit) ++found_early;
        EXPECT_EQ(q.x(), q.z()) << "start " << at;  // the other axes keep filtering
        std::printf("start %zu: opened after %g steps (offset %.0f rad/s^2), single-step NIS %.1f "
                    "(axis) %.1f (6 dof)\n", at, steps, b * steps * steps, nis.axis_y, nis.all);
      }
    }
    EXPECT_TRUE(opened) << "start " << at;
  }
  // Found by its drift on (nearly) every start; a noise excursion may find one a step early.
  EXPECT_GE(found_early, starts - 1);
}

}  // namespace
}  // namespace gyroless
