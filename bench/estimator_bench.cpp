// ns per cluster-sample for every estimator, and fusion of 1..500 clusters.
// Budget (issue 2): the paper's 500 clusters at 2000 samples/s on one core = 1 us per
// cluster-sample for GLS. Compare figures as ratios: the machines are shared and noisy.
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

namespace {

using namespace gyroless;

// A pool of noisy rocket-like samples at omega t = k pi, so each call sees fresh data: spin
// decaying from 94 rad/s and a 9.5 Hz coning of 4 and 3 rad/s, with alpha = dw/dt (the motion
// filter's model holds, as on a real body).
std::vector<ClusterSample> make_samples(const ClusterGeometry& g, std::size_t n, double dt) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, 0.49);
  std::vector<ClusterSample> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    ClusterSample& s = out[i];
    s.t = static_cast<double>(i) * dt;
    s.phase_rad = g.phase_at(s.t);
    const Vec3 w(94.0 - s.t, 4.0 * std::sin(60 * s.t), -3.0 * std::cos(60 * s.t));
    const Vec3 alpha(-1.0, 240.0 * std::cos(60 * s.t), 180.0 * std::sin(60 * s.t));
    s.y = specific_force(sensor_kinematics(g, s.phase_rad), Vec3(30, -15, 20), w, alpha);
    for (int c = 0; c < kChannels; ++c) s.y[c] += noise(rng);
  }
  return out;
}

// range(1) = 1: FDIR on (the daemon's default, docs/estimators.md "Sensor faults"), healthy
// data: the cost of detection alone, as a ratio to the same method with range(1) = 0.
// range(2) = 1: with the static part of the covariance the filter needs (the daemon computes
// it when [filter] is on; docs/estimators.md §7), as a ratio to range(2) = 0.
void BM_Estimator(benchmark::State& state) {
  const auto method = static_cast<Method>(state.range(0));
  const bool fdir = state.range(1) != 0;
  const ClusterGeometry g;
  // Merhav needs several samples per period: 16 kHz here; the others sample at k pi.
  const double dt = method == Method::kMerhav ? 1.0 / 16000.0 : 1.0 / 2000.0;
  const auto samples = make_samples(g, 4096, dt);
  EstimatorOptions o;
  o.fdir.enabled = fdir;
  o.static_covariance = state.range(2) != 0;
  auto est = make_estimator(method, g, o);
  std::size_t i = 0;
  const Vec3 hint(94, 0, 0);
  for (auto _ : state) {
    Estimate e = est->update(samples[i], &hint);
    benchmark::DoNotOptimize(e);
    i = (i + 1) % samples.size();
  }
  state.SetLabel(std::string(to_string(method)) + (fdir ? "+fdir" : "") +
                 (o.static_covariance ? "+static" : ""));
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_Estimator)
    ->Args({static_cast<int>(Method::kFixedOnly), 0, 0})
    ->Args({static_cast<int>(Method::kMerhav), 0, 0})
    ->Args({static_cast<int>(Method::kClosedForm), 0, 0})
    ->Args({static_cast<int>(Method::kML), 0, 0})
    ->Args({static_cast<int>(Method::kML), 1, 0})
    ->Args({static_cast<int>(Method::kGLS), 0, 0})
    ->Args({static_cast<int>(Method::kGLS), 1, 0})
    ->Args({static_cast<int>(Method::kGLS), 0, 1})
    ->Args({static_cast<int>(Method::kGLS), 1, 1});

void BM_Fusion(benchmark::State& state) {
  const auto m = static_cast<std::size_t>(state.range(0));
  const auto fm = static_cast<FusionMethod>(state.range(1));
  const ClusterGeometry g;
  // m clusters seeing the same state with independent noise (the common case: no outlier).
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.49);
  EstimatorOptions o;
  o.static_covariance = state.range(2) != 0;
  std::vector<Estimate> est(m);
  for (std::size_t k = 0; k < m; ++k) {
    ClusterSample s;
    s.phase_rad = g.phase_at(0.0);
    s.y = specific_force(sensor_kinematics(g, s.phase_rad), Vec3(30, -15, 20), Vec3(94, 4, -3),
                         Vec3(-20, 150, -80));
    for (int c = 0; c < kChannels; ++c) s.y[c] += noise(rng);
    est[k] = estimate_ml(g, s, o, true, nullptr);
  }
  Fuser fuser(m, {fm, 35.9, 3});
  for (auto _ : state) {
    Estimate f = fuser.fuse(est, {}, static_cast<int>(m));
    benchmark::DoNotOptimize(f);
  }
  state.SetLabel(std::string(to_string(fm)) + (o.static_covariance ? "+static" : ""));
  // items = cluster estimates fused
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * static_cast<std::int64_t>(m)));
}
// range(2) = 1: the estimates carry their static part, which is then fused too.
BENCHMARK(BM_Fusion)->ArgsProduct({{1, 10, 100, 500},
                                   {static_cast<int>(FusionMethod::kMean),
                                    static_cast<int>(FusionMethod::kInformation)},
                                   {0, 1}});

// The forward motion-model filter (docs/estimators.md, "Filter"), per sample set: one update
// per fused estimate whatever the cluster count. Compare with BM_Estimator's GLS (one
// cluster-sample) as a ratio. The inputs are GLS estimates of the same pool.
void BM_ForwardFilter(benchmark::State& state) {
  const ClusterGeometry g;
  const auto samples = make_samples(g, 4096, 1.0 / 2000.0);
  EstimatorOptions o;
  o.static_covariance = state.range(0) != 0;
  std::vector<Estimate> in;
  auto est = make_estimator(Method::kGLS, g, o);
  for (const ClusterSample& s : samples) in.push_back(est->update(s, nullptr));
  FilterOptions f;
  f.mode = FilterMode::kForward;
  RateFilter filter(f);
  std::size_t i = 0;
  double t0 = 0.0;
  std::int64_t opened = 0;
  for (auto _ : state) {
    Estimate e = in[i];
    e.t += t0;  // time keeps advancing across laps of the pool
    FilteredEstimate out = filter.update(e);
    opened += out.inflation > 1.0 ? 1 : 0;
    benchmark::DoNotOptimize(out);
    if (++i == in.size()) {
      i = 0;
      t0 += in.back().t + 1.0 / 2000.0;
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  // The share of steps whose process noise was opened (a motion the model does not follow);
  // on this smooth motion it should be the false-alarm rate, not a cost.
  state.counters["opened"] = benchmark::Counter(static_cast<double>(opened) /
                                                static_cast<double>(std::max<std::int64_t>(1, state.iterations())));
}
// range(0) = 1: the estimates carry their static part (what the daemon gives the filter), so
// the filter fuses their white part; 0: they do not, and it fuses their whole covariance.
BENCHMARK(BM_ForwardFilter)->Arg(0)->Arg(1);

}  // namespace

BENCHMARK_MAIN();
