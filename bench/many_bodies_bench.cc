// BM_ManyBodiesRealtime/bodies:N/solve:S: can one machine track N rigid bodies at the
// capture rate (issue 11, "Speed": 50 bodies of 4 markers at 100 Hz, window of
// 20 ticks, real time on the 2-core machine)?
//
// N independent simulated bodies (rigid_body_simulator_3d, 4 markers, seed
// 3000 + body, 100 Hz, 10 s of capture, three short occlusions per body at
// body-dependent times: one marker for 0.3 s, another for 0.5 s, two markers
// for 0.2 s), each tracked by its own `--mode=window
// --model=constant_velocity_3d` estimator (CreateEstimator: window 20 ticks,
// solved in full (solve:0, --window_solve=full) or incrementally (solve:1,
// --window_solve=incremental, the default, with its 10 active ticks),
// rate_hz 0 = one tick per capture frame, solve budget 1 s so that no solve is
// cut; `overruns` counts those that still overran). The bodies are spread
// over DefaultThreadCount() workers of the tool's pool (ParallelFor, as
// mocap_estimator --threads) (the environment variable
// MOCAP_BENCH_THREADS overrides it, for checking that the results do not
// depend on the thread count); worker w owns the bodies b with b % threads ==
// w and replays the capture frame by frame, updating each of its bodies in
// turn, as fast as it can (no pacing to the capture clock, no barrier between
// the workers). Estimators share nothing, so every body's estimates are the
// same for any thread count (mean_err_mm is identical).
//
// The simulation, the grouping into ticks and the estimator construction are
// outside the timing; the one benchmark iteration is the whole 10 s replay of
// every body, timed by hand (wall time from starting the workers to joining
// them). Counters:
//   realtime_factor  seconds of capture / seconds of wall time (>= 1: real time)
//   median_us, p99_us  per body tick (one Estimator::Update), over all bodies
//   threads          worker threads
//   overruns         total overrun ticks over all bodies
//   mean_err_mm      mean position error against the simulated truth over all
//                    body ticks with an estimate (sanity; thread-independent)
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_ManyBodiesRealtime
#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mocap/app/worker_pool.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace bench {
namespace {

constexpr int kMarkersPerBody = 4;
constexpr double kCaptureRateHz = 100.0;
constexpr double kCaptureS = 10.0;
constexpr int kWindowTicks = 20;

using Clock = std::chrono::steady_clock;

struct TrackedBody {
  std::vector<std::vector<Frame>> ticks;  // one frame per tick
  std::vector<double> tick_time_s;
  std::vector<Eigen::Vector3d> truth_position_m;  // per tick
  std::unique_ptr<Estimator> estimator;
  // Filled by the replay.
  std::vector<double> tick_us;
  std::vector<Eigen::Vector3d> position_m;
  std::vector<char> has_estimate;
};

RigidBodySimulator3dOptions BodyOptions(int body) {
  RigidBodySimulator3dOptions options;
  options.seed = 3000 + static_cast<uint64_t>(body);
  options.num_markers = kMarkersPerBody;
  options.rate_hz = kCaptureRateHz;
  options.duration_s = kCaptureS;
  const double shift_s = 0.07 * (body % 13);
  options.occlusions.push_back({{body % kMarkersPerBody}, 1.5 + shift_s, 0.3});
  options.occlusions.push_back({{(body + 1) % kMarkersPerBody}, 4.5 + shift_s, 0.5});
  options.occlusions.push_back(
      {{(body + 2) % kMarkersPerBody, (body + 3) % kMarkersPerBody}, 7.5 + shift_s, 0.2});
  return options;
}

void MakeBody(int body, WindowSolve solve, TrackedBody* tracked) {
  std::string error;
  SimulatedBody3d sim;
  CHECK(SimulateRigidBody3d(BodyOptions(body), &sim, &error)) << error;
  const std::vector<std::vector<int>> groups =
      GroupFramesIntoTicks(sim.recording, /*rate_hz=*/0.0, &tracked->tick_time_s);
  for (const std::vector<int>& group : groups) {
    CHECK_EQ(group.size(), 1u);
    tracked->ticks.push_back({sim.recording.FrameAt(group[0])});
    tracked->truth_position_m.push_back(sim.truth[group[0]].state.position_world_m);
  }
  EstimatorConfig config;
  config.mode = "window";
  config.spatial = true;
  config.rate_hz = 0.0;  // one tick per frame
  config.window_3d.window_ticks = kWindowTicks;
  config.window_3d.max_solve_ms = 1000.0;  // measure the cost, do not cut it
  config.window_3d.window_solve = solve;
  tracked->estimator = CreateEstimator(config, sim.body, &error);
  CHECK(tracked->estimator) << error;
  const size_t n = tracked->ticks.size();
  tracked->tick_us.assign(n, 0.0);
  tracked->position_m.assign(n, Eigen::Vector3d::Zero());
  tracked->has_estimate.assign(n, 0);
}

int WorkerThreads(int bodies) {
  int threads = DefaultThreadCount();
  if (const char* env = std::getenv("MOCAP_BENCH_THREADS"); env != nullptr && *env != '\0') {
    threads = std::atoi(env);
  }
  return std::clamp(threads, 1, std::max(1, bodies));
}

// Worker `worker` of `threads`: its bodies, frame by frame.
void Replay(std::vector<TrackedBody>* bodies, int worker, int threads) {
  std::vector<TrackedBody*> mine;
  for (size_t b = worker; b < bodies->size(); b += threads) mine.push_back(&(*bodies)[b]);
  if (mine.empty()) return;
  const size_t num_ticks = mine.front()->ticks.size();
  for (size_t t = 0; t < num_ticks; ++t) {
    for (TrackedBody* body : mine) {
      if (t >= body->ticks.size()) continue;
      const Clock::time_point start = Clock::now();
      const Estimate estimate = body->estimator->Update(body->ticks[t], body->tick_time_s[t]);
      body->tick_us[t] = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
      if (HasPose(estimate.status)) {
        body->position_m[t] = estimate.position_world_m;
        body->has_estimate[t] = 1;
      }
    }
  }
}

void BM_ManyBodiesRealtime(benchmark::State& state) {
  const int num_bodies = static_cast<int>(state.range(0));
  const WindowSolve solve = state.range(1) == 0 ? WindowSolve::kFull : WindowSolve::kIncremental;
  std::vector<TrackedBody> bodies(num_bodies);
  for (int b = 0; b < num_bodies; ++b) MakeBody(b, solve, &bodies[b]);
  const int threads = WorkerThreads(num_bodies);
  double wall_s = 0.0;
  for (auto _ : state) {
    const Clock::time_point start = Clock::now();
    // The tool's pool (mocap_estimator --threads): one task per worker share.
    ParallelFor(threads, threads, [&bodies, threads](int w) { Replay(&bodies, w, threads); });
    wall_s = std::chrono::duration<double>(Clock::now() - start).count();
    state.SetIterationTime(wall_s);
  }
  std::vector<double> tick_us;
  double error_sum_m = 0.0;
  int error_count = 0, overruns = 0;
  double capture_s = 0.0;
  for (const TrackedBody& body : bodies) {
    tick_us.insert(tick_us.end(), body.tick_us.begin(), body.tick_us.end());
    for (size_t t = 0; t < body.ticks.size(); ++t) {
      if (!body.has_estimate[t]) continue;
      error_sum_m += (body.position_m[t] - body.truth_position_m[t]).norm();
      ++error_count;
    }
    const auto* window = dynamic_cast<const WindowEstimator*>(body.estimator.get());
    CHECK(window != nullptr);
    overruns += window->total_overruns();
    // Every body covers the same capture span; its frames are 1 / rate apart.
    capture_s = std::max(capture_s, static_cast<double>(body.ticks.size()) / kCaptureRateHz);
  }
  state.counters["realtime_factor"] = wall_s > 0.0 ? capture_s / wall_s : 0.0;
  state.counters["median_us"] = Percentile(tick_us, 0.5);
  state.counters["p99_us"] = Percentile(tick_us, 0.99);
  state.counters["threads"] = threads;
  state.counters["overruns"] = overruns;
  state.counters["mean_err_mm"] = error_count > 0 ? 1e3 * error_sum_m / error_count : -1.0;
  state.SetLabel(std::to_string(num_bodies) + " x cv3d window " + std::to_string(kWindowTicks) +
                 " (" + ToString(solve) + "), " + std::to_string(kMarkersPerBody) +
                 " markers, 100 Hz");
}

BENCHMARK(BM_ManyBodiesRealtime)
    ->ArgNames({"bodies", "solve"})
    ->ArgsProduct({{1, 10, 50}, {0, 1}})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
