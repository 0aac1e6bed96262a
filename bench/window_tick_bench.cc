// BM_WindowTick: the wall time of one window-smoother tick (Estimator::Update:
// add the tick's state and factors, slide and marginalize, solve, covariance)
// of the full window (--window_solve=full: the problem BM_NaiveRebuildTick
// rebuilds; BM_WindowTickSolve below has the incremental default beside it)
// on a recorded simulated tick sequence (10 Hz ticks of a 100 Hz capture).
//
// Arguments: window (ticks in the window), markers, hidden (0 every marker
// seen, 1 marker 1 hidden, 2 all hidden = prediction only, during the timed
// ticks), model (0 truck, 1 unicycle: WindowSmoother<TruckModel> or
// <UnicycleModel> on the simulated truck, 3 markers; 2 cv3d:
// WindowSmoother<ConstantVelocity3dModel> on rigid_body_simulator_3d).
// The sequence, the occlusion and the estimator are built outside the timing
// loop, and the window is filled (window + 10 ticks, all markers seen) before
// timing starts; each timed iteration is one tick (manual timing), so the
// benchmark's time is the mean tick time. Counters (bench_util.h): median_us,
// p90_us, p99_us, max_us, margin_10hz, margin_100hz; and from the solver
// summary: iterations per tick, overruns, and the mean Ceres split
// (preprocess_us, linear_us, eval_us) and covariance time (cov_us).
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_WindowTick
//
// BM_WindowTickFramesLag: the same tick with the frames used (frames 0: the
// newest of each tick, as BM_WindowTick; 1: all ten, --frames=all) and the
// lagged output (lag 0 or 10 ticks, --lag_ticks), all markers seen, so that
// what every frame and a lag cost is measured against the newest-frame,
// lag-0 tick in the same run:
//
//   build/bench/mocap_bench --benchmark_filter=BM_WindowTickFramesLag
//
// BM_WindowTickSolve: the full window (solve 0) against the incremental one
// (solve 1, --window_solve=incremental, active part 10 ticks) at windows of
// 20, 100 and 200 ticks, every marker seen (hidden 0: the steady state) or
// every marker hidden 1.5 s of every 4 s (hidden 3: each reappearance
// re-solves the incremental window), truck and cv3d (4 markers); the counter
// resolves is the full re-solves in the timed ticks. Its yardstick is
// BM_NaiveRebuildTick at the same window, in the same run:
//
//   build/bench/mocap_bench --benchmark_filter='BM_(WindowTickSolve|NaiveRebuildTick)'
#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mocap/estimation/window_smoother.h"

namespace mocap {
namespace bench {
namespace {

constexpr int kTimedTicks = 300;
constexpr int kMaxWindowTicks = 200;
constexpr int kWarmupExtraTicks = 10;
constexpr int kSequenceTicks = kMaxWindowTicks + kWarmupExtraTicks + kTimedTicks + 5;

const WindowTickSummary* Summary(const Estimator& estimator) {
  const auto* window = dynamic_cast<const WindowEstimator*>(&estimator);
  return window != nullptr ? &window->last_summary() : nullptr;
}

// The timed ticks of one window configuration (the body of both benchmarks).
void TimeWindowTicks(int window_ticks, int markers, int hidden, int model, bool newest_frame_only,
                     int lag_ticks, benchmark::State& state, bool incremental = false) {
  const TickSequence& sequence = model == kModel3d ? Spatial3dSequence(markers, kSequenceTicks)
                                                   : PlanarTruckSequence(kSequenceTicks);
  CHECK_EQ(sequence.body.num_markers(), markers);
  const int warmup_ticks = window_ticks + kWarmupExtraTicks;
  const std::vector<std::vector<Frame>> frames = WithHidden(sequence.frames, warmup_ticks, hidden);
  std::unique_ptr<Estimator> estimator =
      MakeEstimator("window", model, window_ticks, sequence.body, sequence.actuator,
                    newest_frame_only, lag_ticks, incremental);
  int tick = 0;
  for (; tick < warmup_ticks; ++tick) estimator->Update(frames[tick], sequence.tick_time_s[tick]);
  const WindowTickSummary* summary = Summary(*estimator);
  CHECK(summary != nullptr);
  const int overruns_before = summary->overruns_so_far;
  const auto* window = dynamic_cast<const WindowEstimator*>(estimator.get());
  const int resolves_before = window->total_full_resolves();

  std::vector<double> tick_us;
  tick_us.reserve(kTimedTicks);
  double iterations = 0.0;
  double preprocessor_us = 0.0, linear_us = 0.0, evaluation_us = 0.0, covariance_us = 0.0;
  for (auto _ : state) {
    CHECK_LT(tick, sequence.num_ticks());
    const auto start = std::chrono::steady_clock::now();
    const Estimate estimate = estimator->Update(frames[tick], sequence.tick_time_s[tick]);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    benchmark::DoNotOptimize(estimate.position_world_m);
    state.SetIterationTime(seconds);
    tick_us.push_back(1e6 * seconds);
    iterations += summary->iterations;
    preprocessor_us += 1e3 * summary->preprocessor_ms;
    linear_us += 1e3 * summary->linear_solver_ms;
    evaluation_us += 1e3 * summary->evaluation_ms;
    covariance_us += 1e3 * summary->covariance_ms;
    ++tick;
  }
  ReportTickStatistics(tick_us, &state);
  const double ticks = static_cast<double>(std::max<size_t>(1, tick_us.size()));
  state.counters["iterations"] = iterations / ticks;
  state.counters["overruns"] = summary->overruns_so_far - overruns_before;
  state.counters["preprocess_us"] = preprocessor_us / ticks;
  state.counters["linear_us"] = linear_us / ticks;
  state.counters["eval_us"] = evaluation_us / ticks;
  state.counters["cov_us"] = covariance_us / ticks;
  state.counters["states"] = summary->window_states;
  state.counters["resolves"] = window->total_full_resolves() - resolves_before;
  state.SetLabel(std::string(ModelName(model)) + " " + HiddenName(hidden) +
                 (incremental ? " incremental" : "") +
                 (newest_frame_only ? " newest frame" : " every frame") +
                 (lag_ticks > 0 ? " lag " + std::to_string(lag_ticks) : ""));
}

void BM_WindowTick(benchmark::State& state) {
  TimeWindowTicks(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)),
                  static_cast<int>(state.range(2)), static_cast<int>(state.range(3)),
                  /*newest_frame_only=*/true, /*lag_ticks=*/0, state);
}

void BM_WindowTickFramesLag(benchmark::State& state) {
  const int window_ticks = static_cast<int>(state.range(0));
  const bool newest_frame_only = state.range(1) == 0;
  const int lag_ticks = static_cast<int>(state.range(2));
  const int model = static_cast<int>(state.range(3));
  TimeWindowTicks(window_ticks, model == kModel3d ? 4 : 3, kHiddenNone, model, newest_frame_only,
                  lag_ticks, state);
}

void BM_WindowTickSolve(benchmark::State& state) {
  const int model = static_cast<int>(state.range(3));
  TimeWindowTicks(static_cast<int>(state.range(0)), model == kModel3d ? 4 : 3,
                  static_cast<int>(state.range(2)), model, /*newest_frame_only=*/true,
                  /*lag_ticks=*/0, state, /*incremental=*/state.range(1) == 1);
}

BENCHMARK(BM_WindowTick)
    ->Apply(WindowSweep)
    ->Apply([](benchmark::internal::Benchmark* b) { AddPercentileStatistics(b); })
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

BENCHMARK(BM_WindowTickSolve)
    ->ArgNames({"window", "solve", "hidden", "model"})
    ->ArgsProduct({{20, 100, 200}, {0, 1}, {kHiddenNone, kHiddenBursts}, {kModelTruck, kModel3d}})
    ->Apply([](benchmark::internal::Benchmark* b) { AddPercentileStatistics(b); })
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

BENCHMARK(BM_WindowTickFramesLag)
    ->ArgNames({"window", "frames", "lag", "model"})
    ->ArgsProduct({{20, 100}, {0, 1}, {0, 10}, {kModelTruck, kModel3d}})
    ->Apply([](benchmark::internal::Benchmark* b) { AddPercentileStatistics(b); })
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
