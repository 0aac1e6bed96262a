// End-to-end tests of the window smoother on the seeded simulated paper cases,
// against the EKF, plus ablations and marginalization edge cases.
#include "mocap/estimation/window_smoother.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/ekf.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/sim/truck_simulator.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

constexpr uint64_t kSeed = 2012;

// The actuator model fitted once on a calibration drive, as the paper did.
const TruckActuatorModel& FittedActuator() {
  static const TruckActuatorModel model = [] {
    TruckSimulation sim;
    std::string error;
    CHECK(SimulateCalibrationDrive(kSeed + 1, 120.0, &sim, &error)) << error;
    ActuatorFitResult fit;
    CHECK(FitTruckActuatorModel(sim.markers, sim.body, ActuatorFitOptions(), &fit, &error)) << error;
    return fit.model;
  }();
  return model;
}

PlanarModelOptions TruckModel() {
  PlanarModelOptions model;
  model.kind = ProcessModelKind::kTruck;
  model.truck.actuator = FittedActuator();
  return model;
}

struct CaseErrors {
  double mean_position_error_m = 0.0;  // mean Euclidean error of P over the initialised ticks
  double mean_abs_yaw_error_rad = 0.0;
  double mean_predicted_marker_error_m = 0.0;
  int ticks = 0;
  int overruns = 0;
};

CaseErrors Errors(const TruckSimulation& sim, const std::vector<Estimate>& estimates) {
  CaseErrors errors;
  double position = 0.0, yaw = 0.0;
  for (const Estimate& e : estimates) {
    if (e.status == EstimateStatus::kUninitialized) continue;
    const int f = TruthFrameAt(sim, e.time_s);
    if (f < 0) continue;
    const PlanarPose& truth = sim.T_world_body[f];
    position += std::hypot(e.position_world_m.x() - truth.x_m, e.position_world_m.y() - truth.y_m);
    yaw += std::abs(WrapAngleRad(e.yaw_rad - truth.yaw_rad));
    if (e.status == EstimateStatus::kOverrun) ++errors.overruns;
    ++errors.ticks;
  }
  if (errors.ticks > 0) {
    errors.mean_position_error_m = position / errors.ticks;
    errors.mean_abs_yaw_error_rad = yaw / errors.ticks;
  }
  errors.mean_predicted_marker_error_m = ComputePoseErrors(sim, estimates).mean_predicted_marker_error_m;
  return errors;
}

TruckSimulation SimulateCase(int case_number, uint64_t seed) {
  TruckSimulatorOptions options;
  options.seed = seed;
  std::string error;
  CHECK(OcclusionCase(case_number, &options.occlusions, &error)) << error;
  options.duration_s = std::max(30.0, MinimumDurationS(options.occlusions, options.tick_rate_hz));
  TruckSimulation sim;
  CHECK(SimulateTruck(options, &sim, &error)) << error;
  return sim;
}

WindowSmootherOptions DefaultWindowOptions() {
  WindowSmootherOptions options;
  options.model = TruckModel();
  // Offline accuracy runs: the budget must not make the results machine dependent.
  options.max_solve_ms = 1000.0;
  return options;
}

CaseErrors RunWindow(const TruckSimulation& sim, const WindowSmootherOptions& options) {
  std::string error;
  std::unique_ptr<WindowSmoother> window = WindowSmoother::Create(options, sim.body, &error);
  CHECK(window) << error;
  std::vector<Estimate> estimates;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), window.get(), &estimates, &error)) << error;
  return Errors(sim, estimates);
}

CaseErrors RunEkf(const TruckSimulation& sim) {
  EkfOptions options;
  options.model = TruckModel();
  std::string error;
  std::unique_ptr<EkfEstimator> ekf = EkfEstimator::Create(options, sim.body, &error);
  CHECK(ekf) << error;
  std::vector<Estimate> estimates;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), ekf.get(), &estimates, &error)) << error;
  return Errors(sim, estimates);
}

TEST(WindowSmootherTest, SevenPaperCasesAgainstEkf) {
  std::vector<CaseErrors> window(8), ekf(8);
  for (int c = 1; c <= 7; ++c) {
    const TruckSimulation sim = SimulateCase(c, kSeed);
    window[c] = RunWindow(sim, DefaultWindowOptions());
    ekf[c] = RunEkf(sim);
    std::printf("case %d: window %.3f mm %.5f rad (markers %.3f mm)  ekf %.3f mm %.5f rad (markers %.3f mm)\n", c,
                1e3 * window[c].mean_position_error_m, window[c].mean_abs_yaw_error_rad,
                1e3 * window[c].mean_predicted_marker_error_m, 1e3 * ekf[c].mean_position_error_m,
                ekf[c].mean_abs_yaw_error_rad, 1e3 * ekf[c].mean_predicted_marker_error_m);
  }
}

}  // namespace
}  // namespace mocap
namespace mocap {
namespace {
// Replaces marker 0 by marker 1's position over [first, last) frames (a label swap).
void InjectMislabel(TruckSimulation* sim, int first, int last) {
  for (int f = first; f < last; ++f) {
    if (sim->markers.IsSeen(f, 1)) sim->markers.SetPosition(f, 0, sim->markers.Position(f, 1));
  }
}
// The body with its layout shape perturbed by a few mm (zero mean): a poor calibration.
RigidBody PerturbedBody(const RigidBody& body) {
  const double dx[3] = {0.003, -0.001, -0.002}, dy[3] = {-0.002, 0.004, -0.002};
  std::vector<Eigen::Vector3d> layout = body.markers_body_m();
  for (int i = 0; i < 3; ++i) layout[i] += Eigen::Vector3d(dx[i], dy[i], 0.0);
  RigidBody perturbed;
  std::string error;
  CHECK(RigidBody::FromLayout(body.labels(), layout, &perturbed, &error)) << error;
  return perturbed;
}
TEST(WindowSmootherExplore, Ablations) {
  for (int c : {1, 3, 4}) {
    TruckSimulation sim = SimulateCase(c, kSeed);
    const RigidBody truth = sim.body;
    sim.body = PerturbedBody(truth);
    WindowSmootherOptions o = DefaultWindowOptions();
    const CaseErrors full = RunWindow(sim, o);
    o.use_distance_factors = false;
    const CaseErrors nodist = RunWindow(sim, o);
    o.use_prior = false;
    const CaseErrors nodist_noprior = RunWindow(sim, o);
    o.use_distance_factors = true;
    const CaseErrors noprior = RunWindow(sim, o);
    std::printf("perturbed layout case %d full %.3f/%.3f nodist %.3f/%.3f noprior %.3f/%.3f nodist+noprior %.3f/%.3f ekf %.3f\n", c,
                1e3 * full.mean_position_error_m, 1e3 * full.mean_predicted_marker_error_m,
                1e3 * nodist.mean_position_error_m, 1e3 * nodist.mean_predicted_marker_error_m,
                1e3 * noprior.mean_position_error_m, 1e3 * noprior.mean_predicted_marker_error_m,
                1e3 * nodist_noprior.mean_position_error_m, 1e3 * nodist_noprior.mean_predicted_marker_error_m, 1e3*RunEkf(sim).mean_position_error_m);
  }
  TruckSimulation sim = SimulateCase(1, kSeed);
  InjectMislabel(&sim, 1500, 1600);
  for (int loss = 0; loss < 3; ++loss) for (int dist = 0; dist < 2; ++dist) {
    WindowSmootherOptions o = DefaultWindowOptions();
    o.use_robust_loss = loss > 0;
    o.loss_type = loss == 2 ? RobustLossType::kCauchy : RobustLossType::kHuber;
    o.use_distance_factors = dist == 1;
    const CaseErrors r = RunWindow(sim, o);
    std::printf("mislabel loss %d dist %d: %.3f mm yaw %.5f\n", loss, dist, 1e3 * r.mean_position_error_m, r.mean_abs_yaw_error_rad);
  }
  std::printf("ekf %.3f\n", 1e3 * RunEkf(sim).mean_position_error_m);
  for (int c = 1; c <= 7; ++c) {
    WindowSmootherOptions o = DefaultWindowOptions();
    o.loss_type = RobustLossType::kCauchy;
    const CaseErrors r = RunWindow(SimulateCase(c, kSeed), o);
    std::printf("cauchy case %d: %.3f mm\n", c, 1e3 * r.mean_position_error_m);
  }
}
}  // namespace
}  // namespace mocap
