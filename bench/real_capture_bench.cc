// BM_RealCaptureTick: the wall time of one estimator tick on a real capture,
// the rigid box of ../shared/data/Vicon.c3d (8 markers labelled boite:*, 580
// frames at 100 Hz, natural short gaps), one tick per capture frame (100 Hz).
// The spatial estimators (constant_velocity_3d) are used with the layout
// calibrated from the capture itself. The recording is read, the layout
// calibrated and the frames grouped outside the timing loop; the first
// window + 10 frames fill the window, and the next 500 frames are the timed
// ticks (the capture is short, so p99 is the 5th-largest tick).
// Skipped with an error message when the data folder (MOCAP_SHARED_DATA_DIR at
// build time, or the environment variable of that name) has no Vicon.c3d.
// Arguments: mode (0 ekf, 1 window with --window_solve=full, 2 window with
// --window_solve=incremental, the default: the counter resolves is its
// whole-window ticks among the timed ones),
// window (ticks; unused by the EKF).
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_RealCaptureTick
#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include "bench_util.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/io/recording_file.h"

namespace mocap {
namespace bench {
namespace {

constexpr int kWarmupExtraTicks = 10;

struct RealSequence {
  bool ok = false;
  std::string error;
  TickSequence sequence;
};

const RealSequence& ViconBox() {
  static const RealSequence real = [] {
    RealSequence r;
    const std::string dir = SharedDataDir();
    const std::string path = dir + "/Vicon.c3d";
    if (dir.empty() || !std::filesystem::exists(path)) {
      r.error = "no real capture: " + path + " not found (set MOCAP_SHARED_DATA_DIR)";
      return r;
    }
    Recording recording;
    std::vector<int> indices;
    if (!ReadRecording(path, &recording, &r.error) ||
        !SelectMarkersByPrefix(recording.labels(), "boite", &indices, &r.error)) {
      r.error = path + ": " + r.error;
      return r;
    }
    const Recording box = recording.SelectMarkers(indices);
    RigidBodyCalibrationOptions calibration;
    calibration.planar = false;
    if (!RigidBody::Calibrate(box, calibration, &r.sequence.body, &r.error)) {
      r.error = path + ": " + r.error;
      return r;
    }
    const std::vector<std::vector<int>> groups =
        GroupFramesIntoTicks(box, /*rate_hz=*/0.0, &r.sequence.tick_time_s);
    for (const std::vector<int>& group : groups) {
      std::vector<Frame> frames;
      for (int f : group) frames.push_back(box.FrameAt(f));
      r.sequence.frames.push_back(std::move(frames));
    }
    r.ok = true;
    return r;
  }();
  return real;
}

void BM_RealCaptureTick(benchmark::State& state) {
  const RealSequence& real = ViconBox();
  if (!real.ok) {
    state.SkipWithError(real.error.c_str());
    for (auto _ : state) {
    }
    return;
  }
  const std::string mode = state.range(0) == 0 ? "ekf" : "window";
  const bool incremental = state.range(0) == 2;
  const int window_ticks = static_cast<int>(state.range(1));
  const TickSequence& sequence = real.sequence;
  std::unique_ptr<Estimator> estimator =
      MakeEstimator(mode, kModel3d, window_ticks, sequence.body, sequence.actuator,
                    /*newest_frame_only=*/true, /*lag_ticks=*/0, incremental);
  const auto* window = dynamic_cast<const WindowEstimator*>(estimator.get());
  const int warmup_ticks = window_ticks + kWarmupExtraTicks;
  int tick = 0;
  for (; tick < warmup_ticks; ++tick) {
    estimator->Update(sequence.frames[tick], sequence.tick_time_s[tick]);
  }
  const int resolves_before = window != nullptr ? window->total_full_resolves() : 0;
  std::vector<double> tick_us;
  tick_us.reserve(sequence.frames.size());
  for (auto _ : state) {
    CHECK_LT(tick, sequence.num_ticks()) << "the capture is shorter than the timed ticks";
    const auto start = std::chrono::steady_clock::now();
    const Estimate estimate = estimator->Update(sequence.frames[tick], sequence.tick_time_s[tick]);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    benchmark::DoNotOptimize(estimate.position_world_m);
    state.SetIterationTime(seconds);
    tick_us.push_back(1e6 * seconds);
    ++tick;
  }
  ReportTickStatistics(tick_us, &state);
  state.counters["timed_ticks"] = static_cast<double>(tick_us.size());
  if (window != nullptr) state.counters["resolves"] = window->total_full_resolves() - resolves_before;
  state.SetLabel("vicon_box8 " + mode + (incremental ? " incremental" : ""));
}

BENCHMARK(BM_RealCaptureTick)
    ->ArgNames({"mode", "window"})
    ->Args({0, 20})
    ->Args({1, 20})
    ->Args({1, 50})
    ->Args({2, 20})
    ->Args({2, 50})
    ->Iterations(500)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
