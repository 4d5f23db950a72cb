// Wall time of a full 7-sensor spin-table calibration against the recording length
// (docs/calibration.md, "Benchmark"): reading the candump log through the intake into the
// segment statistics, then the Ceres fit with its rank check and covariance, as gyroless-cal
// runs it (statistics_source: rebuilt at the fitted rates when they are off the plan). Run:
//   build/bench/calibration_bench
#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/calibration/simulate.hpp"

#include <benchmark/benchmark.h>

#include <map>
#include <string>

namespace {

using namespace gyroless;
using namespace gyroless::calibration;

struct Case {
  TestPlan plan;
  std::string log;
};

/// The standard plan (3 mounts, 4 static positions and +-12, +-25 rad/s per mount) with
/// segments of `segment_ms` ms at 2000 samples/s; simulated once per length. rate_error_ppm:
/// the table turns that much off the plan (the fit then rebuilds its statistics).
const Case& recording(int segment_ms, int rate_error_ppm = 0) {
  static std::map<std::pair<int, int>, Case> cache;
  auto it = cache.find({segment_ms, rate_error_ppm});
  if (it != cache.end()) return it->second;
  StandardPlanOptions o;
  o.segment_s = segment_ms * 1e-3;
  Case c;
  c.plan = parse_plan_text(format_plan(standard_plan(o)), "plan.toml");
  const sim::ErrorModel model =
      sim::ErrorModel::with(sim::ErrorSwitches::paper().with(sim::ErrorSource::kBias));
  const TableTruth truth = draw_table_truth(c.plan, model, 1, 0);
  TableSimOptions so;
  so.rate_error = rate_error_ppm * 1e-6;
  c.log = simulate_recording(c.plan, truth, so);
  return cache.emplace(std::pair{segment_ms, rate_error_ppm}, std::move(c)).first->second;
}

// range(1): the table's rate error, ppm (5000: 0.5 % off the plan, which takes the rebuilds).
void BM_FullCalibration(benchmark::State& state) {
  const Case& c = recording(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  std::size_t samples = 0;
  int passes = 0;
  for (auto _ : state) {
    const Recording rec = read_recording_text(c.log, "table.log", c.plan);
    const CalibrationResult r = calibrate(c.plan, rec.segments, {}, statistics_source(c.plan, rec));
    samples = r.samples;
    passes = r.passes;
    benchmark::DoNotOptimize(r.chi2);
  }
  state.counters["recording_s"] = c.plan.segments.back().end_s;
  state.counters["samples"] = static_cast<double>(samples);
  state.counters["passes"] = passes;
}
BENCHMARK(BM_FullCalibration)
    ->Args({250, 0})->Args({500, 0})->Args({1000, 0})->Args({2000, 0})->Args({4000, 0})
    ->Args({250, 5000})->Args({4000, 5000})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FitOnly(benchmark::State& state) {
  const Case& c = recording(static_cast<int>(state.range(0)));
  const Recording rec = read_recording_text(c.log, "table.log", c.plan);
  for (auto _ : state) {
    const CalibrationResult r = calibrate(c.plan, rec.segments);
    benchmark::DoNotOptimize(r.chi2);
  }
  state.counters["recording_s"] = c.plan.segments.back().end_s;
}
BENCHMARK(BM_FitOnly)->Arg(250)->Arg(4000)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
