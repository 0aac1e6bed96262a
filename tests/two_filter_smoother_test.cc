// The two-filter (forward + time-reversed) offline smoother: time reversal,
// the information-weighted fusion, and gap filling on simulated bodies against
// the causal estimator and the offline spline reference.
#include "mocap/estimation/two_filter_smoother.h"

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"
#include "gap_fill_test_util.h"

namespace mocap {
namespace {

TEST(TwoFilterSmootherTest, TimeReversalMirrorsFramesAndTimes) {
  Recording r({"a", "b"}, 100.0);
  for (int f = 0; f < 3; ++f) {
    r.AddFrame(1.0 + 0.01 * f);
    r.SetPosition(f, 0, Eigen::Vector3d(f, 0.0, 0.0));
  }
  r.SetPosition(2, 1, Eigen::Vector3d(5.0, 6.0, 7.0));
  const Recording back = TimeReversed(r);
  ASSERT_EQ(back.num_frames(), 3);
  EXPECT_DOUBLE_EQ(back.time_s(0), 1.0);
  EXPECT_DOUBLE_EQ(back.time_s(2), 1.02);
  EXPECT_EQ(back.Position(0, 0).x(), 2.0);
  EXPECT_EQ(back.Position(2, 0).x(), 0.0);
  EXPECT_TRUE(back.IsSeen(0, 1));
  EXPECT_FALSE(back.IsSeen(1, 1));
  EXPECT_FALSE(back.IsSeen(2, 1));
  const Recording again = TimeReversed(back);
  for (int f = 0; f < 3; ++f) {
    EXPECT_DOUBLE_EQ(again.time_s(f), r.time_s(f));
    EXPECT_EQ(again.Position(f, 0), r.Position(f, 0));
  }
}

Estimate PlanarEstimate(double x_m, double y_m, double yaw_rad, double variance) {
  Estimate e;
  e.status = EstimateStatus::kPredicted;
  e.position_world_m = Eigen::Vector3d(x_m, y_m, 0.0);
  e.yaw_rad = yaw_rad;
  e.pose_covariance = variance * Eigen::Matrix3d::Identity();
  e.covariance_valid = true;
  e.marker_source.assign(3, MarkerSource::kPredicted);
  return e;
}

Frame UnseenFrame(int markers) {
  Frame frame;
  frame.marker_world_m.assign(markers, std::nullopt);
  return frame;
}

TEST(TwoFilterSmootherTest, FusionWeighsByInformationAndWrapsYaw) {
  const RigidBody body = SimulatedTruckBody();
  const Frame frame = UnseenFrame(3);
  // Equal covariances: the midpoint, across the +-pi cut; the covariance halves.
  const Estimate f = PlanarEstimate(0.0, 0.0, M_PI - 0.1, 0.04);
  const Estimate b = PlanarEstimate(1.0, 2.0, -M_PI + 0.1, 0.04);
  const Estimate mid = FuseForwardBackward(f, b, body, /*spatial=*/false, frame);
  EXPECT_NEAR(mid.position_world_m.x(), 0.5, 1e-12);
  EXPECT_NEAR(mid.position_world_m.y(), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(mid.yaw_rad), M_PI, 1e-12);
  EXPECT_NEAR(mid.pose_covariance(0, 0), 0.02, 1e-12);
  EXPECT_EQ(mid.status, EstimateStatus::kPredicted);
  // Backward four times as uncertain: the fused pose is 1/5 of the way to it.
  const Estimate b4 = PlanarEstimate(1.0, 2.0, M_PI - 0.1, 0.16);
  const Estimate fifth = FuseForwardBackward(f, b4, body, false, frame);
  EXPECT_NEAR(fifth.position_world_m.x(), 0.2, 1e-12);
  EXPECT_NEAR(fifth.position_world_m.y(), 0.4, 1e-12);
  // The hidden markers follow the fused pose.
  for (int m = 0; m < 3; ++m) {
    const Eigen::Vector3d expected = MarkerWorldPlanar(
        body, PlanarPose{fifth.position_world_m.x(), fifth.position_world_m.y(), fifth.yaw_rad}, m);
    EXPECT_LT((fifth.marker_world_m[m] - expected).norm(), 1e-12);
    EXPECT_EQ(fifth.marker_source[m], MarkerSource::kPredicted);
  }
  // One side without a pose: the other is used as it is.
  Estimate none;
  none.marker_source.assign(3, MarkerSource::kPredicted);
  const Estimate only_b = FuseForwardBackward(none, b, body, false, frame);
  EXPECT_NEAR(only_b.position_world_m.x(), 1.0, 1e-12);
  const Estimate neither = FuseForwardBackward(none, none, body, false, frame);
  EXPECT_EQ(neither.status, EstimateStatus::kUninitialized);
}

TEST(TwoFilterSmootherTest, SpatialFusionInterpolatesTheRotation) {
  RigidBodySimulator3dOptions options;
  options.num_markers = 4;
  SimulatedBody3d sim;
  std::string error;
  ASSERT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  Estimate f, b;
  for (Estimate* e : {&f, &b}) {
    e->status = EstimateStatus::kPredicted;
    e->pose_covariance = 0.01 * Eigen::MatrixXd::Identity(6, 6);
    e->covariance_valid = true;
    e->marker_source.assign(4, MarkerSource::kPredicted);
  }
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 2.0, -0.5).normalized();
  f.q_world_body = Eigen::Quaterniond::Identity();
  b.q_world_body = QuaternionExp(Eigen::Vector3d(0.8 * axis));
  const Estimate fused = FuseForwardBackward(f, b, sim.body, /*spatial=*/true, UnseenFrame(4));
  const Eigen::Vector3d half = QuaternionLog(fused.q_world_body);
  EXPECT_LT((half - 0.4 * axis).norm(), 1e-9);
  EXPECT_NEAR(fused.pose_covariance(3, 3), 0.005, 1e-12);
}

using testing_util::HiddenRmseM;
using testing_util::TruthMarkers;

// The body hidden in two ways over 0.6 s: three of four markers (one stays seen),
// and all four. The smoother must beat the causal estimator clearly and the
// offline spline (which sees the same frames after the gap).
TEST(TwoFilterSmootherTest, FillsGapsBetterThanCausalAndSpline) {
  for (const std::string mode : {"ekf", "window"}) {
    for (const std::vector<int>& hidden_markers : {std::vector<int>{0, 1, 2}, std::vector<int>{0, 1, 2, 3}}) {
      SCOPED_TRACE(mode + ", " + std::to_string(hidden_markers.size()) + " hidden");
      const RigidBodySimulator3dOptions options;
      const SimulatedBody3d sim = testing_util::SeededBody3d(7, 4.0);
      std::string error;
      HiddenMask hidden(sim.recording.num_frames(), 4);
      for (int m : hidden_markers) hidden.HideFrames(m, 200, 260);
      const Recording input = ApplyHiddenMask(sim.recording, hidden);

      EstimatorConfig config;
      config.mode = mode;
      config.spatial = true;
      config.rate_hz = 0.0;
      config.marker_noise_stddev_m = options.marker_noise_stddev_m;
      config.window_3d.max_solve_ms = 1000.0;  // iterations bound the ticks, not the load
      std::vector<Estimate> smoothed;
      ASSERT_TRUE(SmoothOffline(input, config, sim.body, &smoothed, &error)) << error;
      ASSERT_EQ(static_cast<int>(smoothed.size()), input.num_frames());

      std::unique_ptr<Estimator> causal = CreateEstimator(config, sim.body, &error);
      ASSERT_NE(causal, nullptr) << error;
      std::vector<Estimate> forward;
      OfflineRunOptions run;
      run.rate_hz = 0.0;
      ASSERT_TRUE(RunOffline(input, run, causal.get(), &forward, &error)) << error;

      const auto truth = TruthMarkers(sim);
      const double smoothed_rmse = HiddenRmseM(FillFromEstimates(input, hidden, smoothed), hidden, truth);
      const double causal_rmse = HiddenRmseM(FillFromEstimates(input, hidden, forward), hidden, truth);
      const double spline_rmse = HiddenRmseM(FillSpline(input, hidden, ReferenceFillOptions()), hidden, truth);
      RecordProperty(mode + "_" + std::to_string(hidden_markers.size()) + "_smoothed_mm",
                     std::to_string(1e3 * smoothed_rmse));
      std::printf("%s, %zu hidden: smoothed %.2f mm, causal %.2f mm, spline %.2f mm\n", mode.c_str(),
                  hidden_markers.size(), 1e3 * smoothed_rmse, 1e3 * causal_rmse, 1e3 * spline_rmse);
      EXPECT_LT(smoothed_rmse, 0.5 * causal_rmse);
      EXPECT_LT(smoothed_rmse, spline_rmse);
      // Seen samples are passed through as measured.
      for (int f = 0; f < input.num_frames(); ++f) {
        for (int m = 0; m < 4; ++m) {
          if (!input.IsSeen(f, m) || smoothed[f].status == EstimateStatus::kUninitialized) continue;
          EXPECT_EQ(smoothed[f].marker_source[m], MarkerSource::kMeasured);
          EXPECT_EQ(smoothed[f].marker_world_m[m], input.Position(f, m));
        }
      }
    }
  }
}

// The four estimators that the smoother fuses report their whole state: the
// motion with a covariance whose pose block is the pose covariance.
TEST(TwoFilterSmootherTest, EstimatorsReportTheWholeState) {
  RigidBodySimulator3dOptions options;
  options.duration_s = 1.0;
  SimulatedBody3d sim;
  std::string error;
  ASSERT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  TruckSimulatorOptions truck_options;
  truck_options.duration_s = 3.0;
  TruckSimulation truck;
  ASSERT_TRUE(SimulateTruck(truck_options, &truck, &error)) << error;
  for (const bool spatial : {false, true}) {
    for (const std::string mode : {"ekf", "window"}) {
      SCOPED_TRACE(mode + (spatial ? " spatial" : " planar"));
      EstimatorConfig config;
      config.mode = mode;
      config.spatial = spatial;
      config.model.kind = ProcessModelKind::kUnicycle;
      config.rate_hz = 0.0;
      config.window.max_solve_ms = 1000.0;
      config.window_3d.max_solve_ms = 1000.0;
      const RigidBody& body = spatial ? sim.body : truck.body;
      const Recording& recording = spatial ? sim.recording : truck.markers;
      std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
      ASSERT_NE(estimator, nullptr) << error;
      std::vector<Estimate> estimates;
      OfflineRunOptions run;
      run.rate_hz = 0.0;
      ASSERT_TRUE(RunOffline(recording, run, estimator.get(), &estimates, &error)) << error;
      const Estimate& e = estimates.back();
      const int pose = spatial ? 6 : 3, motion = spatial ? 6 : 2;
      ASSERT_EQ(e.motion.size(), motion);
      ASSERT_EQ(e.state_covariance.rows(), pose + motion);
      ASSERT_TRUE(e.covariance_valid);
      EXPECT_LT((e.state_covariance.topLeftCorner(pose, pose) - e.pose_covariance).norm(),
                1e-9 * e.pose_covariance.norm());
      EXPECT_LT((e.state_covariance - e.state_covariance.transpose()).norm(), 1e-9 * e.state_covariance.norm());
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(e.state_covariance).eigenvalues().minCoeff(), 0.0);
      if (spatial) {
        EXPECT_LT((e.motion.head<3>() - e.velocity_world_mps).norm(), 1e-12);
      } else {
        EXPECT_NEAR(e.motion(0), e.velocity_world_mps.head<2>().norm(), 1e-9);
      }
    }
  }
}

TEST(TwoFilterSmootherTest, RefusesTheTruckModel) {
  TruckSimulatorOptions options;
  options.duration_s = 2.0;
  TruckSimulation truck;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &truck, &error)) << error;
  EstimatorConfig config;
  config.model.kind = ProcessModelKind::kTruck;
  std::vector<Estimate> estimates;
  EXPECT_FALSE(SmoothOffline(truck.markers, config, truck.body, &estimates, &error));
  EXPECT_NE(error.find("truck model"), std::string::npos) << error;
  EXPECT_NE(error.find("unicycle"), std::string::npos) << error;
}

TEST(TwoFilterSmootherTest, PlanarUnicycleSmoothingBeatsCausalOnAGap) {
  const TruckSimulation truck = testing_util::SeededTruckDrive();
  std::string error;
  HiddenMask hidden(truck.markers.num_frames(), 3);
  hidden.HideFrames(0, 500, 700);  // 2 s, one marker
  hidden.HideFrames(1, 800, 900);  // 1 s, all three
  hidden.HideFrames(2, 800, 900);
  hidden.HideFrames(0, 800, 900);
  const Recording input = ApplyHiddenMask(truck.markers, hidden);
  for (const std::string mode : {"ekf", "window"}) {
    SCOPED_TRACE(mode);
    const EstimatorConfig config = testing_util::OfflineUnicycleConfig(mode);
    std::vector<Estimate> smoothed, forward;
    ASSERT_TRUE(SmoothOffline(input, config, truck.body, &smoothed, &error)) << error;
    std::unique_ptr<Estimator> causal = CreateEstimator(config, truck.body, &error);
    ASSERT_NE(causal, nullptr) << error;
    OfflineRunOptions run;
    run.rate_hz = 0.0;
    ASSERT_TRUE(RunOffline(input, run, causal.get(), &forward, &error)) << error;
    double smoothed_sum = 0.0, causal_sum = 0.0;
    int n = 0;
    for (int f = 800; f < 900; ++f) {
      for (int m = 0; m < 3; ++m) {
        smoothed_sum += (smoothed[f].marker_world_m[m] - truck.marker_world_true_m[f][m]).squaredNorm();
        causal_sum += (forward[f].marker_world_m[m] - truck.marker_world_true_m[f][m]).squaredNorm();
        ++n;
      }
    }
    const double smoothed_rmse = std::sqrt(smoothed_sum / n), causal_rmse = std::sqrt(causal_sum / n);
    std::printf("planar %s, all hidden 1 s: smoothed %.2f mm, causal %.2f mm\n", mode.c_str(),
                1e3 * smoothed_rmse, 1e3 * causal_rmse);
    EXPECT_LT(smoothed_rmse, 0.5 * causal_rmse);
  }
}

}  // namespace
}  // namespace mocap
