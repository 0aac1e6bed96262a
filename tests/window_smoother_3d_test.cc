#include "mocap/estimation/window_smoother.h"

#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "cost_functions/marker_distance_factor.h"
#include "factor_test_util.h"
#include "layout_test_util.h"
#include "mocap/estimation/ekf.h"
#include "mocap/model/rigid_fit.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace {

SimulatedBody3d Simulate(const RigidBodySimulator3dOptions& options) {
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

WindowSmootherOptions<ConstantVelocity3dModel> TestOptions() {
  WindowSmootherOptions<ConstantVelocity3dModel> options;
  options.marker_noise_stddev_m = 0.0005;
  options.window_ticks = 10;
  options.max_solve_ms = 1000.0;  // tests check accuracy, not the machine's load
  options.max_iterations = 10;
  return options;
}

std::vector<Estimate> RunEstimator(Estimator* estimator, const SimulatedBody3d& sim, int end_frame = -1) {
  std::vector<Estimate> estimates;
  const int end = end_frame < 0 ? sim.recording.num_frames() : end_frame;
  for (int f = 0; f < end; ++f) {
    estimates.push_back(estimator->Update({sim.recording.FrameAt(f)}, sim.recording.time_s(f)));
  }
  return estimates;
}

// RMSE of the hidden (predicted) markers over frames [first, last).
double HiddenRmseM(const std::vector<Estimate>& estimates, const SimulatedBody3d& sim, int first,
                   int last, int* count) {
  double sq = 0.0;
  *count = 0;
  for (int f = first; f < last; ++f) {
    for (int i = 0; i < sim.body.num_markers(); ++i) {
      if (sim.recording.IsSeen(f, i)) continue;
      sq += (estimates[f].marker_world_m[i] - sim.truth[f].marker_world_m[i]).squaredNorm();
      ++*count;
    }
  }
  return *count > 0 ? std::sqrt(sq / *count) : 0.0;
}

// 4 markers, 2 s at 100 Hz: one marker seen for 0.4 s from 1.0 s, then two for
// 0.4 s from 1.5 s.
SimulatedBody3d SimulateGaps(uint64_t seed) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = seed;
  sim_options.num_markers = 4;
  sim_options.duration_s = 2.0;
  sim_options.occlusions = {{{1, 2, 3}, 1.0, 0.4}, {{2, 3}, 1.5, 0.4}};
  return Simulate(sim_options);
}

TEST(WindowSmoother3dTest, CreateValidatesOptionsAndBody) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.1;
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  EXPECT_NE(SpatialWindowSmoother::Create(TestOptions(), sim.body, &error), nullptr) << error;
  WindowSmootherOptions<ConstantVelocity3dModel> options = TestOptions();
  options.window_ticks = 1;
  EXPECT_EQ(SpatialWindowSmoother::Create(options, sim.body, &error), nullptr);
  EXPECT_NE(error.find("window_ticks"), std::string::npos) << error;
  options = TestOptions();
  options.loss_scale_m = -1.0;
  EXPECT_EQ(SpatialWindowSmoother::Create(options, sim.body, &error), nullptr);
  EXPECT_NE(error.find("loss_scale_m"), std::string::npos) << error;
}

TEST(WindowSmoother3dTest, TracksAndPredictsHiddenMarkers) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 3;
  sim_options.num_markers = 5;
  sim_options.duration_s = 4.0;
  sim_options.occlusions = {{{0}, 0.5, 1.0}, {{1, 2}, 2.0, 0.5}, {{0, 1, 2, 3}, 3.0, 0.3}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto window = SpatialWindowSmoother::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(window, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(window.get(), sim);
  double position_sq = 0.0;
  int count = 0;
  for (size_t f = 50; f < estimates.size(); ++f) {
    ASSERT_EQ(estimates[f].status, EstimateStatus::kTracking) << "frame " << f;
    ASSERT_TRUE(estimates[f].covariance_valid) << "frame " << f;
    position_sq += (estimates[f].position_world_m - sim.truth[f].state.position_world_m).squaredNorm();
    ++count;
  }
  EXPECT_LT(std::sqrt(position_sq / count), 0.0008);
  int n1 = 0, n2 = 0, n4 = 0;
  EXPECT_LT(HiddenRmseM(estimates, sim, 50, 150, &n1), 0.0015);
  EXPECT_LT(HiddenRmseM(estimates, sim, 200, 250, &n2), 0.002);
  EXPECT_LT(HiddenRmseM(estimates, sim, 300, 330, &n4), 0.02);
  EXPECT_GT(n1, 0);
  EXPECT_GT(n2, 0);
  EXPECT_GT(n4, 0);
  EXPECT_EQ(window->total_overruns(), 0);
  EXPECT_EQ(window->num_states(), 10);
}

// The O(N) elimination equals ceres::Covariance over the whole window, on a
// window that holds a marginalization prior and a two-marker gap; with the
// layout held and with layout blocks (refine_layout: the dense border).
TEST(WindowSmoother3dTest, NewestCovarianceMatchesCeres) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 8;
  sim_options.duration_s = 1.0;
  sim_options.occlusions = {{{2, 3}, 0.5, 0.5}};
  const SimulatedBody3d sim = Simulate(sim_options);
  for (bool refine_layout : {false, true}) {
    SCOPED_TRACE(refine_layout ? "refine_layout" : "layout held");
    WindowSmootherOptions<ConstantVelocity3dModel> options = TestOptions();
    options.refine_layout = refine_layout;
    std::string error;
    auto fresh = SpatialWindowSmoother::Create(options, sim.body, &error);
    ASSERT_NE(fresh, nullptr) << error;
    const std::vector<Estimate> estimates = RunEstimator(fresh.get(), sim, 70);
    ASSERT_TRUE(estimates.back().covariance_valid);
    SpatialWindowSmoother::TangentMatrix by_ceres_state;
    ASSERT_TRUE(fresh->StateCovarianceByCeres(0, &by_ceres_state));
    // The window's tangent is the Estimate's (body-frame rotation): no conversion.
    const Eigen::Matrix<double, 6, 6> by_ceres = by_ceres_state.topLeftCorner<6, 6>();
    const Eigen::Matrix<double, 6, 6> ours = estimates.back().pose_covariance;
    const double scale = by_ceres.cwiseAbs().maxCoeff();
    EXPECT_LT((ours - by_ceres).cwiseAbs().maxCoeff() / scale, 1e-6) << "ours\n"
                                                                       << ours << "\nceres\n"
                                                                       << by_ceres;
    // Two markers seen: the rotation about their line is the largest uncertainty.
    const Eigen::Vector3d line_body =
        (sim.body.marker_body_m(1) - sim.body.marker_body_m(0)).normalized();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(ours.bottomRightCorner<3, 3>());
    EXPECT_GT(std::abs(eigen.eigenvectors().col(2).dot(line_body)), 0.99);
  }
}

TEST(WindowSmoother3dTest, OverrunReturnsThePredictionAndIsCounted) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.3;
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  WindowSmootherOptions<ConstantVelocity3dModel> options = TestOptions();
  options.max_solve_ms = 1e-6;
  auto window = SpatialWindowSmoother::Create(options, sim.body, &error);
  ASSERT_NE(window, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(window.get(), sim);
  for (size_t f = 1; f < estimates.size(); ++f) {
    EXPECT_EQ(estimates[f].status, EstimateStatus::kOverrun) << "frame " << f;
  }
  EXPECT_EQ(window->total_overruns(), static_cast<int>(estimates.size()));
  EXPECT_TRUE(window->last_summary().overrun);
  // The prediction still follows the body (warm start plus the solves that ran).
  EXPECT_LT((estimates.back().position_world_m - sim.truth.back().state.position_world_m).norm(), 0.05);
}

// On a gap where one marker stays seen (the rotation is dead-reckoned) the
// window is at least as good as the EKF on the hidden markers.
TEST(WindowSmoother3dTest, AtLeastAsGoodAsTheEkfOnAGap) {
  double window_sq = 0.0, ekf_sq = 0.0;
  int total = 0;
  for (uint64_t seed : {21, 22, 23}) {
    const SimulatedBody3d sim = SimulateGaps(seed);
    std::string error;
    auto window = SpatialWindowSmoother::Create(TestOptions(), sim.body, &error);
    ASSERT_NE(window, nullptr) << error;
    SpatialEkf::Options ekf_options;
    ekf_options.marker_noise_stddev_m = 0.0005;
    auto ekf = SpatialEkf::Create(ekf_options, sim.body, &error);
    ASSERT_NE(ekf, nullptr) << error;
    const std::vector<Estimate> w = RunEstimator(window.get(), sim);
    const std::vector<Estimate> e = RunEstimator(ekf.get(), sim);
    int n_w = 0, n_e = 0;
    const double rmse_w = HiddenRmseM(w, sim, 100, 200, &n_w);
    const double rmse_e = HiddenRmseM(e, sim, 100, 200, &n_e);
    ASSERT_EQ(n_w, n_e);
    window_sq += rmse_w * rmse_w * n_w;
    ekf_sq += rmse_e * rmse_e * n_e;
    total += n_w;
  }
  const double window_rmse = std::sqrt(window_sq / total);
  const double ekf_rmse = std::sqrt(ekf_sq / total);
  RecordProperty("window_hidden_rmse_mm", std::to_string(1e3 * window_rmse));
  RecordProperty("ekf_hidden_rmse_mm", std::to_string(1e3 * ekf_rmse));
  EXPECT_LE(window_rmse, 1.02 * ekf_rmse) << "window " << window_rmse << " ekf " << ekf_rmse;
  EXPECT_LT(window_rmse, 0.03);
}

// The relative-decrease stop (converged_relative_decrease, the spatial
// default) ends most solves after one linear solve. Where at least three
// markers fix the pose in every state of the window, the poses must agree with a solve to Ceres' own
// tolerances (up to 20 iterations) to a small fraction of the marker noise
// (0.5 mm) once the window holds no gap. Through the gaps (one marker seen, then two) the cost is nearly
// flat along the unseen rotations and no stopping rule reaches the full
// solve's minimum there (the step-norm stop alone, measured, differs from it
// by 26 mm and 0.39 rad at the worst frame, as this one does); there the
// hidden markers must be as accurate as with the step-norm stop and with the
// full solve.
TEST(WindowSmoother3dTest, EarlyStopMatchesAFullyConvergedSolve) {
  WindowSmootherOptions<ConstantVelocity3dModel> step_only = TestOptions();
  step_only.converged_relative_decrease = 0.0;
  WindowSmootherOptions<ConstantVelocity3dModel> converged = step_only;
  converged.converged_step_norm = 0.0;
  converged.max_iterations = 20;
  const WindowSmootherOptions<ConstantVelocity3dModel> relative_decrease = TestOptions();
  const WindowSmootherOptions<ConstantVelocity3dModel>* options[3] = {&relative_decrease,
                                                                      &step_only, &converged};
  double max_position_m = 0.0, max_rotation_rad = 0.0;
  double hidden_sq[3] = {0.0, 0.0, 0.0}, iterations[3] = {0.0, 0.0, 0.0};
  int hidden = 0, ticks = 0, compared = 0;
  for (uint64_t seed : {21, 22, 23}) {
    const SimulatedBody3d sim = SimulateGaps(seed);
    std::string error;
    std::unique_ptr<SpatialWindowSmoother> windows[3];
    for (int w = 0; w < 3; ++w) {
      windows[w] = SpatialWindowSmoother::Create(*options[w], sim.body, &error);
      ASSERT_NE(windows[w], nullptr) << error;
    }
    int frames_since_gap = 0;  // frames since the last one with fewer than 3 markers seen
    for (int f = 0; f < sim.recording.num_frames(); ++f) {
      const Frame frame = sim.recording.FrameAt(f);
      frames_since_gap = frame.NumSeen() >= 3 ? frames_since_gap + 1 : 0;
      Estimate e[3];
      for (int w = 0; w < 3; ++w) e[w] = windows[w]->Update({frame}, frame.time_s);
      ASSERT_EQ(e[0].status, e[2].status) << "frame " << f;
      if (e[0].status == EstimateStatus::kUninitialized) continue;
      ++ticks;
      for (int w = 0; w < 3; ++w) iterations[w] += windows[w]->last_summary().iterations;
      // The whole window (10 states) sees >= 3 markers: the pose is determined.
      if (frames_since_gap >= relative_decrease.window_ticks) {
        max_position_m =
            std::max(max_position_m, (e[0].position_world_m - e[2].position_world_m).norm());
        max_rotation_rad =
            std::max(max_rotation_rad, e[0].q_world_body.angularDistance(e[2].q_world_body));
        ++compared;
      }
      for (int i = 0; i < sim.body.num_markers(); ++i) {
        if (sim.recording.IsSeen(f, i)) continue;
        for (int w = 0; w < 3; ++w) {
          hidden_sq[w] += (e[w].marker_world_m[i] - sim.truth[f].marker_world_m[i]).squaredNorm();
        }
        ++hidden;
      }
    }
  }
  ASSERT_GT(hidden, 100);
  ASSERT_GT(compared, 250);
  double rmse[3], per_tick[3];
  for (int w = 0; w < 3; ++w) {
    rmse[w] = std::sqrt(hidden_sq[w] / hidden);
    per_tick[w] = iterations[w] / ticks;
  }
  std::printf("hidden rmse: relative-decrease stop %.3f mm (%.2f iterations/tick), step-norm stop "
              "%.3f mm (%.2f), full %.3f mm (%.2f); seen >= 3: max %.2e m, %.2e rad\n",
              1e3 * rmse[0], per_tick[0], 1e3 * rmse[1], per_tick[1], 1e3 * rmse[2], per_tick[2],
              max_position_m, max_rotation_rad);
  EXPECT_LT(per_tick[0], 1.2);
  EXPECT_GT(per_tick[1], 1.5);  // the stop is what saves the second solve
  EXPECT_LT(max_position_m, 1e-4);  // 20 % of the marker noise
  EXPECT_LT(max_rotation_rad, 1e-3);
  EXPECT_LE(rmse[0], 1.05 * rmse[1]);
  EXPECT_LE(rmse[0], 1.05 * rmse[2]);
}

TEST(WindowSmoother3dTest, RobustToAReflection) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 5;
  sim_options.duration_s = 1.5;
  SimulatedBody3d sim = Simulate(sim_options);
  for (int f = 100; f < 103; ++f) {
    sim.recording.SetPosition(f, 2, sim.truth[f].marker_world_m[2] + Eigen::Vector3d(0.05, 0, 0));
  }
  std::string error;
  // Cauchy: a 5 cm reflection has almost no pull (Huber's is bounded but linear).
  WindowSmootherOptions<ConstantVelocity3dModel> options = TestOptions();
  options.loss_type = RobustLossType::kCauchy;
  options.loss_scale_m = 0.002;
  auto window = SpatialWindowSmoother::Create(options, sim.body, &error);
  ASSERT_NE(window, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(window.get(), sim);
  for (int f = 100; f < 103; ++f) {
    EXPECT_EQ(estimates[f].markers_rejected, 1) << "frame " << f;
    EXPECT_EQ(estimates[f].marker_source[2], MarkerSource::kPredicted);
    EXPECT_LT((estimates[f].position_world_m - sim.truth[f].state.position_world_m).norm(), 0.002);
  }
}

TEST(WindowSmoother3dTest, StationaryAndFullyOccludedBody) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 9;
  sim_options.duration_s = 2.0;
  sim_options.position_amplitude_m = 0.0;
  sim_options.angular_velocity_amplitude_radps = 0.0;
  sim_options.occlusions = {{{0, 1, 2, 3}, 1.0, 0.5}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto window = SpatialWindowSmoother::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(window, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(window.get(), sim);
  // At rest the position converges below the marker noise, and the pose error
  // is inside the 0.999 chi-square(6) bound of its covariance.
  EXPECT_LT((estimates[99].position_world_m - sim.truth[99].state.position_world_m).norm(), 0.0005);
  Eigen::Matrix<double, 6, 1> pose_error;
  pose_error << sim.truth[99].state.position_world_m - estimates[99].position_world_m,
      QuaternionLog(Eigen::Quaterniond(estimates[99].q_world_body.conjugate() *
                                       sim.truth[99].state.q_world_body));
  EXPECT_LT(pose_error.dot(estimates[99].pose_covariance.ldlt().solve(pose_error)), 22.46);
  EXPECT_LT(ConstantVelocity3dModel::ToSpatialState(window->newest_state().data()).velocity_world_mps.norm(), 1.0);
  // Fully occluded: predicted, and the covariance grows through the gap.
  EXPECT_EQ(estimates[120].status, EstimateStatus::kPredicted);
  EXPECT_EQ(estimates[149].status, EstimateStatus::kPredicted);
  EXPECT_GT(estimates[149].pose_covariance(0, 0), 10.0 * estimates[99].pose_covariance(0, 0));
  const double rotation_trace_late = estimates[149].pose_covariance.bottomRightCorner<3, 3>().trace();
  const double rotation_trace_seen = estimates[99].pose_covariance.bottomRightCorner<3, 3>().trace();
  EXPECT_GT(rotation_trace_late, 10.0 * rotation_trace_seen);
  // Back after the gap.
  EXPECT_EQ(estimates[160].status, EstimateStatus::kTracking);
  EXPECT_LT((estimates[199].position_world_m - sim.truth[199].state.position_world_m).norm(), 0.0005);
}

// Ablation: without the marginalization prior the window forgets what left
// it; the newest pose's covariance in a one-marker gap is then larger.
TEST(WindowSmoother3dTest, PriorCarriesInformationOutOfTheWindow) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 4;
  sim_options.duration_s = 1.2;
  sim_options.occlusions = {{{1, 2, 3}, 1.0, 0.2}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  WindowSmootherOptions<ConstantVelocity3dModel> with = TestOptions();
  WindowSmootherOptions<ConstantVelocity3dModel> without = TestOptions();
  with.window_solve = WindowSolve::kFull;  // (the incremental window needs the prior)
  without.window_solve = WindowSolve::kFull;
  without.use_prior = false;
  auto a = SpatialWindowSmoother::Create(with, sim.body, &error);
  auto b = SpatialWindowSmoother::Create(without, sim.body, &error);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  const std::vector<Estimate> ea = RunEstimator(a.get(), sim);
  const std::vector<Estimate> eb = RunEstimator(b.get(), sim);
  const int f = 115;  // 15 frames into the gap: the window holds only one-marker states
  const double trace_without = eb[f].pose_covariance.bottomRightCorner<3, 3>().trace();
  const double trace_with = ea[f].pose_covariance.bottomRightCorner<3, 3>().trace();
  EXPECT_GT(trace_without, 2.0 * trace_with);
}

// ---- Online layout refinement (refine_layout; the factors: spatial_factors_test) ----

WindowSmootherOptions<ConstantVelocity3dModel> RefiningOptions() {
  WindowSmootherOptions<ConstantVelocity3dModel> options = TestOptions();
  options.refine_layout = true;
  return options;
}

TEST(WindowSmoother3dTest, CreateRejectsACollinearLayoutForRefinement) {
  RigidBody line;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"}, {{-0.1, 0, 0}, {0, 0, 0}, {0.1, 0, 0}}, &line, &error));
  EXPECT_EQ(SpatialWindowSmoother::Create(RefiningOptions(), line, &error), nullptr);
  EXPECT_NE(error.find("collinear"), std::string::npos) << error;
  WindowSmootherOptions<ConstantVelocity3dModel> options = RefiningOptions();
  options.distance_stddev_m = 0.0;
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.1;
  EXPECT_EQ(SpatialWindowSmoother::Create(options, Simulate(sim_options).body, &error), nullptr);
  EXPECT_NE(error.find("distance_stddev_m"), std::string::npos) << error;
}

// A layout off by ~1 mm per marker (as from a few noisy frames) is refined
// online toward the truth; the held layout keeps its error.
TEST(WindowSmoother3dTest, RefinementReducesTheLayoutError) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 31;
  sim_options.num_markers = 5;
  sim_options.duration_s = 6.0;
  sim_options.occlusions = {{{0}, 2.0, 0.5}, {{1, 2}, 4.0, 0.4}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::mt19937_64 rng(31);
  std::normal_distribution<double> noise(0.0, 0.001);
  std::vector<Eigen::Vector3d> perturbed = sim.body.markers_body_m();
  for (Eigen::Vector3d& l : perturbed) l += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  RigidBody start;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout(sim.body.labels(), perturbed, &start, &error)) << error;
  const double start_error_m = testing_util::DistanceRmsErrorM(start, sim.body);
  WindowSmootherOptions<ConstantVelocity3dModel> refine = RefiningOptions();
  refine.distance_stddev_m = 0.002;  // the start is this uncertain
  auto refining = SpatialWindowSmoother::Create(refine, start, &error);
  auto holding = SpatialWindowSmoother::Create(TestOptions(), start, &error);
  ASSERT_NE(refining, nullptr) << error;
  ASSERT_NE(holding, nullptr) << error;
  const std::vector<Estimate> er = RunEstimator(refining.get(), sim);
  const std::vector<Estimate> eh = RunEstimator(holding.get(), sim);
  const double end_error_m = testing_util::DistanceRmsErrorM(refining->layout(), sim.body);
  RecordProperty("start_distance_rms_um", std::to_string(1e6 * start_error_m));
  RecordProperty("refined_distance_rms_um", std::to_string(1e6 * end_error_m));
  // 600 frames of 0.5 mm noise fix each distance to ~2 * 0.5 / sqrt(600) = 0.04 mm;
  // the start is ~1.4 mm off. Ask for a 3x reduction and below 0.3 mm.
  EXPECT_LT(end_error_m, start_error_m / 3.0);
  EXPECT_LT(end_error_m, 0.0003);
  // The hidden markers after the refinement are placed better than with the held layout.
  int nr = 0, nh = 0;
  const double rmse_refined = HiddenRmseM(er, sim, 400, 440, &nr);
  const double rmse_held = HiddenRmseM(eh, sim, 400, 440, &nh);
  ASSERT_GT(nr, 0);
  RecordProperty("hidden_rmse_refined_mm", std::to_string(1e3 * rmse_refined));
  RecordProperty("hidden_rmse_held_mm", std::to_string(1e3 * rmse_held));
  EXPECT_LT(rmse_refined, rmse_held);
  EXPECT_EQ(refining->total_overruns(), 0);
}

// Measured for the default: on a layout that is already exact (the calibrated
// case), refinement changes the hidden-marker error by little.
TEST(WindowSmoother3dTest, RefinementOnAnExactLayoutStaysAsAccurate) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 3;
  sim_options.num_markers = 5;
  sim_options.duration_s = 4.0;
  sim_options.occlusions = {{{0}, 0.5, 1.0}, {{1, 2}, 2.0, 0.5}, {{0, 1, 2, 3}, 3.0, 0.3}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto refining = SpatialWindowSmoother::Create(RefiningOptions(), sim.body, &error);
  auto holding = SpatialWindowSmoother::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(refining, nullptr) << error;
  const std::vector<Estimate> er = RunEstimator(refining.get(), sim);
  const std::vector<Estimate> eh = RunEstimator(holding.get(), sim);
  int n = 0;
  const double refined = HiddenRmseM(er, sim, 50, 400, &n);
  const double held = HiddenRmseM(eh, sim, 50, 400, &n);
  RecordProperty("hidden_rmse_refined_mm", std::to_string(1e3 * refined));
  RecordProperty("hidden_rmse_held_mm", std::to_string(1e3 * held));
  EXPECT_LT(refined, 1.1 * held) << "refined " << refined << " held " << held;
  EXPECT_LT(testing_util::DistanceRmsErrorM(refining->layout(), sim.body), 0.0002);
}

// Three of the four markers on one line, to 0.3 mm (like the edge markers of
// Vicon.c3d's `boite`), the fourth hidden for 0.5 s while the body rolls about that line.
// The rigid fit of the three is refused (its roll would be arbitrary), so
// neither estimator re-anchors on it: both carry the roll with the angular
// velocity and the hidden marker stays within millimetres. Before the refusal
// the window re-anchored on the fit's arbitrary roll and its hidden marker
// jumped by tens to hundreds of millimetres from frame to frame.
TEST(WindowSmoother3dTest, CollinearSeenMarkersDoNotReanchorTheRoll) {
  const std::vector<Eigen::Vector3d> layout = {
      {-0.15, -0.075, 0.0}, {0.0, -0.0747, 0.0002}, {0.15, -0.075, 0.0}, {0.0, 0.225, 0.0}};
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c", "off"}, layout, &body, &error)) << error;
  const double rate_hz = 100.0;
  const int frames = 170;
  const int hidden_first = 100, hidden_end = 150;
  const Eigen::Vector3d velocity_mps(0.3, 0.1, 0.0);
  const Eigen::Vector3d angular_velocity_body_radps(0.8, 0.0, 0.2);  // mostly the roll
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, 0.0005);
  std::vector<Frame> input;
  std::vector<Eigen::Vector3d> hidden_truth(frames);
  for (int f = 0; f < frames; ++f) {
    const double t = f / rate_hz;
    const Eigen::Quaterniond q(Eigen::AngleAxisd((angular_velocity_body_radps * t).norm(),
                                                 angular_velocity_body_radps.normalized()));
    const Eigen::Vector3d p = Eigen::Vector3d(0.0, 0.0, 1.0) + velocity_mps * t;
    Frame frame;
    frame.frame_index = f;
    frame.time_s = t;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d truth = p + q * layout[i];
      if (i == 3) hidden_truth[f] = truth;
      if (i == 3 && f >= hidden_first && f < hidden_end) {
        frame.marker_world_m.push_back(std::nullopt);
      } else {
        frame.marker_world_m.push_back(truth + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      }
    }
    input.push_back(frame);
  }

  // The fit of the three seen markers is refused and says why.
  Eigen::Vector3d p_fit;
  Eigen::Quaterniond q_fit;
  EXPECT_FALSE(FitSpatialPose(body, input[hidden_first], &p_fit, &q_fit, nullptr, &error));
  EXPECT_NE(error.find("frame 100"), std::string::npos) << error;
  EXPECT_NE(error.find("collinear"), std::string::npos) << error;
  EXPECT_TRUE(FitSpatialPose(body, input[0], &p_fit, &q_fit, nullptr, &error)) << error;

  // The motion has constant velocities: a lower acceleration noise than the
  // defaults (2, for hand-held and human motion), with which the roll rate,
  // seen by no marker during the gap, wanders by ~1.4 rad/s in 0.5 s.
  ConstantVelocity3dOptions model;
  model.linear_acceleration_noise_mps2_sqrt_s = 0.5;
  model.angular_acceleration_noise_radps2_sqrt_s = 0.5;
  SpatialEkf::Options ekf_options;
  ekf_options.marker_noise_stddev_m = 0.0005;
  ekf_options.model = model;
  std::unique_ptr<Estimator> ekf = SpatialEkf::Create(ekf_options, body, &error);
  ASSERT_NE(ekf, nullptr) << error;
  WindowSmootherOptions<ConstantVelocity3dModel> window_options = TestOptions();
  window_options.model = model;
  std::unique_ptr<Estimator> window = SpatialWindowSmoother::Create(window_options, body, &error);
  ASSERT_NE(window, nullptr) << error;
  for (Estimator* estimator : {ekf.get(), window.get()}) {
    double worst_m = 0.0, largest_jump_m = 0.0;
    Eigen::Vector3d previous_error = Eigen::Vector3d::Zero();
    for (int f = 0; f < frames; ++f) {
      const Estimate e = estimator->Update({input[f]}, input[f].time_s);
      if (f < hidden_first || f >= hidden_end) continue;
      ASSERT_EQ(e.marker_source[3], MarkerSource::kPredicted) << "frame " << f;
      const Eigen::Vector3d err = e.marker_world_m[3] - hidden_truth[f];
      worst_m = std::max(worst_m, err.norm());
      if (f > hidden_first) largest_jump_m = std::max(largest_jump_m, (err - previous_error).norm());
      previous_error = err;
    }
    const std::string name = estimator == ekf.get() ? "ekf" : "window";
    // Over the 0.5 s the roll rate's uncertainty grows by 0.5 * sqrt(0.5) = 0.35
    // rad/s, the roll's by about 0.1 rad: ~30 mm at the hidden marker's 0.3 m.
    EXPECT_LT(worst_m, 0.04) << name;
    // Measured: 3.9 mm (ekf) and 3.0 mm (window) from frame to frame; the window
    // re-anchored on the fit moved 14 mm.
    EXPECT_LT(largest_jump_m, 0.006) << name;
  }
}

}  // namespace
}  // namespace mocap
