// The motion-model filter and smoother (docs/estimators.md, "Filter") on a coning rocket: the
// gains over per-sample ML that the reference filter reaches, honest covariances, no
// lag on a spin-up or a kick, causality, gaps, the sign and the roll angle. Fixed seeds; the
// flight is analytic, so truth is exact.
#include "gyroless/core/chi2.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

namespace gyroless {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRate = 2000.0;      // samples per second, at sin(omega t) = 0 of the 1 kHz drive
constexpr double kNoise = 0.49033;    // 50 mg

/// smoothstep S(u) = 3u^2 - 2u^3 on [0, 1] and its derivative in u.
double smooth(double u) { return u <= 0.0 ? 0.0 : (u >= 1.0 ? 1.0 : u * u * (3.0 - 2.0 * u)); }
double smooth_rate(double u) { return u <= 0.0 || u >= 1.0 ? 0.0 : 6.0 * u * (1.0 - u); }

/// A coning rocket: p decays from p0, two damped coning modes in q + i r (5 Hz, 3 rad/s and
/// -8 Hz, 2 rad/s), optionally a spin-up from 30 to 94 rad/s in 10 ms and a 6 rad/s pitch kick
/// over 15 ms. w and alpha are exact (alpha = dw/dt analytically).
struct Flight {
  double p0{94.0}, tau{4.0};
  bool events{false};
  bool linear_spin_up{false};  // the spin-up at constant p-dot (6 400 rad/s^2), not smoothstep
  double spin_up_t{0.2}, spin_up_s{0.010};
  double kick_t{0.35}, kick_s{0.015};

  void at(double t, Vec3& w, Vec3& alpha) const {
    double p = p0 * std::exp(-t / tau), pd = -p / tau;
    if (events) {  // 30 rad/s until the spin-up, 94 after it
      const double u = (t - spin_up_t) / spin_up_s;
      p = 30.0 + 64.0 * (linear_spin_up ? std::clamp(u, 0.0, 1.0) : smooth(u));
      pd = 64.0 * (linear_spin_up ? (u > 0.0 && u < 1.0 ? 1.0 : 0.0) : smooth_rate(u)) / spin_up_s;
    }
    const std::complex<double> i(0.0, 1.0);
    std::complex<double> z = 0.0, zd = 0.0;
    const struct { double a, f, d, phase; } modes[2] = {{3.0, 5.0, 2.0, 0.3}, {2.0, -8.0, 3.0, 1.1}};
    for (const auto& m : modes) {
      const std::complex<double> s(-m.d, 2.0 * kPi * m.f);
      const std::complex<double> zm = m.a * std::exp(s * t + i * m.phase);
      z += zm;
      zd += s * zm;
    }
    double q = z.real(), qd = zd.real();
    if (events) {
      const double u = (t - kick_t) / kick_s;
      q += 6.0 * smooth(u);
      qd += 6.0 * smooth_rate(u) / kick_s;
    }
    w = Vec3(p, q, z.imag());
    alpha = Vec3(pd, qd, zd.imag());
  }
  double roll(double t) const { return p0 * tau * (1.0 - std::exp(-t / tau)); }  // no events
};

struct Flown {
  std::vector<double> t;
  std::vector<Vec6> truth;
  std::vector<Estimate> per_sample;  // ML of each sample (fused over the clusters)
};

/// Per-sample ML of `clusters` independent clusters (same motion, their own f0 and noise),
/// information-fused, samples k = 0 .. n-1 at kRate.
Flown fly(const Flight& flight, int clusters, std::size_t n, std::uint64_t seed) {
  const ClusterGeometry g;
  EstimatorOptions o;
  o.sensor.noise_mps2 = kNoise;
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  std::mt19937_64 rng(seed);
  Fuser fuser(static_cast<std::size_t>(clusters), FusionOptions{});
  std::vector<Estimate> per(static_cast<std::size_t>(clusters));
  bool rejected[4] = {};
  Flown run;
  Vec3 hint = Vec3::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) / kRate;
    Vec3 w, alpha;
    flight.at(t, w, alpha);
    for (int c = 0; c < clusters; ++c) {
      ClusterSample s = test::exact_sample(g, t, Vec3(5.0 * c, -9.81, 30.0), w, alpha);
      test::add_white_noise(s.y, rng, kNoise);
      per[static_cast<std::size_t>(c)] = estimate_ml(g, s, o, false, k > 0 ? &hint : nullptr);
    }
    const Estimate e = clusters == 1 ? per[0]
                                     : fuser.fuse(per, std::span<bool>(rejected, static_cast<std::size_t>(clusters)), clusters);
    if (e.usable()) hint = e.w;
    Vec6 x;
    x << w, alpha;
    run.t.push_back(t);
    run.truth.push_back(x);
    run.per_sample.push_back(e);
  }
  return run;
}

FilterOptions defaults(FilterMode mode) {
  FilterOptions f;
  f.mode = mode;
  return f;
}

std::vector<FilteredEstimate> forward(const std::vector<Estimate>& in, const FilterOptions& f) {
  RateFilter filter(f);
  std::vector<FilteredEstimate> out;
  for (const Estimate& e : in) out.push_back(filter.update(e));
  return out;
}

std::vector<FilteredEstimate> smoothed(const std::vector<Estimate>& in, const FilterOptions& f) {
  RtsSmoother s(f);
  for (const Estimate& e : in) s.add(e);
  return s.smooth();
}

std::vector<Estimate> estimates_of(const std::vector<FilteredEstimate>& v) {
  std::vector<Estimate> out;
  for (const FilteredEstimate& f : v) out.push_back(f.estimate);
  return out;
}

/// RMS error per component over samples with t in [from, to).
Vec6 rms(const Flown& run, const std::vector<Estimate>& est, double from, double to) {
  Vec6 sq = Vec6::Zero();
  int n = 0;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    if (run.t[k] < from || run.t[k] >= to) continue;
    Vec6 x;
    x << est[k].w, est[k].alpha;
    sq += (x - run.truth[k]).cwiseAbs2();
    ++n;
  }
  return (sq / n).cwiseSqrt();
}

/// Normalised errors e / sigma over [from, to): their RMS per component and the share within 1.
void expect_honest(const Flown& run, const std::vector<Estimate>& est, double from, double to,
                   const char* what) {
  Vec6 z2 = Vec6::Zero();
  Vec6 within = Vec6::Zero();
  int n = 0;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    if (run.t[k] < from || run.t[k] >= to) continue;
    Vec6 x;
    x << est[k].w, est[k].alpha;
    const Vec6 z = (x - run.truth[k]).cwiseQuotient(est[k].cov.diagonal().cwiseSqrt());
    z2 += z.cwiseAbs2();
    within += (z.cwiseAbs().array() < 1.0).cast<double>().matrix();
    ++n;
  }
  for (int c = 0; c < 6; ++c) {
    const double spread = std::sqrt(z2[c] / n);
    EXPECT_GT(spread, 0.5) << what << " component " << c;
    EXPECT_LT(spread, 1.25) << what << " component " << c;
    EXPECT_GE(within[c] / n, 0.60) << what << " component " << c;
  }
}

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

TEST(Filter, ForwardAndSmootherBeatPerSampleOnAConingRocket) {
  // The flight: 1 and 2 clusters, ML, information fusion, RMS over 0.1-0.5 s. The
  // reference filter reaches 0.49x (causal) and 0.31x (smoother, no jerk state) on the rates.
  const Flight flight;
  for (const int clusters : {1, 2}) {
    const Flown run = fly(flight, clusters, 1100, 31 + static_cast<std::uint64_t>(clusters));
    const Vec6 base = rms(run, run.per_sample, 0.1, 0.5);
    const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
    const std::vector<Estimate> smo = estimates_of(smoothed(run.per_sample, defaults(FilterMode::kSmoother)));
    const Vec6 rf = rms(run, fwd, 0.1, 0.5).cwiseQuotient(base);
    const Vec6 rs = rms(run, smo, 0.1, 0.5).cwiseQuotient(base);
    for (int c = 0; c < 6; ++c) {
      EXPECT_LE(rf[c], 0.55) << clusters << " clusters, forward, component " << c;
      EXPECT_LE(rs[c], 0.35) << clusters << " clusters, smoother, component " << c;
    }
    std::printf("%d clusters: per-sample RMS w %.4f %.4f %.4f alpha %.2f %.2f %.2f\n"
                "  forward / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f\n"
                "  smoother / per-sample %.3f %.3f %.3f | %.3f %.3f %.3f\n",
                clusters, base[0], base[1], base[2], base[3], base[4], base[5], rf[0], rf[1],
                rf[2], rf[3], rf[4], rf[5], rs[0], rs[1], rs[2], rs[3], rs[4], rs[5]);
    expect_honest(run, fwd, 0.1, 0.5, clusters == 1 ? "forward, 1 cluster" : "forward, 2 clusters");
    expect_honest(run, smo, 0.1, 0.5, clusters == 1 ? "smoother, 1 cluster" : "smoother, 2 clusters");
  }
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
      {"spin-up", flight.spin_up_t, flight.spin_up_t + flight.spin_up_s + 0.005, 1.0},
      {"kick", flight.kick_t, flight.kick_t + flight.kick_s + 0.005, 1.5}};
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
    Vec6 mean[2] = {Vec6::Zero(), Vec6::Zero()}, worst[2] = {Vec6::Zero(), Vec6::Zero()};
    for (int seed = 0; seed < seeds; ++seed) {
      const Flown run = fly(flight, clusters, 1000, 2000 + static_cast<std::uint64_t>(seed));
      const std::vector<Estimate> fwd = estimates_of(forward(run.per_sample, defaults(FilterMode::kForward)));
      const double from[2] = {flight.spin_up_t, flight.kick_t};
      const double to[2] = {flight.spin_up_t + flight.spin_up_s + 0.005, flight.kick_t + flight.kick_s + 0.005};
      for (int e = 0; e < 2; ++e) {
        const Vec6 ratio = rms(run, fwd, from[e], to[e]).cwiseQuotient(rms(run, run.per_sample, from[e], to[e]));
        mean[e] += ratio / seeds;
        worst[e] = worst[e].cwiseMax(ratio);
      }
    }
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

TEST(Filter, TheRampAfterAJumpIsFilteredAgain) {
  // A spin-up at constant p-dot: a jump of 6 400 rad/s^2 in one sample (opened by ~2^49), then
  // a ramp the model predicts exactly. The opening must not persist at the jump's size
  // (halving, it would take 49 samples, longer than the ramp): inside the ramp, from 3 ms
  // after its start to 2 ms before its end, the filter is back below per-sample ML on p
  // (about 0.45x, as in steady flight; with the jump's opening kept, 0.96-0.98x) and on p-dot.
  Flight flight;
  flight.events = true;
  flight.linear_spin_up = true;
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

TEST(Filter, ForwardIsCausal) {
  // Its output for the first N samples is the same, bit for bit, whether later samples exist.
  const Flown run = fly(Flight{}, 1, 600, 5);
  const std::vector<FilteredEstimate> all = forward(run.per_sample, defaults(FilterMode::kForward));
  const std::vector<Estimate> head(run.per_sample.begin(), run.per_sample.begin() + 250);
  const std::vector<FilteredEstimate> part = forward(head, defaults(FilterMode::kForward));
  for (std::size_t k = 0; k < part.size(); ++k) {
    ASSERT_EQ(part[k].estimate.w, all[k].estimate.w) << k;
    ASSERT_EQ(part[k].estimate.alpha, all[k].estimate.alpha) << k;
    ASSERT_EQ(part[k].estimate.cov, all[k].estimate.cov) << k;
    ASSERT_EQ(part[k].roll_rad, all[k].roll_rad) << k;
  }
}

TEST(Filter, PredictsThroughGapsAndRestartsAfterALongOne) {
  Flown run = fly(Flight{}, 1, 1000, 9);
  // A 10 ms gap of invalid estimates at 0.2 s and a 100 ms gap of missing samples at 0.3 s.
  std::vector<Estimate> in;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    if (run.t[k] >= 0.3 && run.t[k] < 0.4) continue;
    Estimate e = run.per_sample[k];
    if (run.t[k] >= 0.2 && run.t[k] < 0.21) {
      e.flags |= kFlagNoRate;
      e.quality = Quality::kInvalid;
      e.w = Vec3::Constant(1e6);  // never fused
    }
    in.push_back(e);
  }
  const std::vector<FilteredEstimate> out = forward(in, defaults(FilterMode::kForward));
  int resets = 0;
  double sigma_before = 0.0, sigma_after = 0.0;
  for (std::size_t k = 0; k < in.size(); ++k) {
    const double t = in[k].t;
    if (out[k].estimate.flags & kFlagFilterReset) {
      ++resets;
      EXPECT_TRUE(k == 0 || std::abs(t - 0.4) < 1e-9) << "reset at t = " << t;
    }
    if (!in[k].usable()) {
      EXPECT_EQ(out[k].estimate.w, in[k].w) << "an invalid estimate is passed through";
      EXPECT_FALSE(out[k].estimate.usable());
    }
    if (std::abs(t - 0.1995) < 1e-9) sigma_before = out[k].estimate.w_sigma()[1];
    if (std::abs(t - 0.21) < 1e-9) {
      sigma_after = out[k].estimate.w_sigma()[1];
      EXPECT_FALSE(out[k].estimate.flags & kFlagFilterReset) << "10 ms is below reset_gap_s";
      Vec3 w, alpha;
      Flight{}.at(t, w, alpha);
      EXPECT_LT((out[k].estimate.w - w).cwiseQuotient(out[k].estimate.w_sigma()).cwiseAbs().maxCoeff(), 4.5);
    }
  }
  EXPECT_EQ(resets, 2);
  EXPECT_GT(sigma_after, sigma_before);  // the prediction across the gap
}

TEST(Filter, TheSignFollowsThePredictionAndAWrongSignIsARestart) {
  const Flown run = fly(Flight{}, 1, 400, 13);
  // Every other estimate has its sign flipped and is flagged ambiguous (what fixed-only or
  // cos ~ 0 gives): the filter keeps the sign its prediction says.
  std::vector<Estimate> in = run.per_sample;
  for (std::size_t k = 1; k < in.size(); k += 2) {
    in[k].w = -in[k].w;
    in[k].cov.topRightCorner<3, 3>() *= -1.0;
    in[k].cov.bottomLeftCorner<3, 3>() *= -1.0;
    in[k].flags |= kFlagSignAmbiguous;
  }
  // ... and the first is ambiguous and wrongly signed: the first sign-determined estimate that
  // contradicts it restarts the filter with the right sign.
  in[0].w = -in[0].w;
  in[0].flags |= kFlagSignAmbiguous;
  const std::vector<FilteredEstimate> out = forward(in, defaults(FilterMode::kForward));
  EXPECT_TRUE(out[1].estimate.w.dot(run.truth[1].head<3>()) < 0.0) << "ambiguous: follows the filter";
  EXPECT_TRUE(out[2].estimate.flags & kFlagFilterReset) << "the first determined sign restarts";
  for (std::size_t k = 2; k < out.size(); ++k) {
    ASSERT_GT(out[k].estimate.w.dot(run.truth[k].head<3>()), 0.0) << k;
    if (k > 2) {
      ASSERT_FALSE(out[k].estimate.flags & kFlagFilterReset) << k;
    }
  }
}

TEST(Filter, RollAngleStaysWithinItsSigmaOverTenSeconds) {
  // 10 s of flight with calibrated sensors: the roll angle (integral of p) must stay within 3
  // of its reported sigma at every 0.25 s, and its sigma must grow.
  const Flight flight;
  const Flown run = fly(flight, 1, 20000, 101);
  const std::vector<FilteredEstimate> out = forward(run.per_sample, defaults(FilterMode::kForward));
  double last_sigma = 0.0;
  for (std::size_t k = 500; k < out.size(); k += 500) {
    const double e = out[k].roll_rad - flight.roll(run.t[k]);
    EXPECT_LT(std::abs(e), 3.0 * out[k].roll_sigma_rad) << "t = " << run.t[k];
    EXPECT_GT(out[k].roll_sigma_rad, last_sigma);
    last_sigma = out[k].roll_sigma_rad;
  }
  std::printf("roll sigma after 10 s: %.3g rad (%.3g deg)\n", last_sigma, last_sigma * 180.0 / kPi);
}

TEST(Filter, RollSigmaGrowsAsTheIntegratedRateVariance) {
  // Over 60 independent flights the variance of the roll-angle error at t matches the reported
  // sigma^2: a chi^2 with 60 dof has a relative spread of sqrt(2/60) = 18 %; 0.55-1.6 is ~3 of it.
  const Flight flight;
  const std::size_t n = 1000;
  const std::size_t checks[] = {200, 500, 999};
  double var[3] = {}, sigma2[3] = {};
  const int trials = 60;
  for (int s = 0; s < trials; ++s) {
    const Flown run = fly(flight, 1, n, 1000 + static_cast<std::uint64_t>(s));
    const std::vector<FilteredEstimate> out = forward(run.per_sample, defaults(FilterMode::kForward));
    for (int c = 0; c < 3; ++c) {
      const std::size_t k = checks[c];
      const double e = out[k].roll_rad - flight.roll(run.t[k]);
      var[c] += e * e / trials;
      sigma2[c] += out[k].roll_sigma_rad * out[k].roll_sigma_rad / trials;
    }
  }
  for (int c = 0; c < 3; ++c) {
    EXPECT_GT(var[c] / sigma2[c], 0.55) << "sample " << checks[c];
    EXPECT_LT(var[c] / sigma2[c], 1.6) << "sample " << checks[c];
  }
  EXPECT_GT(sigma2[2], sigma2[1]);
  EXPECT_GT(sigma2[1], sigma2[0]);
}

TEST(Filter, StructuredUpdateIsTheTextbookKalmanUpdate) {
  // Every fused step of a coning flight (openings included) against the dense textbook step
  // from the previous state: x- = F x, P- = F P F^T + Q(dt, q of the step), K = P- H^T S^-1,
  // x = x- + K nu, P = (I - K H) P- (I - K H)^T + K R K^T (Joseph). The filter's structured
  // arithmetic must agree to rounding: 1e-9 of each entry's scale sqrt(P_ii P_jj).
  Flight flight;
  flight.events = true;  // a spin-up and a kick: opened steps too
  const Flown run = fly(flight, 1, 800, 13);
  RateFilter filter(defaults(FilterMode::kForward));
  int compared = 0, opened = 0;
  for (const Estimate& e : run.per_sample) {
    const RateFilter::StateVec x0 = filter.state();
    const RateFilter::StateMat p0 = filter.covariance();
    const bool was_started = filter.initialised();
    const FilteredEstimate out = filter.update(e);
    if (!was_started || !filter.last_fused() || filter.last_step().reset) continue;
    const RateFilter::Step& step = filter.last_step();
    // In long double, so that what is compared is the filter's rounding, not the reference's
    // (the 13 states span 40 orders of magnitude in P once an event opened the snap).
    using MatL = Eigen::Matrix<long double, kFilterStates, kFilterStates>;
    using VecL = Eigen::Matrix<long double, kFilterStates, 1>;
    using Mat6L = Eigen::Matrix<long double, 6, 6>;
    using Vec6L = Eigen::Matrix<long double, 6, 1>;
    const MatL f = RateFilter::transition(step.dt).cast<long double>();
    const VecL xp = f * x0.cast<long double>();
    const MatL pp = f * p0.cast<long double>() * f.transpose() +
                    RateFilter::process_noise(step.dt, step.q).cast<long double>();
    Eigen::Matrix<long double, 6, kFilterStates> h = Eigen::Matrix<long double, 6, kFilterStates>::Zero();
    h.middleCols<6>(1).setIdentity();
    Vec6L z;
    z << e.w.cast<long double>(), e.alpha.cast<long double>();
    const Mat6L r = e.cov.cast<long double>();
    const Mat6L s = h * pp * h.transpose() + r;
    const Eigen::Matrix<long double, kFilterStates, 6> k = pp * h.transpose() * s.inverse();
    const VecL x = xp + k * (z - h * xp);
    const MatL ikh = MatL::Identity() - k * h;
    const MatL p = ikh * pp * ikh.transpose() + k * r * k.transpose();
    for (int i = 0; i < kFilterStates; ++i) {
      const double si = std::sqrt(static_cast<double>(p(i, i)));
      EXPECT_NEAR(filter.state()[i], static_cast<double>(x[i]), 1e-9 * si) << "t " << e.t << " x" << i;
      // P = P- - W^T W rounds at a few ulps of P-, which after an opening is many orders
      // above P: that cancellation is the covariance form's, allowed at 1e-14 of P-.
      for (int j = 0; j < kFilterStates; ++j)
        EXPECT_NEAR(filter.covariance()(i, j), static_cast<double>(p(i, j)),
                    1e-9 * si * std::sqrt(static_cast<double>(p(j, j))) +
                        1e-14 * std::sqrt(static_cast<double>(pp(i, i) * pp(j, j))))
            << "t " << e.t << " P" << i << "," << j;
    }
    ++compared;
    opened += out.inflation > 1.0 ? 1 : 0;
  }
  EXPECT_GT(compared, 700);
  EXPECT_GT(opened, 0);  // the opened arithmetic was compared too
}

TEST(Filter, ProcessNoiseIsTheIntegratedWhiteCrackle) {
  // Q(dt) = integral over [0, dt] of F(s) G q G^T F(s)^T ds, G the crackle input on the snaps:
  // the closed form against a Simpson quadrature.
  const double dt = 0.003, q = 2.5e9;
  const RateFilter::StateMat closed = RateFilter::process_noise(dt, q);
  RateFilter::StateMat num = RateFilter::StateMat::Zero();
  Eigen::Matrix<double, kFilterStates, 3> gin = Eigen::Matrix<double, kFilterStates, 3>::Zero();
  gin.bottomRows<3>().setIdentity();
  const int steps = 200;
  for (int i = 0; i <= steps; ++i) {
    const double s = dt * i / steps;
    const double wgt = (i == 0 || i == steps) ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0);
    const Eigen::Matrix<double, kFilterStates, 3> fg = RateFilter::transition(s) * gin;
    num += wgt * q * fg * fg.transpose();
  }
  num *= dt / (3.0 * steps);
  for (int r = 0; r < kFilterStates; ++r)
    for (int c = 0; c < kFilterStates; ++c)
      EXPECT_NEAR(closed(r, c), num(r, c), 1e-7 * std::abs(num(r, c)) + 1e-300) << r << "," << c;
}

}  // namespace
}  // namespace gyroless
