// Shared pieces of mocap_bench: per-tick percentile statistics and real-time
// margins, and the recorded simulated tick sequences (built once, outside every
// timing loop) that BM_EkfTick and BM_WindowTick replay.
#pragma once

#include <benchmark/benchmark.h>

#include <memory>
#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/model/rigid_body.h"

namespace mocap {
namespace bench {

// Nearest-rank percentile (fraction in [0, 1]) of the values; 0 when empty.
double Percentile(std::vector<double> values, double fraction);

// Sets the counters median_us, p90_us, p99_us and max_us of the per-tick wall
// times (us), and the real-time margins margin_10hz = 100 ms / p99 and
// margin_100hz = 10 ms / p99 (a margin below 1 means the p99 tick misses the
// period).
void ReportTickStatistics(const std::vector<double>& tick_us, benchmark::State* state);

// Registers p90, p99 and max as statistics across repetitions (Google
// Benchmark's ComputeStatistics; used with --benchmark_repetitions=N, beside
// the built-in mean, median, stddev and cv).
benchmark::internal::Benchmark* AddPercentileStatistics(benchmark::internal::Benchmark* b);

// Motion models of the sweeps (the benchmark argument "model").
enum ModelArg : int {
  kModelTruck = 0,     // planar, 3 markers, the paper's truck model with controls
  kModelUnicycle = 1,  // planar, 3 markers, no controls
  kModel3d = 2,        // spatial constant_velocity_3d, 3..8 markers
  kModelTruckActuator = 3,  // the truck, its EKF with the actuator model in the state
                            // (EkfOptions::estimate_model_params)
};
const char* ModelName(int model);

// What the timed ticks see (the benchmark argument "hidden").
enum HiddenArg : int {
  kHiddenNone = 0,  // every marker seen
  kHiddenOne = 1,   // marker 1 never seen during the timed ticks
  kHiddenAll = 2,   // no marker seen during the timed ticks (prediction only)
  // every marker hidden for kBurstHiddenTicks of every kBurstPeriodTicks
  // ticks (an occlusion of 1.5 s every 4 s at 10 Hz; the markers reappearing
  // make the incremental window re-solve)
  kHiddenBursts = 3,
};
constexpr int kBurstPeriodTicks = 40;
constexpr int kBurstHiddenTicks = 15;
const char* HiddenName(int hidden);

// A recorded tick sequence at 10 Hz ticks (100 Hz capture): the frames of each
// tick, in capture order.
struct TickSequence {
  RigidBody body;
  TruckActuatorModel actuator;             // planar: fitted once on a calibration drive
  std::vector<std::vector<Frame>> frames;  // per tick
  std::vector<double> tick_time_s;
  int num_ticks() const { return static_cast<int>(frames.size()); }
};

// Planar truck drive (seed 2012, circle, no occlusion, 3 markers) or a 3D body
// (seed 2013, num_markers 3..8) with at least min_ticks ticks. Cached per
// (model family, markers, min_ticks); built on first use.
const TickSequence& PlanarTruckSequence(int min_ticks);
const TickSequence& Spatial3dSequence(int num_markers, int min_ticks);

// A copy of `frames` with the markers of `hidden` removed from the ticks
// [first_hidden_tick, end).
std::vector<std::vector<Frame>> WithHidden(const std::vector<std::vector<Frame>>& frames,
                                           int first_hidden_tick, int hidden);

// The estimator of `mode` ("ekf" or "window") for the model, through
// CreateEstimator. The window is given a solve budget of 1 s so that the
// benchmark measures the cost instead of cutting it. newest_frame_only (the
// window; the EKF keeps its defaults): the newest frame of each tick (the default here, so that BM_WindowTick and its
// yardstick BM_NaiveRebuildTick solve the same problem) or every frame
// (--frames=all); lag_ticks: the lagged output (--lag_ticks); incremental: the
// window's --window_solve=incremental (its default active part; the
// estimators' default), else --window_solve=full (the problem the naive
// rebuild solves, and what BM_WindowTick has always measured).
std::unique_ptr<Estimator> MakeEstimator(const std::string& mode, int model, int window_ticks,
                                         const RigidBody& body, const TruckActuatorModel& actuator,
                                         bool newest_frame_only = true, int lag_ticks = 0,
                                         bool incremental = false);

// The truck's actuator models fitted once on a simulated calibration drive
// (seed 2013, 120 s).
TruckActuatorModel FittedTruckActuator();

// The sweep of BM_WindowTick and its yardstick BM_NaiveRebuildTick (arguments
// window, markers, hidden, model): planar models at 3 markers, cv3d at 4 and 8,
// windows 10..200, each occlusion.
void WindowSweep(benchmark::internal::Benchmark* b);

// The folder of the shared real captures: the environment variable
// MOCAP_SHARED_DATA_DIR when set, else the one given at configure time (empty
// when neither is).
std::string SharedDataDir();

// mocap_bench started as `mocap_bench kMeasureChildFlag RESULT LOG PROGRAM
// ARGS...` (by BM_BatchSmoothCapture, batch_smoother_bench.cc) is a small
// launcher: it runs PROGRAM ARGS with stdout and stderr to LOG, waits for it,
// writes "status wall_s cpu_s max_rss_bytes" to RESULT and exits (0 when it
// could write them). bench_main.cc dispatches to it before Google Benchmark
// sees the arguments.
inline constexpr char kMeasureChildFlag[] = "--mocap_bench_measure_child";
int MeasureChildMain(int argc, char** argv);

}  // namespace bench
}  // namespace mocap
