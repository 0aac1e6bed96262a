// The paper's Table IV cases on the simulated truck, run for every method
// (mocap_evaluate --cases=paper).
//
// Methods:
//   ekf, window               the estimators (EstimatorConfig of the options);
//   window_full               the window with --window_solve=full;
//   window_no_distance, window_no_prior, window_no_robust   window ablations
//                             (window_no_prior a full window: no prior to
//                             summarize with);
//   ekf@L, window@L           the estimators' lagged estimates (--lag_ticks=L);
//   hold, cv, rigid, spline   the reference fills of reference_fill.h (spline is
//                             offline); their pose is the planar least-squares
//                             fit of the true layout to the filled markers.
// Every method is scored at the estimator ticks (the newest frame of each
// 10 Hz tick): pose error against the truth of that frame, hidden-marker error
// of every marker hidden in it (planar: x and y), and the per-tick solve time
// (estimators only; NaN for the reference fills, which are not timed).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/estimation/estimator_factory.h"
#include "mocap/eval/metrics.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {

struct PaperCaseOptions {
  uint64_t seed = 1;                    // seed of the simulated drive
  DrivePath path = DrivePath::kCircle;  // the paper's circle
  // The actuator models are fitted once on a calibration drive, as the paper did.
  uint64_t calibration_seed = 100;
  double calibration_duration_s = 60.0;
  // Base configuration of the estimator methods (model truck, 10 Hz ticks);
  // its actuator model is replaced by the fitted one.
  EstimatorConfig estimator;
  // The simulated truck (the truth) of the cases and of the calibration drive;
  // its seed, path, occlusions and duration are set per case (the duration at
  // least its own). The default shares the estimators' assumptions;
  // TruthUnlikeTheModel() does not.
  TruckSimulatorOptions truck;
  // The estimators' body point P = sum_i w_i M_i (the paper's a, b, c; empty: the
  // marker centroid). Every method is scored against the truth of that point.
  Eigen::VectorXd origin_weights;

  bool IsValid(std::string* error) const;
};

// The truck unlike the estimators' model (mocap_evaluate --truth=unlike):
// transport delays of 0.37 s and 0.23 s (the model's are whole 0.1 s ticks),
// marker noise 1.5 mm per axis (the estimators assume 1 mm), and the marker
// centroid 3 cm ahead of and 1 cm left of the rear axle (the model's kinematics
// hold at the axle; the estimators' default body point is the centroid).
TruckSimulatorOptions TruthUnlikeTheModel();
// "model" (the default truck) or "unlike" (TruthUnlikeTheModel()).
bool ParseTruthOption(const std::string& text, TruckSimulatorOptions* truck, std::string* error);

// The method names RunPaperCase accepts, in table order.
const std::vector<std::string>& PaperCaseMethodNames();
bool IsOfflineMethod(const std::string& method);
// An estimator method may carry a lag: "ekf@5", "window@10" (--lag_ticks).
// The name without it (and *lag_ticks, when not null: 0 without one).
std::string MethodWithoutLag(const std::string& method, int* lag_ticks);
// The same with the checks: a lag of digits >= 0, only on an estimator method.
bool ParseLaggedMethod(const std::string& method, std::string* base, int* lag_ticks,
                       std::string* error);

// One method's run of one case, with the per-tick series the plots need.
struct PaperMethodRun {
  std::string method;
  bool offline = false;
  PaperCaseMetrics metrics;
  std::vector<double> time_s;           // scored ticks
  std::vector<PlanarPose> estimate;     // per scored tick
  std::vector<PlanarPose> truth;        // per scored tick
  std::vector<double> stddev_x_m, stddev_y_m, stddev_yaw_rad;  // NaN where no covariance
  int overruns = 0;                     // ticks flagged kOverrun
  int full_resolves = 0;                // the incremental window's ticks solved whole
};

struct PaperCaseResult {
  int case_number = 0;
  TruckSimulation simulation;
  // The layout the methods are given: the true layout with its origin at the
  // body point of the options (origin_weights), and that point's true pose per
  // frame of the simulation (what the pose errors are measured against).
  RigidBody estimator_body;
  std::vector<PlanarPose> T_world_point;
  std::vector<PaperMethodRun> runs;
  // Occluded spans (at least one marker hidden) in seconds, for the plots.
  std::vector<std::pair<double, double>> occluded_spans_s;
};

// Fits the truck actuator model on the calibration drive of the options.
bool FitPaperActuatorModel(const PaperCaseOptions& options, TruckActuatorModel* model,
                           std::string* error);

// The estimator configuration of a paper-case method on `base`: "ekf",
// "ekf_actuator" (EkfOptions::estimate_model_params), "window" or a window ablation (window_no_distance, window_no_prior,
// window_no_robust), with an optional lag ("window@10"), the actuator model
// replaced by the fitted one.
EstimatorConfig PaperMethodConfig(const std::string& method, const EstimatorConfig& base,
                                  const TruckActuatorModel& actuator);
// The simulated drive of case 1..7 for the options' truck, seed and path, long
// enough to hold the case's occlusions (MinimumDurationS).
bool SimulatePaperCase(int case_number, const PaperCaseOptions& options, TruckSimulation* simulation,
                       std::string* error);

// Simulates case 1..7 and runs every method. `actuator` is the fitted model
// (FitPaperActuatorModel), passed in so that several cases share one fit.
bool RunPaperCase(int case_number, const PaperCaseOptions& options,
                  const TruckActuatorModel& actuator, const std::vector<std::string>& methods,
                  PaperCaseResult* result, std::string* error);

// The cases over many drives: seeds options.seed .. options.seed + seeds - 1,
// one actuator fit for all. metrics[c][m][s] and overruns[c][m][s] are case
// cases[c], method methods[m], drive s.
struct PaperSeedRuns {
  std::vector<int> cases;
  std::vector<std::string> methods;
  std::vector<bool> offline;  // per method
  uint64_t first_seed = 1;
  int seeds = 0;
  std::vector<std::vector<std::vector<PaperCaseMetrics>>> metrics;
  std::vector<std::vector<std::vector<int>>> overruns;
  std::vector<std::vector<std::vector<int>>> full_resolves;  // [case][method][seed]
};
struct PaperSeedCallbacks {
  // Before each run (may be empty): runs done so far, of `total`.
  std::function<void(int done, int total, int case_number, uint64_t seed)> progress;
  // After each run, with its series (may be empty; false stops with *error).
  std::function<bool(const PaperCaseResult& result, uint64_t seed, std::string* error)> on_result;
};
bool RunPaperCasesOverSeeds(const std::vector<int>& cases, const PaperCaseOptions& options, int seeds,
                            const TruckActuatorModel& actuator, const std::vector<std::string>& methods,
                            const PaperSeedCallbacks& callbacks, PaperSeedRuns* runs, std::string* error);

}  // namespace mocap
