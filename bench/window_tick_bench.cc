// BM_WindowTick: the wall time of one WindowSmoother::Update (add the tick's
// state and factors, slide and marginalize, solve, covariance) on a recorded
// simulated drive of the paper's truck (planar, 3 markers, 10 Hz ticks, case 1),
// for window lengths 10..200. Inputs (simulation, actuator fit, frames grouped
// into ticks) are built once outside the timing loop; the window is filled
// before timing starts. Reported per tick: the mean (the benchmark's time,
// manual timing) and the median and 99th percentile as counters
// (median_us, p99_us), plus the iterations per tick and the overruns.
//
//   build-window/bench/mocap_bench --benchmark_filter=BM_WindowTick
#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

constexpr int kTimedTicks = 1000;
constexpr int kMaxWindowTicks = 200;

struct TickInputs {
  RigidBody body;
  TruckActuatorModel actuator;
  std::vector<std::vector<Frame>> frames;  // per tick
  std::vector<double> tick_time_s;
};

const TickInputs& Inputs() {
  static const TickInputs inputs = [] {
    TickInputs in;
    std::string error;
    TruckSimulation calibration;
    CHECK(SimulateCalibrationDrive(2013, 120.0, &calibration, &error)) << error;
    ActuatorFitResult fit;
    CHECK(FitTruckActuatorModel(calibration.markers, calibration.body, ActuatorFitOptions(), &fit,
                                &error))
        << error;
    in.actuator = fit.model;
    TruckSimulatorOptions options;
    options.seed = 2012;
    options.duration_s = (kMaxWindowTicks + kTimedTicks + 50) / options.tick_rate_hz;
    TruckSimulation sim;
    CHECK(SimulateTruck(options, &sim, &error)) << error;
    in.body = sim.body;
    const std::vector<std::vector<int>> groups =
        GroupFramesIntoTicks(sim.markers, options.tick_rate_hz, &in.tick_time_s);
    for (const std::vector<int>& group : groups) {
      std::vector<Frame> frames;
      for (int f : group) frames.push_back(sim.markers.FrameAt(f));
      in.frames.push_back(std::move(frames));
    }
    CHECK_GE(static_cast<int>(in.frames.size()), kMaxWindowTicks + kTimedTicks);
    return in;
  }();
  return inputs;
}

double Percentile(std::vector<double> values, double fraction) {
  std::sort(values.begin(), values.end());
  const size_t index = std::min(values.size() - 1,
                                static_cast<size_t>(fraction * static_cast<double>(values.size())));
  return values[index];
}

void BM_WindowTick(benchmark::State& state) {
  const TickInputs& in = Inputs();
  const int window_ticks = static_cast<int>(state.range(0));
  WindowSmootherOptions options;
  options.model.kind = ProcessModelKind::kTruck;
  options.model.truck.actuator = in.actuator;
  options.window_ticks = window_ticks;
  options.max_solve_ms = 1000.0;  // measure the cost, do not cut it
  std::string error;
  std::unique_ptr<WindowSmoother> window = WindowSmoother::Create(options, in.body, &error);
  CHECK(window) << error;
  int tick = 0;
  for (; tick < window_ticks + 10; ++tick) window->Update(in.frames[tick], in.tick_time_s[tick]);

  std::vector<double> tick_us;
  tick_us.reserve(kTimedTicks);
  std::vector<double> solve_us;
  solve_us.reserve(kTimedTicks);
  double iterations = 0.0;
  double preprocessor_us = 0.0, linear_us = 0.0, evaluation_us = 0.0, covariance_us = 0.0;
  for (auto _ : state) {
    CHECK_LT(tick, static_cast<int>(in.frames.size()));
    const auto start = std::chrono::steady_clock::now();
    const Estimate estimate = window->Update(in.frames[tick], in.tick_time_s[tick]);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    benchmark::DoNotOptimize(estimate.position_world_m);
    state.SetIterationTime(seconds);
    tick_us.push_back(1e6 * seconds);
    iterations += window->last_summary().iterations;
    const WindowTickSummary& summary = window->last_summary();
    solve_us.push_back(1e3 * summary.solve_ms);
    preprocessor_us += 1e3 * summary.preprocessor_ms;
    linear_us += 1e3 * summary.linear_solver_ms;
    evaluation_us += 1e3 * summary.evaluation_ms;
    covariance_us += 1e3 * summary.covariance_ms;
    ++tick;
  }
  state.counters["median_us"] = Percentile(tick_us, 0.5);
  state.counters["p99_us"] = Percentile(tick_us, 0.99);
  state.counters["solve_median_us"] = Percentile(solve_us, 0.5);
  const double ticks = static_cast<double>(tick_us.size());
  state.counters["preprocess_us"] = preprocessor_us / ticks;
  state.counters["linear_us"] = linear_us / ticks;
  state.counters["eval_us"] = evaluation_us / ticks;
  state.counters["cov_us"] = covariance_us / ticks;
  state.counters["max_us"] = Percentile(tick_us, 1.0);
  state.counters["iterations"] = iterations / static_cast<double>(tick_us.size());
  state.counters["overruns"] = window->total_overruns();
}

BENCHMARK(BM_WindowTick)
    ->Arg(10)
    ->Arg(20)
    ->Arg(50)
    ->Arg(100)
    ->Arg(200)
    ->Iterations(kTimedTicks)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace mocap

// bench/CMakeLists.txt links benchmark::benchmark (not benchmark_main) and no
// other bench file defines main() yet; move this to a bench_main.cc when one does.
BENCHMARK_MAIN();
