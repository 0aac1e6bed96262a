// BM_PipelineMocapEstimator: whole-pipeline throughput of what `mocap_estimator
// --mode=ekf|window --model=truck --input=MARKERS.csv --output=EST.csv` does on
// a long recording, in ticks per second (items_per_second).
//
// Setup (outside the loop): a simulated 5-minute drive of the truck (100 Hz
// capture, 3 markers, controls, seed 2014, circle drive with the occlusions of
// the paper's case 5) written as a marker CSV to a temporary file, and the
// actuator models fitted once on a calibration drive (the tool's
// --actuator_hmkn path; the tool's own fit is not timed). Each iteration: read
// the marker CSV, calibrate the rigid-body layout from it, create the
// estimator, run it offline at 10 Hz (RunOffline), and write the estimate CSV
// atomically (EstimateCsvWriter). Argument: mode (0 ekf, 1 window: a window
// of 100 ticks, solved incrementally as the tool's default is).
//
//   build-bench/bench/mocap_bench --benchmark_filter=BM_PipelineMocapEstimator
#include <benchmark/benchmark.h>
#include <glog/logging.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench_util.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/io/estimate_csv.h"
#include "mocap/io/marker_csv.h"
#include "mocap/io/recording_file.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace bench {
namespace {

constexpr double kRecordingDurationS = 300.0;
constexpr double kTickRateHz = 10.0;
constexpr int kWindowTicks = 100;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("mocap_bench_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

void BM_PipelineMocapEstimator(benchmark::State& state) {
  const std::string mode = state.range(0) == 0 ? "ekf" : "window";
  const std::string input_path = TempPath("markers.csv");
  const std::string output_path = TempPath("estimate_" + mode + ".csv");
  std::string error;
  {
    TruckSimulatorOptions options;
    options.seed = 2014;
    options.duration_s = kRecordingDurationS;
    CHECK(OcclusionCase(5, &options.occlusions, &error)) << error;
    TruckSimulation sim;
    CHECK(SimulateTruck(options, &sim, &error)) << error;
    CHECK(WriteMarkerCsv(sim.markers, input_path, &error)) << error;
  }
  const TruckActuatorModel actuator = FittedTruckActuator();

  int64_t ticks = 0;
  for (auto _ : state) {
    Recording recording;
    CHECK(ReadRecording(input_path, &recording, &error)) << error;
    RigidBody body;
    CHECK(RigidBody::Calibrate(recording, RigidBodyCalibrationOptions(), &body, &error)) << error;
    std::unique_ptr<Estimator> estimator =
        MakeEstimator(mode, kModelTruck, kWindowTicks, body, actuator, /*newest_frame_only=*/true,
                      /*lag_ticks=*/0, /*incremental=*/true);  // the tool's default solve
    OfflineRunOptions run_options;
    run_options.rate_hz = kTickRateHz;
    std::vector<Estimate> estimates;
    CHECK(RunOffline(recording, run_options, estimator.get(), &estimates, &error)) << error;
    EstimateCsvWriter writer;
    CHECK(writer.Open(output_path, "truck", estimator->name(), body.labels(), &error)) << error;
    for (const Estimate& estimate : estimates) CHECK(writer.Write(estimate, &error)) << error;
    CHECK(writer.Close(&error)) << error;
    ticks += static_cast<int64_t>(estimates.size());
  }
  state.SetItemsProcessed(ticks);
  state.counters["ticks"] = static_cast<double>(ticks) / static_cast<double>(state.iterations());
  // Seconds of recording processed per second of wall time.
  state.counters["realtime_factor"] =
      benchmark::Counter(static_cast<double>(ticks) / kTickRateHz, benchmark::Counter::kIsRate);
  state.SetLabel(mode);
  std::filesystem::remove(input_path);
  std::filesystem::remove(output_path);
}

BENCHMARK(BM_PipelineMocapEstimator)
    ->ArgName("mode")
    ->Arg(0)
    ->Arg(1)
    ->Iterations(3)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace bench
}  // namespace mocap
