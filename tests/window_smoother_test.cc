// End-to-end tests of the window smoother on the seeded simulated paper cases,
// against the EKF, plus ablations and marginalization edge cases.
#include "mocap/estimation/window_smoother.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "paper_case_test_util.h"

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

TruckModelOptions FittedTruck() {
  TruckModelOptions model;
  model.actuator = FittedActuator();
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

using testing_util::SimulatePaperCase;

WindowSmootherOptions<TruckModel> TruckWindowOptions() {
  WindowSmootherOptions<TruckModel> options;
  options.model = FittedTruck();
  // Offline accuracy runs: the budget must not make the results machine dependent.
  options.max_solve_ms = 1000.0;
  return options;
}

WindowSmootherOptions<UnicycleModel> UnicycleWindowOptions() {
  WindowSmootherOptions<UnicycleModel> options;
  options.max_solve_ms = 1000.0;
  return options;
}

template <class Model>
CaseErrors RunWindow(const TruckSimulation& sim, const WindowSmootherOptions<Model>& options) {
  std::string error;
  std::unique_ptr<WindowSmoother<Model>> window =
      WindowSmoother<Model>::Create(options, sim.body, &error);
  CHECK(window) << error;
  std::vector<Estimate> estimates;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), window.get(), &estimates, &error)) << error;
  return Errors(sim, estimates);
}

CaseErrors RunEkf(const TruckSimulation& sim) {
  TruckEkf::Options options;
  options.model = FittedTruck();
  std::string error;
  std::unique_ptr<TruckEkf> ekf = TruckEkf::Create(options, sim.body, &error);
  CHECK(ekf) << error;
  std::vector<Estimate> estimates;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), ekf.get(), &estimates, &error)) << error;
  return Errors(sim, estimates);
}

// Replaces marker 0 by marker 1's position over [first, last) frames (a label swap).
void InjectMislabel(TruckSimulation* sim, int first, int last) {
  for (int f = first; f < last; ++f) {
    if (sim->markers.IsSeen(f, 1)) sim->markers.SetPosition(f, 0, sim->markers.Position(f, 1));
  }
}

struct WindowRun {
  std::unique_ptr<TruckWindowSmoother> window;
  std::vector<Estimate> estimates;
};

WindowRun RunWindowFull(const TruckSimulation& sim,
                        const WindowSmootherOptions<TruckModel>& options) {
  std::string error;
  WindowRun run;
  run.window = TruckWindowSmoother::Create(options, sim.body, &error);
  CHECK(run.window) << error;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), run.window.get(), &run.estimates, &error))
      << error;
  return run;
}

// Mean distance of the refined layout from the true one, m.
double LayoutErrorM(const TruckWindowSmoother& window, const RigidBody& truth) {
  double sum = 0.0;
  for (int i = 0; i < truth.num_markers(); ++i) {
    sum += (window.layout_body_m(i) - truth.marker_body_m(i).head<2>()).norm();
  }
  return sum / truth.num_markers();
}

TEST(WindowSmootherTest, SevenPaperCasesAgainstEkf) {
  std::vector<CaseErrors> window(8), ekf(8);
  for (int c = 1; c <= 7; ++c) {
    const TruckSimulation sim = SimulatePaperCase(c, kSeed);
    window[c] = RunWindow(sim, TruckWindowOptions());
    ekf[c] = RunEkf(sim);
    std::printf("case %d: window %.3f mm %.5f rad (predicted markers %.3f mm) | ekf %.3f mm %.5f rad "
                "(predicted markers %.3f mm)\n",
                c, 1e3 * window[c].mean_position_error_m, window[c].mean_abs_yaw_error_rad,
                1e3 * window[c].mean_predicted_marker_error_m, 1e3 * ekf[c].mean_position_error_m,
                ekf[c].mean_abs_yaw_error_rad, 1e3 * ekf[c].mean_predicted_marker_error_m);
    EXPECT_EQ(window[c].overruns, 0);
    EXPECT_LE(window[c].mean_position_error_m, ekf[c].mean_position_error_m) << "case " << c;
  }
  for (int c : {2, 3, 5, 6}) {
    EXPECT_LE(window[c].mean_position_error_m, 1.1 * window[1].mean_position_error_m) << "case " << c;
  }
  // Case 4 (all markers hidden 15 s): the online actuator calibration keeps dead
  // reckoning within centimetres where the EKF drifts by decimetres.
  EXPECT_LT(window[4].mean_position_error_m, 0.2 * ekf[4].mean_position_error_m);
}

TEST(WindowSmootherTest, AblationPriorAndActuatorInLongTotalOcclusion) {
  const TruckSimulation sim = SimulatePaperCase(4, kSeed);
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  // The prior's ablation is of the full window (the incremental one
  // summarizes its stored states by the prior).
  options.window_solve = WindowSolve::kFull;
  const CaseErrors full = RunWindow(sim, options);
  options.use_prior = false;
  const CaseErrors no_prior = RunWindow(sim, options);
  options = TruckWindowOptions();
  options.model.actuator_prior.estimate = false;
  const CaseErrors fixed_actuator = RunWindow(sim, options);
  std::printf("case 4: full %.3f mm, no prior %.3f mm, fixed actuator %.3f mm\n",
              1e3 * full.mean_position_error_m, 1e3 * no_prior.mean_position_error_m,
              1e3 * fixed_actuator.mean_position_error_m);
  EXPECT_LT(full.mean_position_error_m, 0.5 * no_prior.mean_position_error_m);
  EXPECT_LT(full.mean_position_error_m, 0.2 * fixed_actuator.mean_position_error_m);
}

TEST(WindowSmootherTest, AblationRobustLossAgainstMislabelledMarker) {
  TruckSimulation sim = SimulatePaperCase(1, kSeed);
  InjectMislabel(&sim, 1500, 1600);  // 10 ticks in which "M1" reports M2
  // The loss alone: the chi-square gate (on by default) keeps the mislabel
  // out of the problem whatever the loss (checked at the end).
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  options.use_gate = false;
  const CaseErrors huber = RunWindow(sim, options);
  options.loss_type = RobustLossType::kCauchy;
  const CaseErrors cauchy = RunWindow(sim, options);
  options.use_robust_loss = false;
  const CaseErrors plain = RunWindow(sim, options);
  const CaseErrors clean = RunWindow(SimulatePaperCase(1, kSeed), TruckWindowOptions());
  std::printf("mislabel: huber %.3f mm, cauchy %.3f mm, no robust loss %.3f mm (clean %.3f mm)\n",
              1e3 * huber.mean_position_error_m, 1e3 * cauchy.mean_position_error_m,
              1e3 * plain.mean_position_error_m, 1e3 * clean.mean_position_error_m);
  EXPECT_LT(huber.mean_position_error_m, 0.5 * plain.mean_position_error_m);
  EXPECT_LE(cauchy.mean_position_error_m, huber.mean_position_error_m);
  EXPECT_LT(cauchy.mean_position_error_m, 1.05 * clean.mean_position_error_m);
  // With the gate, even without a robust loss: within 5% of the clean run
  // (measured 0.784 against 0.771 mm, 1.7%).
  options = TruckWindowOptions();
  options.use_robust_loss = false;
  const CaseErrors gated_plain = RunWindow(sim, options);
  EXPECT_LT(gated_plain.mean_position_error_m, 1.05 * clean.mean_position_error_m);
}

TEST(WindowSmootherTest, AblationDistanceFactors) {
  // Where the distances matter: no prior, and marker 1 hidden for longer than
  // the window (case 3, 100 ticks, window 50): inside the window only the
  // distance factors (and the gauge) hold the hidden marker's layout.
  const TruckSimulation sim = SimulatePaperCase(3, kSeed);
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  options.window_ticks = 50;
  options.window_solve = WindowSolve::kFull;  // (the incremental window needs the prior)
  options.use_prior = false;
  WindowRun run = RunWindowFull(sim, options);
  const CaseErrors with = Errors(sim, run.estimates);
  const double with_layout_m = LayoutErrorM(*run.window, sim.body);
  options.use_distance_factors = false;
  run = RunWindowFull(sim, options);
  const CaseErrors without = Errors(sim, run.estimates);
  const double without_layout_m = LayoutErrorM(*run.window, sim.body);
  // And with the prior (normal use): the observations dominate the layout.
  options = TruckWindowOptions();
  run = RunWindowFull(sim, options);
  const CaseErrors full = Errors(sim, run.estimates);
  const double full_layout_m = LayoutErrorM(*run.window, sim.body);
  options.use_distance_factors = false;
  run = RunWindowFull(sim, options);
  const CaseErrors full_without = Errors(sim, run.estimates);
  const double full_without_layout_m = LayoutErrorM(*run.window, sim.body);
  std::printf("distances, no prior, window 50: with %.3f mm (predicted %.3f mm, layout %.3f mm), "
              "without %.3f mm (predicted %.3f mm, layout %.3f mm)\n",
              1e3 * with.mean_position_error_m, 1e3 * with.mean_predicted_marker_error_m,
              1e3 * with_layout_m, 1e3 * without.mean_position_error_m,
              1e3 * without.mean_predicted_marker_error_m, 1e3 * without_layout_m);
  std::printf("distances, with prior, window 100: with %.3f mm (predicted %.3f mm, layout %.3f mm), "
              "without %.3f mm (predicted %.3f mm, layout %.3f mm)\n",
              1e3 * full.mean_position_error_m, 1e3 * full.mean_predicted_marker_error_m,
              1e3 * full_layout_m, 1e3 * full_without.mean_position_error_m,
              1e3 * full_without.mean_predicted_marker_error_m, 1e3 * full_without_layout_m);
  EXPECT_LT(with.mean_position_error_m, without.mean_position_error_m);
  EXPECT_LT(with.mean_predicted_marker_error_m, 0.5 * without.mean_predicted_marker_error_m);
  EXPECT_LE(full.mean_position_error_m, 1.01 * full_without.mean_position_error_m);
}

// Edge case: no marker seen for longer than the window (case 4: 150 ticks, window
// 50). The window then holds only predicted states, tied to the past by the prior.
TEST(WindowSmootherTest, BodyUnseenForLongerThanTheWindow) {
  const TruckSimulation sim = SimulatePaperCase(4, kSeed);
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  options.window_ticks = 50;
  const std::vector<Estimate> estimates = RunWindowFull(sim, options).estimates;
  // Ticks 100..249 are hidden (tick k at t0 + k / 10 Hz).
  ASSERT_GT(estimates.size(), 300u);
  double previous_variance = 0.0;
  for (int k = 100; k < 250; ++k) {
    const Estimate& e = estimates[k];
    ASSERT_TRUE(e.covariance_valid) << "tick " << k;
    EXPECT_TRUE(e.status == EstimateStatus::kPredicted || e.status == EstimateStatus::kLost)
        << "tick " << k << " " << ToString(e.status);
    for (const MarkerSource source : e.marker_source) EXPECT_EQ(source, MarkerSource::kPredicted);
    const double variance = e.pose_covariance(0, 0) + e.pose_covariance(1, 1);
    EXPECT_GT(variance, previous_variance) << "the uncertainty must grow while unseen, tick " << k;
    previous_variance = variance;
  }
  EXPECT_EQ(estimates[249].status, EstimateStatus::kLost);  // > 5 s unseen
  const CaseErrors errors = Errors(sim, estimates);
  EXPECT_LT(errors.mean_position_error_m, 0.03);
  // Markers back: tracking again within a tick, and the error back to millimetres.
  EXPECT_EQ(estimates[251].status, EstimateStatus::kTracking);
  for (int k = 255; k < 300; ++k) {
    const PlanarPose& truth = sim.T_world_body[TruthFrameAt(sim, estimates[k].time_s)];
    EXPECT_LT(std::hypot(estimates[k].position_world_m.x() - truth.x_m,
                         estimates[k].position_world_m.y() - truth.y_m), 0.003) << "tick " << k;
  }
}

// Edge case: a stationary body (neutral commands) through a total occlusion; the
// prior is re-marginalized at the same pose hundreds of times.
TEST(WindowSmootherTest, StationaryBody) {
  TruckSimulatorOptions sim_options;
  sim_options.seed = kSeed;
  sim_options.circle_throttle = sim_options.throttle_neutral;
  sim_options.circle_steering = sim_options.steering_neutral;
  sim_options.slip_lateral_stddev_mps = 0.0;
  sim_options.slip_yaw_scale_stddev = 0.0;
  std::string error;
  ASSERT_TRUE(OcclusionCase(4, &sim_options.occlusions, &error)) << error;
  sim_options.duration_s = MinimumDurationS(sim_options.occlusions, 10.0);
  TruckSimulation sim;
  ASSERT_TRUE(SimulateTruck(sim_options, &sim, &error)) << error;
  const PlanarPose start = sim.T_world_body.front();
  const PlanarPose end = sim.T_world_body.back();
  ASSERT_LT(std::hypot(end.x_m - start.x_m, end.y_m - start.y_m), 0.01) << "the truth must stand still";
  const std::vector<Estimate> estimates = RunWindowFull(sim, TruckWindowOptions()).estimates;
  const CaseErrors errors = Errors(sim, estimates);
  std::printf("stationary: mean error %.3f mm\n", 1e3 * errors.mean_position_error_m);
  EXPECT_LT(errors.mean_position_error_m, 0.005);
  for (const Estimate& e : estimates) {
    ASSERT_TRUE(e.covariance_valid);
    ASSERT_TRUE(e.pose_covariance.allFinite());
    EXPECT_GT(e.pose_covariance.determinant(), 0.0);
  }
}

// Edge case: states that have only the prior. With a 2-state window and every
// marker hidden, the older state of each tick is held by the prior and the
// process factor alone; the O(N) covariance must equal ceres::Covariance there
// and grow like dead reckoning.
TEST(WindowSmootherTest, StateWithOnlyThePriorAndCovarianceMatchesCeres) {
  const TruckSimulation sim = SimulatePaperCase(4, kSeed);
  for (WindowSolve solve : {WindowSolve::kFull, WindowSolve::kIncremental}) {
    for (int window_ticks : {2, 30}) {
      SCOPED_TRACE(ToString(solve));
      WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
      options.window_solve = solve;
      options.window_ticks = window_ticks;
      std::string error;
      std::unique_ptr<TruckWindowSmoother> window =
          TruckWindowSmoother::Create(options, sim.body, &error);
      ASSERT_TRUE(window) << error;
      std::vector<double> tick_time_s;
      const std::vector<std::vector<int>> ticks =
          GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
      double previous_variance = 0.0;
      for (int k = 0; k < 140; ++k) {
        std::vector<Frame> frames;
        for (int f : ticks[k]) frames.push_back(sim.markers.FrameAt(f));
        const Estimate e = window->Update(frames, tick_time_s[k]);
        ASSERT_TRUE(e.covariance_valid) << "tick " << k;
        if (k % 10 == 5 || k > 100) {
          TruckWindowSmoother::TangentMatrix by_ceres;
          ASSERT_TRUE(window->StateCovarianceByCeres(0, &by_ceres)) << "tick " << k;
          const Eigen::Matrix3d ceres_pose = by_ceres.block(0, 0, 3, 3);
          EXPECT_LT((ceres_pose - e.pose_covariance).norm(), 1e-6 * ceres_pose.norm())
              << "window " << window_ticks << " tick " << k << "\n"
              << by_ceres << "\n" << e.pose_covariance;
        }
        if (k >= 100) {  // all hidden from tick 100
          const double variance = e.pose_covariance(0, 0) + e.pose_covariance(1, 1);
          EXPECT_GT(variance, previous_variance) << "tick " << k;
          previous_variance = variance;
        }
      }
      // (Incremental: every marker hidden since tick 100, the newest pose is
      // uncertain, and the whole window is in the problem.)
      EXPECT_EQ(window->num_states(), window_ticks);
    }
  }
}

TEST(WindowSmootherTest, OverrunReturnsThePredictionAndIsCounted) {
  const TruckSimulation sim = SimulatePaperCase(1, kSeed);
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  options.max_solve_ms = 1e-6;  // nothing fits
  std::string error;
  std::unique_ptr<TruckWindowSmoother> window = TruckWindowSmoother::Create(options, sim.body, &error);
  ASSERT_TRUE(window) << error;
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
  int overruns = 0;
  for (int k = 0; k < 30; ++k) {
    std::vector<Frame> frames;
    for (int f : ticks[k]) frames.push_back(sim.markers.FrameAt(f));
    Eigen::VectorXd before;
    if (k > 0) before = window->newest_state();
    const Estimate e = window->Update(frames, tick_time_s[k]);
    if (k == 0) continue;
    ASSERT_EQ(e.status, EstimateStatus::kOverrun) << "tick " << k;
    ++overruns;
    EXPECT_TRUE(window->last_summary().overrun);
    EXPECT_EQ(window->last_summary().overruns_so_far, window->total_overruns());
    // The prediction: the previous state moved by the process model over one tick.
    const double step_m = std::hypot(e.position_world_m.x() - before[0], e.position_world_m.y() - before[1]);
    EXPECT_LT(step_m, 0.1);
    EXPECT_TRUE(e.position_world_m.allFinite());
    ASSERT_EQ(e.marker_world_m.size(), 3u);
  }
  EXPECT_GE(window->total_overruns(), overruns);
}

TEST(WindowSmootherTest, EveryMarkerIsReportedWithItsSource) {
  const TruckSimulation sim = SimulatePaperCase(2, kSeed);  // M1 hidden ticks 100..149
  const std::vector<Estimate> estimates = RunWindowFull(sim, TruckWindowOptions()).estimates;
  ASSERT_GT(estimates.size(), 160u);
  EXPECT_EQ(estimates[50].marker_source, (std::vector<MarkerSource>(3, MarkerSource::kMeasured)));
  const Estimate& hidden = estimates[120];
  EXPECT_EQ(hidden.marker_source[0], MarkerSource::kPredicted);
  EXPECT_EQ(hidden.marker_source[1], MarkerSource::kMeasured);
  const int f = TruthFrameAt(sim, hidden.time_s);
  EXPECT_LT((hidden.marker_world_m[0].head<2>() - sim.marker_world_true_m[f][0].head<2>()).norm(), 0.005);
  EXPECT_GT(hidden.solve_us, 0.0);
}

TEST(WindowSmootherTest, UnicycleModelTracks) {
  const TruckSimulation sim = SimulatePaperCase(5, kSeed);
  WindowSmootherOptions<UnicycleModel> options = UnicycleWindowOptions();
  const CaseErrors errors = RunWindow(sim, options);
  const UnicycleEkf::Options ekf_options;
  std::string error;
  std::unique_ptr<UnicycleEkf> ekf = UnicycleEkf::Create(ekf_options, sim.body, &error);
  ASSERT_TRUE(ekf) << error;
  std::vector<Estimate> ekf_estimates;
  ASSERT_TRUE(RunOffline(sim.markers, OfflineRunOptions(), ekf.get(), &ekf_estimates, &error));
  const CaseErrors ekf_errors = Errors(sim, ekf_estimates);
  std::printf("unicycle case 5: window %.3f mm, ekf %.3f mm\n", 1e3 * errors.mean_position_error_m,
              1e3 * ekf_errors.mean_position_error_m);
  EXPECT_LT(errors.mean_position_error_m, 0.002);
  // The unicycle is not the paper's model: on par with the EKF (measured 0.769 vs 0.768 mm).
  EXPECT_LE(errors.mean_position_error_m, 1.02 * ekf_errors.mean_position_error_m);
}

// The solve stops after an iteration whose step is below converged_step_norm
// or whose cost decrease matched its linearisation's prediction
// (converged_relative_decrease; most ticks: one linear solve), an approximation of solving to Ceres' own
// tolerances (converged_step_norm = 0, up to 20 iterations). On a long total
// occlusion (4) and on two markers hidden three times (6, where one marker
// alone leaves the yaw weakly determined) the per-tick poses must agree to a
// small fraction of the marker noise (1 mm; measured at most 0.3 um / 45 um and
// 0.07 / 0.46 mrad) and the errors against the truth must be the same.
TEST(WindowSmootherTest, EarlyStopMatchesAFullyConvergedSolve) {
  for (int case_number : {4, 6}) {
    const TruckSimulation sim = SimulatePaperCase(case_number, kSeed);
    WindowSmootherOptions<TruckModel> converged = TruckWindowOptions();
    converged.converged_step_norm = 0.0;
    converged.converged_relative_decrease = 0.0;
    converged.max_iterations = 20;
    const WindowRun early = RunWindowFull(sim, TruckWindowOptions());
    const WindowRun full = RunWindowFull(sim, converged);
    ASSERT_EQ(early.estimates.size(), full.estimates.size());
    double max_position_m = 0.0, max_yaw_rad = 0.0, max_covariance = 0.0;
    for (size_t t = 0; t < early.estimates.size(); ++t) {
      const Estimate& a = early.estimates[t];
      const Estimate& b = full.estimates[t];
      ASSERT_EQ(a.status, b.status) << "tick " << t;
      if (a.status == EstimateStatus::kUninitialized) continue;
      max_position_m = std::max(max_position_m, (a.position_world_m - b.position_world_m).norm());
      max_yaw_rad = std::max(max_yaw_rad, std::abs(WrapAngleRad(a.yaw_rad - b.yaw_rad)));
      max_covariance = std::max(max_covariance, (a.pose_covariance - b.pose_covariance).norm() /
                                                    b.pose_covariance.norm());
    }
    const CaseErrors early_errors = Errors(sim, early.estimates);
    const CaseErrors full_errors = Errors(sim, full.estimates);
    std::printf("case %d early stop vs converged: max position %.2e m, yaw %.2e rad, relative "
                "covariance %.2e; mean error %.4f vs %.4f mm\n",
                case_number, max_position_m, max_yaw_rad, max_covariance,
                1e3 * early_errors.mean_position_error_m, 1e3 * full_errors.mean_position_error_m);
    EXPECT_LT(max_position_m, 1e-4) << "case " << case_number;  // 10 % of the marker noise
    EXPECT_LT(max_yaw_rad, 1e-3) << "case " << case_number;
    EXPECT_LT(max_covariance, 1e-2) << "case " << case_number;
    EXPECT_NEAR(early_errors.mean_position_error_m, full_errors.mean_position_error_m,
                0.01 * full_errors.mean_position_error_m)
        << "case " << case_number;
    EXPECT_NEAR(early_errors.mean_abs_yaw_error_rad, full_errors.mean_abs_yaw_error_rad,
                0.01 * full_errors.mean_abs_yaw_error_rad)
        << "case " << case_number;
  }
}

// The O(N) covariance (from the Jacobians of the solve) equals ceres::Covariance
// for the unicycle's 5-entry states too, with markers seen and hidden (case 5).
TEST(WindowSmootherTest, UnicycleCovarianceMatchesCeres) {
  const TruckSimulation sim = SimulatePaperCase(5, kSeed);
  WindowSmootherOptions<UnicycleModel> options = UnicycleWindowOptions();
  options.window_ticks = 20;
  std::string error;
  std::unique_ptr<UnicycleWindowSmoother> window =
      UnicycleWindowSmoother::Create(options, sim.body, &error);
  ASSERT_TRUE(window) << error;
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
  int compared = 0;
  for (int k = 0; k < static_cast<int>(ticks.size()) && k < 200; ++k) {
    std::vector<Frame> frames;
    for (int f : ticks[k]) frames.push_back(sim.markers.FrameAt(f));
    const Estimate e = window->Update(frames, tick_time_s[k]);
    if (k % 7 != 3) continue;
    ASSERT_TRUE(e.covariance_valid) << "tick " << k;
    UnicycleWindowSmoother::TangentMatrix by_ceres;
    ASSERT_TRUE(window->StateCovarianceByCeres(0, &by_ceres)) << "tick " << k;
    const Eigen::Matrix3d ceres_pose = by_ceres.block(0, 0, 3, 3);
    EXPECT_LT((ceres_pose - e.pose_covariance).norm(), 1e-6 * ceres_pose.norm()) << "tick " << k;
    ++compared;
  }
  EXPECT_GT(compared, 20);
}

TEST(WindowSmootherTest, OptionsAndBodyAreValidated) {
  std::string error;
  WindowSmootherOptions<TruckModel> options = TruckWindowOptions();
  EXPECT_TRUE(options.IsValid(&error)) << error;
  {
    WindowSmootherOptions<TruckModel> bad = options;
    bad.converged_step_norm = -1.0;
    EXPECT_FALSE(bad.IsValid(&error));
    EXPECT_NE(error.find("converged_step_norm"), std::string::npos) << error;
    bad = options;
    bad.converged_relative_decrease = 1.5;
    EXPECT_FALSE(bad.IsValid(&error));
    EXPECT_NE(error.find("converged_relative_decrease"), std::string::npos) << error;
  }
  options.window_ticks = 1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("window_ticks"), std::string::npos) << error;
  options = TruckWindowOptions();
  options.loss_scale_m = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("loss_scale_m"), std::string::npos) << error;
  options = TruckWindowOptions();
  options.max_solve_ms = std::nan("");
  EXPECT_FALSE(TruckWindowSmoother::Create(options, SimulatedTruckBody(), &error));
  EXPECT_NE(error.find("max_solve_ms"), std::string::npos) << error;
  options = TruckWindowOptions();
  options.model.actuator = TruckActuatorModel();
  EXPECT_FALSE(TruckWindowSmoother::Create(options, SimulatedTruckBody(), &error));
  EXPECT_NE(error.find("actuator"), std::string::npos) << error;
  RigidBody coincident;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b"}, {Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(0.1, 0, 0)},
                                    &coincident, &error));
  EXPECT_FALSE(TruckWindowSmoother::Create(TruckWindowOptions(), coincident, &error));
  EXPECT_NE(error.find("coincide"), std::string::npos) << error;
  RobustLossType type;
  EXPECT_TRUE(ParseRobustLossType("cauchy", &type, &error));
  EXPECT_EQ(type, RobustLossType::kCauchy);
  EXPECT_FALSE(ParseRobustLossType("tukey", &type, &error));
  EXPECT_NE(error.find("huber or cauchy"), std::string::npos) << error;
}


}  // namespace
}  // namespace mocap

namespace mocap {
namespace {

TEST(WindowSmootherTest, UninitializedEstimateReportsEveryMarker) {
  std::string error;
  WindowSmootherOptions<UnicycleModel> options = UnicycleWindowOptions();
  std::unique_ptr<UnicycleWindowSmoother> window =
      UnicycleWindowSmoother::Create(options, SimulatedTruckBody(), &error);
  ASSERT_TRUE(window != nullptr) << error;
  // No frame at all, then a frame with one marker: too little to start.
  Estimate e = window->Update({}, 0.1);
  EXPECT_EQ(e.status, EstimateStatus::kUninitialized);
  ASSERT_EQ(e.marker_world_m.size(), 3u);
  ASSERT_EQ(e.marker_source.size(), 3u);
  Frame frame;
  frame.time_s = 0.2;
  frame.marker_world_m = {Eigen::Vector3d(0.1, 0.2, 0.0), std::nullopt, std::nullopt};
  e = window->Update({frame}, 0.2);
  EXPECT_EQ(e.status, EstimateStatus::kUninitialized);
  ASSERT_EQ(e.marker_world_m.size(), 3u);
  EXPECT_EQ(e.marker_source[0], MarkerSource::kMeasured);
  EXPECT_EQ(e.marker_world_m[0], Eigen::Vector3d(0.1, 0.2, 0.0));
  EXPECT_EQ(e.marker_source[1], MarkerSource::kPredicted);
  EXPECT_FALSE(e.marker_world_m[1].allFinite());
}

}  // namespace
}  // namespace mocap
