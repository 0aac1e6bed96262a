#include "mocap/eval/paper_cases.h"

#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <memory>

#include <glog/logging.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/model/rigid_fit.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool IsEstimatorMethod(const std::string& method) {
  const std::string base = MethodWithoutLag(method, nullptr);
  return base.rfind("ekf", 0) == 0 || base.rfind("window", 0) == 0;
}

// The estimator configuration of an estimator method (ablations switch one
// window family off; "@L" sets the lag).
Eigen::Vector3d Planar(const Eigen::Vector3d& p) { return Eigen::Vector3d(p.x(), p.y(), 0.0); }

// Every marker of the simulated body seen in frame f.
bool AllSeen(const Recording& markers, int f) {
  for (int m = 0; m < markers.num_markers(); ++m) {
    if (!markers.IsSeen(f, m)) return false;
  }
  return true;
}

void AddPoseSample(const PlanarPose& estimate, const PlanarPose& truth, double time_s,
                   bool all_markers_seen, PaperCaseAccumulator* accumulator,
                   PaperMethodRun* run) {
  accumulator->AddPose(estimate.x_m, estimate.y_m, estimate.yaw_rad, truth.x_m, truth.y_m,
                       truth.yaw_rad, all_markers_seen);
  run->time_s.push_back(time_s);
  run->estimate.push_back(estimate);
  run->truth.push_back(truth);
}

// The estimators' layout: the true one with its origin at the body point of
// the weights (empty: the centroid).
bool EstimatorBody(const RigidBody& true_body, const Eigen::VectorXd& origin_weights, RigidBody* body,
                   std::string* error) {
  const Eigen::VectorXd weights = origin_weights.size() == 0
                                      ? Eigen::VectorXd::Constant(true_body.num_markers(),
                                                                  1.0 / true_body.num_markers())
                                      : origin_weights;
  if (!true_body.WithOriginAt(weights, /*planar=*/true, body, error)) {
    *error = "origin weights: " + *error;
    return false;
  }
  return true;
}

bool RunEstimatorMethod(const std::string& method, const PaperCaseOptions& options,
                        const TruckActuatorModel& actuator, const PaperCaseResult& result,
                        PaperMethodRun* run, std::string* error) {
  const TruckSimulation& sim = result.simulation;
  const EstimatorConfig config = PaperMethodConfig(method, options.estimator, actuator);
  std::unique_ptr<Estimator> estimator = CreateEstimator(config, result.estimator_body, error);
  if (estimator == nullptr) return false;
  OfflineRunOptions run_options;
  run_options.rate_hz = config.rate_hz;
  std::vector<Estimate> estimates;
  if (!RunOffline(sim.markers, run_options, estimator.get(), &estimates, error)) return false;

  PaperCaseAccumulator accumulator;
  for (const Estimate& estimate : estimates) {
    if (!HasPose(estimate.status)) continue;
    const int f = TruthFrameAt(sim, estimate.time_s);
    if (f < 0) continue;
    PlanarPose pose{estimate.position_world_m.x(), estimate.position_world_m.y(), estimate.yaw_rad};
    AddPoseSample(pose, result.T_world_point[f], estimate.time_s, AllSeen(sim.markers, f),
                  &accumulator, run);
    const bool has_cov = estimate.covariance_valid && estimate.pose_covariance.rows() >= 3;
    run->stddev_x_m.push_back(has_cov ? std::sqrt(estimate.pose_covariance(0, 0)) : kNaN);
    run->stddev_y_m.push_back(has_cov ? std::sqrt(estimate.pose_covariance(1, 1)) : kNaN);
    run->stddev_yaw_rad.push_back(has_cov ? std::sqrt(estimate.pose_covariance(2, 2)) : kNaN);
    for (int m = 0; m < sim.markers.num_markers(); ++m) {
      if (sim.markers.IsSeen(f, m)) continue;
      accumulator.AddHiddenMarker(Planar(estimate.marker_world_m[m]),
                                  Planar(sim.marker_world_true_m[f][m]));
    }
    accumulator.AddSolveTime(estimate.solve_us);
    if (estimate.status == EstimateStatus::kOverrun) ++run->overruns;
  }
  run->metrics = accumulator.Finish();
  if (const auto* window = dynamic_cast<const WindowEstimator*>(estimator.get())) {
    run->full_resolves = window->total_full_resolves();
  }
  return true;
}

bool RunReferenceMethod(const std::string& method, const PaperCaseOptions& options,
                        const PaperCaseResult& result, PaperMethodRun* run, std::string* error) {
  const TruckSimulation& sim = result.simulation;
  const Recording& markers = sim.markers;
  HiddenMask hidden(markers.num_frames(), markers.num_markers());
  for (int f = 0; f < markers.num_frames(); ++f) {
    for (int m = 0; m < markers.num_markers(); ++m) {
      if (!markers.IsSeen(f, m)) hidden.Hide(f, m);
    }
  }
  MeanLayout layout;
  if (!ComputeMeanLayout(markers, MeanLayoutOptions(), &layout, error)) return false;
  const std::vector<Eigen::Vector3d>& layout_body_m = layout.marker_body_m;
  const ReferenceFillOptions fill_options;
  Recording filled;
  if (method == "hold") {
    filled = FillHold(markers, hidden);
  } else if (method == "cv") {
    filled = FillConstantVelocity(markers, hidden, fill_options);
  } else if (method == "rigid") {
    filled = FillRigid(markers, hidden, layout_body_m, fill_options);
  } else {
    CHECK_EQ(method, "spline");
    filled = FillSpline(markers, hidden, fill_options);
  }
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks =
      GroupFramesIntoTicks(markers, options.estimator.rate_hz, &tick_time_s);
  PaperCaseAccumulator accumulator;
  for (const std::vector<int>& tick : ticks) {
    if (tick.empty()) continue;
    const int f = tick.back();
    Frame frame = filled.FrameAt(f);
    PlanarPose pose;
    std::string fit_error;
    if (!FitPlanarPose(result.estimator_body, frame, &pose, &fit_error)) continue;  // nothing filled yet
    AddPoseSample(pose, result.T_world_point[f], markers.time_s(f), AllSeen(sim.markers, f),
                  &accumulator, run);
    run->stddev_x_m.push_back(kNaN);
    run->stddev_y_m.push_back(kNaN);
    run->stddev_yaw_rad.push_back(kNaN);
    for (int m = 0; m < markers.num_markers(); ++m) {
      if (!hidden.IsHidden(f, m) || !filled.IsSeen(f, m)) continue;
      accumulator.AddHiddenMarker(Planar(filled.Position(f, m)),
                                  Planar(sim.marker_world_true_m[f][m]));
    }
  }
  run->metrics = accumulator.Finish();
  run->metrics.p99_solve_us = kNaN;
  return true;
}

}  // namespace

bool PaperCaseOptions::IsValid(std::string* error) const {
  if (!(calibration_duration_s > 0.0)) {
    *error = "calibration_duration_s must be > 0";
    return false;
  }
  if (!(estimator.rate_hz > 0.0)) {
    *error = "the paper cases need a tick rate > 0 Hz";
    return false;
  }
  return estimator.IsValid(error);
}

TruckSimulatorOptions TruthUnlikeTheModel() {
  TruckSimulatorOptions truck;
  truck.throttle_delay_s = 0.37;
  truck.steering_delay_s = 0.23;
  truck.marker_noise_m = 0.0015;
  truck.marker_centroid_x_m = 0.03;
  truck.marker_centroid_y_m = 0.01;
  return truck;
}

bool ParseTruthOption(const std::string& text, TruckSimulatorOptions* truck, std::string* error) {
  if (text == "model") {
    *truck = TruckSimulatorOptions();
  } else if (text == "unlike") {
    *truck = TruthUnlikeTheModel();
  } else {
    *error = "'" + text + "': expected model (the truck as the estimators assume it) or unlike "
             "(delays 0.37 s / 0.23 s, noise 1.5 mm, the marker centroid 3 cm ahead of and 1 cm "
             "left of the rear axle)";
    return false;
  }
  return true;
}

EstimatorConfig PaperMethodConfig(const std::string& lagged_method, const EstimatorConfig& base,
                                  const TruckActuatorModel& actuator) {
  EstimatorConfig config = base;
  const std::string method = MethodWithoutLag(lagged_method, &config.lag_ticks);
  config.model.truck.actuator = actuator;
  config.mode = method.rfind("ekf", 0) == 0 ? "ekf" : "window";
  // The EKF with the actuator model in its state, as the window has it.
  config.ekf.estimate_model_params = method == "ekf_actuator";
  if (method == "window_no_distance") config.window.use_distance_factors = false;
  if (method == "window_no_prior") config.window.use_prior = false;
  if (method == "window_no_robust") config.window.use_robust_loss = false;
  // The ablations solve as "window" does (--window_solve), except
  // window_no_prior, which has no prior to summarize the stored states with:
  // a full window, to be read against window_full.
  if (method == "window_no_prior" || method == "window_full") {
    config.window.window_solve = WindowSolve::kFull;
  }
  return config;
}

bool SimulatePaperCase(int case_number, const PaperCaseOptions& options, TruckSimulation* simulation,
                       std::string* error) {
  TruckSimulatorOptions sim_options = options.truck;
  sim_options.seed = options.seed;
  sim_options.path = options.path;
  if (!OcclusionCase(case_number, &sim_options.occlusions, error)) return false;
  sim_options.duration_s = std::max(sim_options.duration_s,
                                    MinimumDurationS(sim_options.occlusions, sim_options.tick_rate_hz));
  return SimulateTruck(sim_options, simulation, error);
}

const std::vector<std::string>& PaperCaseMethodNames() {
  static const std::vector<std::string> names = {
      "ekf",  "ekf_actuator", "window", "window_full", "window_no_distance", "window_no_prior",
      "window_no_robust", "hold", "cv", "rigid", "spline"};
  return names;
}

bool IsOfflineMethod(const std::string& method) { return method == "spline"; }

std::string MethodWithoutLag(const std::string& method, int* lag_ticks) {
  const size_t at = method.find('@');
  if (lag_ticks != nullptr) *lag_ticks = 0;
  if (at == std::string::npos) return method;
  if (lag_ticks != nullptr) *lag_ticks = std::atoi(method.c_str() + at + 1);
  return method.substr(0, at);
}

bool ParseLaggedMethod(const std::string& method, std::string* base, int* lag_ticks,
                       std::string* error) {
  const size_t at = method.find('@');
  *base = method.substr(0, at);
  *lag_ticks = 0;
  if (at == std::string::npos) return true;
  const std::string digits = method.substr(at + 1);
  char* end = nullptr;
  const long value = std::strtol(digits.c_str(), &end, 10);
  if (digits.empty() || *end != '\0' || value < 0 || value > 100000) {
    *error = "method '" + method + "': the lag after '@' must be a number of ticks >= 0";
    return false;
  }
  if (base->rfind("ekf", 0) != 0 && base->rfind("window", 0) != 0) {
    *error = "method '" + method + "': only the estimators (ekf, window...) take a lag";
    return false;
  }
  *lag_ticks = static_cast<int>(value);
  return true;
}

bool FitPaperActuatorModel(const PaperCaseOptions& options, TruckActuatorModel* model,
                           std::string* error) {
  TruckSimulation calibration;
  if (!SimulateCalibrationDrive(options.truck, options.calibration_seed, options.calibration_duration_s,
                                &calibration, error)) {
    return false;
  }
  // Fitted at the estimators' body point, which is what they will track.
  RigidBody body;
  if (!EstimatorBody(calibration.body, options.origin_weights, &body, error)) return false;
  ActuatorFitResult fit;
  if (!FitTruckActuatorModel(calibration.markers, body, ActuatorFitOptions(), &fit, error)) {
    return false;
  }
  *model = fit.model;
  return true;
}

bool RunPaperCase(int case_number, const PaperCaseOptions& options,
                  const TruckActuatorModel& actuator, const std::vector<std::string>& methods,
                  PaperCaseResult* result, std::string* error) {
  CHECK(result != nullptr && error != nullptr);
  if (!options.IsValid(error)) return false;
  const std::vector<std::string>& known = PaperCaseMethodNames();
  for (const std::string& method : methods) {
    std::string base;
    int lag_ticks = 0;
    if (!ParseLaggedMethod(method, &base, &lag_ticks, error)) return false;
    if (std::find(known.begin(), known.end(), base) == known.end()) {
      *error = "unknown method '" + method + "'";
      return false;
    }
  }
  *result = PaperCaseResult();
  result->case_number = case_number;
  if (!SimulatePaperCase(case_number, options, &result->simulation, error)) return false;
  const TruckSimulation& sim = result->simulation;
  if (!EstimatorBody(sim.body, options.origin_weights, &result->estimator_body, error)) return false;
  // The body point in the true (rear-axle) frame: where the estimator body's origin is.
  const Eigen::Vector3d point_body_m = sim.body.marker_body_m(0) - result->estimator_body.marker_body_m(0);
  result->T_world_point.reserve(sim.T_world_body.size());
  for (const PlanarPose& axle : sim.T_world_body) {
    result->T_world_point.push_back(PoseOfBodyPoint(axle, point_body_m));
  }

  // Occluded spans: runs of frames with any marker hidden.
  const Recording& markers = sim.markers;
  double span_begin = kNaN;
  for (int f = 0; f < markers.num_frames(); ++f) {
    const bool occluded = markers.FrameAt(f).NumSeen() < markers.num_markers();
    if (occluded && std::isnan(span_begin)) span_begin = markers.time_s(f);
    const bool last = f + 1 == markers.num_frames();
    if (!std::isnan(span_begin) && (!occluded || last)) {
      result->occluded_spans_s.emplace_back(span_begin, markers.time_s(f));
      span_begin = kNaN;
    }
  }

  for (const std::string& method : methods) {
    PaperMethodRun run;
    run.method = method;
    run.offline = IsOfflineMethod(method);
    const bool ok = IsEstimatorMethod(method)
                        ? RunEstimatorMethod(method, options, actuator, *result, &run, error)
                        : RunReferenceMethod(method, options, *result, &run, error);
    if (!ok) {
      *error = "case " + std::to_string(case_number) + ", method " + method + ": " + *error;
      return false;
    }
    result->runs.push_back(std::move(run));
  }
  return true;
}

bool RunPaperCasesOverSeeds(const std::vector<int>& cases, const PaperCaseOptions& options, int seeds,
                            const TruckActuatorModel& actuator, const std::vector<std::string>& methods,
                            const PaperSeedCallbacks& callbacks, PaperSeedRuns* runs, std::string* error) {
  CHECK(runs != nullptr && error != nullptr);
  if (seeds < 1) {
    *error = "the number of seeds must be >= 1, got " + std::to_string(seeds);
    return false;
  }
  *runs = PaperSeedRuns();
  runs->cases = cases;
  runs->methods = methods;
  for (const std::string& method : methods) runs->offline.push_back(IsOfflineMethod(method));
  runs->first_seed = options.seed;
  runs->seeds = seeds;
  runs->metrics.assign(cases.size(), std::vector<std::vector<PaperCaseMetrics>>(methods.size()));
  runs->overruns.assign(cases.size(), std::vector<std::vector<int>>(methods.size()));
  runs->full_resolves.assign(cases.size(), std::vector<std::vector<int>>(methods.size()));
  PaperCaseOptions seed_options = options;
  const int total = static_cast<int>(cases.size()) * seeds;
  int done = 0;
  for (int s = 0; s < seeds; ++s) {
    seed_options.seed = options.seed + static_cast<uint64_t>(s);
    for (size_t c = 0; c < cases.size(); ++c) {
      if (callbacks.progress) callbacks.progress(done, total, cases[c], seed_options.seed);
      ++done;
      PaperCaseResult result;
      if (!RunPaperCase(cases[c], seed_options, actuator, methods, &result, error)) return false;
      if (callbacks.on_result && !callbacks.on_result(result, seed_options.seed, error)) return false;
      for (size_t m = 0; m < methods.size(); ++m) {
        runs->metrics[c][m].push_back(result.runs[m].metrics);
        runs->overruns[c][m].push_back(result.runs[m].overruns);
        runs->full_resolves[c][m].push_back(result.runs[m].full_resolves);
      }
    }
  }
  return true;
}

}  // namespace mocap
