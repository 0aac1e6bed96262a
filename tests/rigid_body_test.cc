#include "mocap/model/rigid_body.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

Eigen::MatrixXd Distances(const RigidBody& body) {
  const int n = body.num_markers();
  Eigen::MatrixXd d(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) d(i, j) = body.distance_m(i, j);
  }
  return d;
}

Frame FrameFromPose(const RigidBody& body, const PlanarPose& pose) {
  Frame frame;
  for (int i = 0; i < body.num_markers(); ++i) frame.marker_world_m.push_back(MarkerWorldPlanar(body, pose, i));
  return frame;
}

TEST(RigidBodyTest, FromDistancesReproducesTheDistancesAndConvention) {
  const RigidBody truth = SimulatedTruckBody();
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromDistances(truth.labels(), Distances(truth), &body, &error)) << error;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(body.distance_m(i, j), truth.distance_m(i, j), 1e-9);
  }
  EXPECT_NEAR(body.Centroid().norm(), 0.0, 1e-12);
  EXPECT_NEAR(body.BodyAngleRad(0, 1), 0.0, 1e-12);  // M1 -> M2 along +x
  EXPECT_GT(body.marker_body_m(2).y(), body.marker_body_m(0).y());
}

TEST(RigidBodyTest, FromDistancesRejectsBadMatrices) {
  RigidBody body;
  std::string error;
  Eigen::MatrixXd d(3, 3);
  d << 0, 0.1, 0.1, 0.1, 0, 0.5, 0.1, 0.5, 0;  // triangle inequality violated
  EXPECT_FALSE(RigidBody::FromDistances({"a", "b", "c"}, d, &body, &error));
  EXPECT_NE(error.find("triangle"), std::string::npos) << error;
  d << 0, 0.1, 0.1, 0.2, 0, 0.1, 0.1, 0.1, 0;  // not symmetric
  EXPECT_FALSE(RigidBody::FromDistances({"a", "b", "c"}, d, &body, &error));
  EXPECT_NE(error.find("(0, 1)"), std::string::npos) << error;
  EXPECT_FALSE(RigidBody::FromDistances({"a", "b"}, d, &body, &error));
  EXPECT_FALSE(RigidBody::FromLayout({"a", "a"}, {Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()}, &body,
                                     &error));
  EXPECT_NE(error.find("twice"), std::string::npos) << error;
}

TEST(RigidBodyTest, FitPlanarPoseIsExactWithTwoOrThreeMarkers) {
  const RigidBody body = SimulatedTruckBody();
  const PlanarPose pose{1.5, -0.7, 2.9};
  Frame frame = FrameFromPose(body, pose);
  PlanarPose fit;
  std::string error;
  ASSERT_TRUE(FitPlanarPose(body, frame, &fit, &error)) << error;
  EXPECT_NEAR(fit.x_m, pose.x_m, 1e-12);
  EXPECT_NEAR(fit.y_m, pose.y_m, 1e-12);
  EXPECT_NEAR(fit.yaw_rad, pose.yaw_rad, 1e-12);
  frame.marker_world_m[1].reset();
  ASSERT_TRUE(FitPlanarPose(body, frame, &fit, &error)) << error;
  EXPECT_NEAR(fit.x_m, pose.x_m, 1e-12);
  EXPECT_NEAR(fit.yaw_rad, pose.yaw_rad, 1e-12);
  EXPECT_NEAR(PlanarFitRmsM(body, frame, fit), 0.0, 1e-12);
  frame.marker_world_m[0].reset();
  EXPECT_FALSE(FitPlanarPose(body, frame, &fit, &error));
  EXPECT_NE(error.find("1 marker(s) seen"), std::string::npos) << error;
}

TEST(RigidBodyTest, WithOriginAtTheAffineBodyPoint) {
  const RigidBody body = SimulatedTruckBody();
  RigidBody moved;
  std::string error;
  ASSERT_TRUE(body.WithOriginAt(Eigen::Vector3d(1.0, 0.0, 0.0), &moved, &error)) << error;
  EXPECT_NEAR(moved.marker_body_m(0).norm(), 0.0, 1e-12);
  EXPECT_NEAR(moved.distance_m(1, 2), body.distance_m(1, 2), 1e-12);
  EXPECT_FALSE(body.WithOriginAt(Eigen::Vector3d(0.5, 0.0, 0.0), &moved, &error));
  EXPECT_NE(error.find("sum to 1"), std::string::npos) << error;
}

TEST(RigidBodyTest, CalibrateRecoversTheLayoutDespiteBadFrames) {
  TruckSimulatorOptions options;
  options.seed = 7;
  options.duration_s = 30.0;
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  // 3 % of the frames get M1 and M2 swapped (mislabelled).
  std::mt19937_64 rng(3);
  for (int f = 0; f < sim.markers.num_frames(); f += 33) {
    const Eigen::Vector3d m1 = sim.markers.Position(f, 0);
    sim.markers.SetPosition(f, 0, sim.markers.Position(f, 1));
    sim.markers.SetPosition(f, 1, m1);
  }
  RigidBody body;
  ASSERT_TRUE(RigidBody::Calibrate(sim.markers, RigidBodyCalibrationOptions(), &body, &error)) << error;
  // Same layout as the truth (same handedness, x along the heading) within 1 mm.
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((body.marker_body_m(i) - sim.body.marker_body_m(i)).norm(), 0.0, 1e-3) << "marker " << i;
  }
}

TEST(RigidBodyTest, CalibrateNeedsCompleteFrames) {
  Recording recording({"b:1", "b:2"}, 100.0);
  for (int f = 0; f < 5; ++f) recording.AddFrame(0.01 * f);
  RigidBody body;
  std::string error;
  EXPECT_FALSE(RigidBody::Calibrate(recording, RigidBodyCalibrationOptions(), &body, &error));
  EXPECT_NE(error.find("only 0 of 5 frames"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
