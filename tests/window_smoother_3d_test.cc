#include "mocap/estimation/window_smoother_3d.h"

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "mocap/estimation/ekf_3d.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace {

SimulatedBody3d Simulate(const RigidBodySimulator3dOptions& options) {
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

WindowSmoother3dOptions TestOptions() {
  WindowSmoother3dOptions options;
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

TEST(WindowSmoother3dTest, CreateValidatesOptionsAndBody) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.1;
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  EXPECT_NE(WindowSmoother3d::Create(TestOptions(), sim.body, &error), nullptr) << error;
  WindowSmoother3dOptions options = TestOptions();
  options.window_ticks = 1;
  EXPECT_EQ(WindowSmoother3d::Create(options, sim.body, &error), nullptr);
  EXPECT_NE(error.find("window_ticks"), std::string::npos) << error;
  options = TestOptions();
  options.loss_scale_m = -1.0;
  EXPECT_EQ(WindowSmoother3d::Create(options, sim.body, &error), nullptr);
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
  auto window = WindowSmoother3d::Create(TestOptions(), sim.body, &error);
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
// window that holds a marginalization prior and a two-marker gap.
TEST(WindowSmoother3dTest, NewestCovarianceMatchesCeres) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 8;
  sim_options.duration_s = 1.0;
  sim_options.occlusions = {{{2, 3}, 0.5, 0.5}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto fresh = WindowSmoother3d::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(fresh, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(fresh.get(), sim, 70);
  ASSERT_TRUE(estimates.back().covariance_valid);
  Eigen::Matrix<double, 6, 6> by_ceres;
  ASSERT_TRUE(fresh->NewestPoseCovarianceByCeres(&by_ceres));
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

TEST(WindowSmoother3dTest, OverrunReturnsThePredictionAndIsCounted) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.3;
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  WindowSmoother3dOptions options = TestOptions();
  options.max_solve_ms = 1e-6;
  auto window = WindowSmoother3d::Create(options, sim.body, &error);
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
    RigidBodySimulator3dOptions sim_options;
    sim_options.seed = seed;
    sim_options.num_markers = 4;
    sim_options.duration_s = 2.0;
    sim_options.occlusions = {{{1, 2, 3}, 1.0, 0.4}, {{2, 3}, 1.5, 0.4}};
    const SimulatedBody3d sim = Simulate(sim_options);
    std::string error;
    auto window = WindowSmoother3d::Create(TestOptions(), sim.body, &error);
    ASSERT_NE(window, nullptr) << error;
    Ekf3dOptions ekf_options;
    ekf_options.marker_noise_stddev_m = 0.0005;
    auto ekf = Ekf3dEstimator::Create(ekf_options, sim.body, &error);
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
  WindowSmoother3dOptions options = TestOptions();
  options.loss_type = RobustLossType::kCauchy;
  options.loss_scale_m = 0.002;
  auto window = WindowSmoother3d::Create(options, sim.body, &error);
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
  auto window = WindowSmoother3d::Create(TestOptions(), sim.body, &error);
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
  EXPECT_LT(window->newest_state().velocity_world_mps.norm(), 1.0);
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
  WindowSmoother3dOptions with = TestOptions();
  WindowSmoother3dOptions without = TestOptions();
  without.use_prior = false;
  auto a = WindowSmoother3d::Create(with, sim.body, &error);
  auto b = WindowSmoother3d::Create(without, sim.body, &error);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  const std::vector<Estimate> ea = RunEstimator(a.get(), sim);
  const std::vector<Estimate> eb = RunEstimator(b.get(), sim);
  const int f = 115;  // 15 frames into the gap: the window holds only one-marker states
  const double trace_without = eb[f].pose_covariance.bottomRightCorner<3, 3>().trace();
  const double trace_with = ea[f].pose_covariance.bottomRightCorner<3, 3>().trace();
  EXPECT_GT(trace_without, 2.0 * trace_with);
}

}  // namespace
}  // namespace mocap
