// BM_EkfTick: the wall time of one EKF tick (Estimator::Update: predict to the
// newest frame, gate and fuse the markers seen, reconstruct the missing ones,
// fill the Estimate) on a recorded simulated tick sequence (10 Hz ticks of a
// 100 Hz capture). Target (issue 6): at most 2 us per tick.
//
// Arguments: markers, hidden (0 every marker seen, 1 marker 1 hidden, 2 all
// hidden = prediction only, during the timed ticks), model (0 truck, 1
// unicycle: EkfEstimator<TruckModel|UnicycleModel> on the simulated truck, 3 markers; 3
// truck+actuator: the truck's with the actuator model in its state; 2 cv3d:
// EkfEstimator<ConstantVelocity3dModel> on rigid_body_simulator_3d, 4 or 8 markers). Inputs and the
// estimator are built outside the timing loop; 20 ticks initialise the filter
// before timing; each timed iteration is one tick (manual timing, which adds
// the ~20-30 ns of two steady_clock reads). Counters: bench_util.h.
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_EkfTick
#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "bench_util.h"

namespace mocap {
namespace bench {
namespace {

constexpr int kTimedTicks = 2000;
constexpr int kWarmupTicks = 20;
constexpr int kSequenceTicks = kWarmupTicks + kTimedTicks + 5;

void BM_EkfTick(benchmark::State& state) {
  const int markers = static_cast<int>(state.range(0));
  const int hidden = static_cast<int>(state.range(1));
  const int model = static_cast<int>(state.range(2));
  const TickSequence& sequence = model == kModel3d ? Spatial3dSequence(markers, kSequenceTicks)
                                                   : PlanarTruckSequence(kSequenceTicks);
  CHECK_EQ(sequence.body.num_markers(), markers);
  const std::vector<std::vector<Frame>> frames = WithHidden(sequence.frames, kWarmupTicks, hidden);
  std::unique_ptr<Estimator> estimator =
      MakeEstimator("ekf", model, 0, sequence.body, sequence.actuator);
  int tick = 0;
  for (; tick < kWarmupTicks; ++tick) estimator->Update(frames[tick], sequence.tick_time_s[tick]);

  std::vector<double> tick_us;
  tick_us.reserve(kTimedTicks);
  for (auto _ : state) {
    CHECK_LT(tick, sequence.num_ticks());
    const auto start = std::chrono::steady_clock::now();
    const Estimate estimate = estimator->Update(frames[tick], sequence.tick_time_s[tick]);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    benchmark::DoNotOptimize(estimate.position_world_m);
    state.SetIterationTime(seconds);
    tick_us.push_back(1e6 * seconds);
    ++tick;
  }
  ReportTickStatistics(tick_us, &state);
  state.SetLabel(std::string(ModelName(model)) + " " + HiddenName(hidden));
}

void EkfSweep(benchmark::internal::Benchmark* b) {
  b->ArgNames({"markers", "hidden", "model"});
  for (int model : {kModelTruck, kModelTruckActuator, kModelUnicycle}) {
    for (int hidden : {kHiddenNone, kHiddenOne, kHiddenAll}) b->Args({3, hidden, model});
  }
  for (int markers : {4, 8}) {
    for (int hidden : {kHiddenNone, kHiddenOne, kHiddenAll}) b->Args({markers, hidden, kModel3d});
  }
}

BENCHMARK(BM_EkfTick)
    ->Apply(EkfSweep)
    ->Apply([](benchmark::internal::Benchmark* b) { AddPercentileStatistics(b); })
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
