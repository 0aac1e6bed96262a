#include "bench_util.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <mutex>
#include <utility>

#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"

#ifndef MOCAP_SHARED_DATA_DIR
#define MOCAP_SHARED_DATA_DIR ""
#endif

namespace mocap {
namespace bench {
namespace {

constexpr double kTickRateHz = 10.0;

double P90(const std::vector<double>& v) { return Percentile(v, 0.90); }
double P99(const std::vector<double>& v) { return Percentile(v, 0.99); }
double Max(const std::vector<double>& v) { return Percentile(v, 1.0); }

void GroupIntoTicks(const Recording& recording, TickSequence* sequence) {
  const std::vector<std::vector<int>> groups =
      GroupFramesIntoTicks(recording, kTickRateHz, &sequence->tick_time_s);
  sequence->frames.clear();
  sequence->frames.reserve(groups.size());
  for (const std::vector<int>& group : groups) {
    std::vector<Frame> frames;
    frames.reserve(group.size());
    for (int f : group) frames.push_back(recording.FrameAt(f));
    sequence->frames.push_back(std::move(frames));
  }
}

}  // namespace

TruckActuatorModel FittedTruckActuator() {
  static const TruckActuatorModel actuator = [] {
    std::string error;
    TruckSimulation calibration;
    CHECK(SimulateCalibrationDrive(2013, 120.0, &calibration, &error)) << error;
    ActuatorFitResult fit;
    CHECK(FitTruckActuatorModel(calibration.markers, calibration.body, ActuatorFitOptions(), &fit,
                                &error))
        << error;
    return fit.model;
  }();
  return actuator;
}

namespace {
std::mutex cache_mutex;
}  // namespace

std::string SharedDataDir() {
  const char* env = std::getenv("MOCAP_SHARED_DATA_DIR");
  return env != nullptr && *env != '\0' ? env : MOCAP_SHARED_DATA_DIR;
}

double Percentile(std::vector<double> values, double fraction) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(fraction * static_cast<double>(values.size()));
  const size_t index = static_cast<size_t>(std::max(1.0, rank)) - 1;
  return values[std::min(index, values.size() - 1)];
}

void ReportTickStatistics(const std::vector<double>& tick_us, benchmark::State* state) {
  const double p99_us = Percentile(tick_us, 0.99);
  state->counters["median_us"] = Percentile(tick_us, 0.5);
  state->counters["p90_us"] = Percentile(tick_us, 0.9);
  state->counters["p99_us"] = p99_us;
  state->counters["max_us"] = Percentile(tick_us, 1.0);
  state->counters["margin_10hz"] = p99_us > 0.0 ? 1e5 / p99_us : 0.0;
  state->counters["margin_100hz"] = p99_us > 0.0 ? 1e4 / p99_us : 0.0;
}

benchmark::internal::Benchmark* AddPercentileStatistics(benchmark::internal::Benchmark* b) {
  return b->ComputeStatistics("p90", P90)
      ->ComputeStatistics("p99", P99)
      ->ComputeStatistics("max", Max);
}

const char* ModelName(int model) {
  switch (model) {
    case kModelTruck:
      return "truck";
    case kModelUnicycle:
      return "unicycle";
    case kModel3d:
      return "cv3d";
    case kModelTruckActuator:
      return "truck+actuator";
  }
  return "?";
}

const char* HiddenName(int hidden) {
  switch (hidden) {
    case kHiddenNone:
      return "seen";
    case kHiddenOne:
      return "one_hidden";
    case kHiddenAll:
      return "all_hidden";
    case kHiddenBursts:
      return "hidden_bursts";
  }
  return "?";
}

const TickSequence& PlanarTruckSequence(int min_ticks) {
  std::lock_guard<std::mutex> lock(cache_mutex);
  static std::map<int, std::unique_ptr<TickSequence>> cache;
  std::unique_ptr<TickSequence>& entry = cache[min_ticks];
  if (!entry) {
    entry = std::make_unique<TickSequence>();
    std::string error;
    TruckSimulatorOptions options;
    options.seed = 2012;
    options.tick_rate_hz = kTickRateHz;
    options.duration_s = (min_ticks + 5) / kTickRateHz;
    TruckSimulation sim;
    CHECK(SimulateTruck(options, &sim, &error)) << error;
    entry->body = sim.body;
    entry->actuator = FittedTruckActuator();
    GroupIntoTicks(sim.markers, entry.get());
    CHECK_GE(entry->num_ticks(), min_ticks);
  }
  return *entry;
}

const TickSequence& Spatial3dSequence(int num_markers, int min_ticks) {
  std::lock_guard<std::mutex> lock(cache_mutex);
  static std::map<std::pair<int, int>, std::unique_ptr<TickSequence>> cache;
  std::unique_ptr<TickSequence>& entry = cache[{num_markers, min_ticks}];
  if (!entry) {
    entry = std::make_unique<TickSequence>();
    std::string error;
    RigidBodySimulator3dOptions options;
    options.seed = 2013;
    options.num_markers = num_markers;
    options.duration_s = (min_ticks + 5) / kTickRateHz;
    SimulatedBody3d sim;
    CHECK(SimulateRigidBody3d(options, &sim, &error)) << error;
    entry->body = sim.body;
    GroupIntoTicks(sim.recording, entry.get());
    CHECK_GE(entry->num_ticks(), min_ticks);
  }
  return *entry;
}

std::vector<std::vector<Frame>> WithHidden(const std::vector<std::vector<Frame>>& frames,
                                           int first_hidden_tick, int hidden) {
  std::vector<std::vector<Frame>> out = frames;
  if (hidden == kHiddenNone) return out;
  for (size_t t = static_cast<size_t>(std::max(0, first_hidden_tick)); t < out.size(); ++t) {
    for (Frame& frame : out[t]) {
      if (hidden == kHiddenOne) {
        frame.marker_world_m[0].reset();
      } else if (hidden == kHiddenBursts) {
        const size_t phase = (t - static_cast<size_t>(std::max(0, first_hidden_tick))) % kBurstPeriodTicks;
        if (phase < static_cast<size_t>(kBurstHiddenTicks)) {
          for (auto& marker : frame.marker_world_m) marker.reset();
        }
      } else {
        for (auto& marker : frame.marker_world_m) marker.reset();
      }
    }
  }
  return out;
}

std::unique_ptr<Estimator> MakeEstimator(const std::string& mode, int model, int window_ticks,
                                         const RigidBody& body,
                                         const TruckActuatorModel& actuator,
                                         bool newest_frame_only, int lag_ticks,
                                         bool incremental) {
  EstimatorConfig config;
  config.mode = mode;
  config.rate_hz = kTickRateHz;
  if (mode == "window") config.newest_frame_only = newest_frame_only;
  config.lag_ticks = lag_ticks;
  if (model == kModel3d) {
    config.spatial = true;
    config.window_3d.window_ticks = window_ticks;
    config.window_3d.max_solve_ms = 1000.0;
  } else {
    config.model.kind = model == kModelTruck || model == kModelTruckActuator
                            ? ProcessModelKind::kTruck
                            : ProcessModelKind::kUnicycle;
    config.ekf.estimate_model_params = model == kModelTruckActuator;
    config.model.truck.actuator = actuator;
    config.window.window_ticks = window_ticks;
    config.window.max_solve_ms = 1000.0;
  }
  // Explicit either way (the estimators' default is incremental).
  const WindowSolve solve = incremental ? WindowSolve::kIncremental : WindowSolve::kFull;
  config.window.window_solve = solve;
  config.window_3d.window_solve = solve;
  std::string error;
  std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
  CHECK(estimator) << "mode " << mode << " model " << ModelName(model) << ": " << error;
  return estimator;
}

void WindowSweep(benchmark::internal::Benchmark* b) {
  b->ArgNames({"window", "markers", "hidden", "model"});
  for (int model : {kModelTruck, kModelUnicycle}) {
    for (int hidden : {kHiddenNone, kHiddenOne, kHiddenAll}) {
      for (int window : {10, 20, 50, 100, 200}) b->Args({window, 3, hidden, model});
    }
  }
  for (int markers : {4, 8}) {
    for (int hidden : {kHiddenNone, kHiddenOne, kHiddenAll}) {
      for (int window : {10, 20, 50, 100, 200}) b->Args({window, markers, hidden, kModel3d});
    }
  }
}

}  // namespace bench
}  // namespace mocap
