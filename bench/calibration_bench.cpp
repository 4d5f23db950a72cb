// Wall time of a full 7-sensor spin-table calibration against the recording length
// (docs/calibration.md, "Benchmark"): reading the candump log through the intake into the
// segment statistics, then the Ceres fit with its rank check and covariance. Run:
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
/// segments of `segment_ms` ms at 2000 samples/s; simulated once per length.
const Case& recording(int segment_ms) {
  static std::map<int, Case> cache;
  auto it = cache.find(segment_ms);
  if (it != cache.end()) return it->second;
  StandardPlanOptions o;
  o.segment_s = segment_ms * 1e-3;
  Case c;
  c.plan = parse_plan_text(format_plan(standard_plan(o)), "plan.toml");
  const sim::ErrorModel model =
      sim::ErrorModel::with(sim::ErrorSwitches::paper().with(sim::ErrorSource::kBias));
  const TableTruth truth = draw_table_truth(c.plan, model, 1, 0);
  c.log = simulate_recording(c.plan, truth, TableSimOptions{});
  return cache.emplace(segment_ms, std::move(c)).first->second;
}

void BM_FullCalibration(benchmark::State& state) {
  const Case& c = recording(static_cast<int>(state.range(0)));
  std::size_t samples = 0;
  for (auto _ : state) {
    const Recording rec = read_recording_text(c.log, "table.log", c.plan);
    const CalibrationResult r = calibrate(c.plan, rec.segments);
    samples = r.samples;
    benchmark::DoNotOptimize(r.chi2);
  }
  state.counters["recording_s"] = c.plan.segments.back().end_s;
  state.counters["samples"] = static_cast<double>(samples);
}
BENCHMARK(BM_FullCalibration)->Arg(250)->Arg(500)->Arg(1000)->Arg(2000)->Arg(4000)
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
