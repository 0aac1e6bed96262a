// Tests of RigidBody: layouts from distances, the planar pose fit (against the
// atan2 closed form), calibration from complete and partially seen frames.
#include "mocap/model/rigid_body.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "atan2_fit_oracle.h"
#include "layout_test_util.h"
#include "mocap/model/rigid_fit.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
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

// The atan2 oracle on the markers seen in a frame.
PlanarPose Atan2Fit(const RigidBody& body, const Frame& frame) {
  std::vector<Eigen::Vector2d> from, to;
  for (int i = 0; i < body.num_markers(); ++i) {
    if (!frame.marker_world_m[i]) continue;
    from.push_back(body.marker_body_m(i).head<2>());
    to.push_back(frame.marker_world_m[i]->head<2>());
  }
  const testing_util::Atan2Fit fit = testing_util::Atan2PlanarFit(from, to);
  return PlanarPose{fit.t_to_from_m.x(), fit.t_to_from_m.y(), fit.yaw_rad};
}

TEST(RigidBodyTest, FitPlanarPoseIsTheAtan2FitOnNoisyFrames) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"p:1", "p:2", "p:3", "p:4"},
                                    {{0.15, 0.02, 0.1}, {-0.1, 0.08, 0.2}, {-0.08, -0.09, 0.0}, {0.03, -0.01, 0.1}},
                                    &body, &error)) << error;
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> yaw(-3.1, 3.1), xy(-5.0, 5.0);
  std::normal_distribution<double> noise(0.0, 0.005);
  for (int trial = 0; trial < 100; ++trial) {
    Frame frame = FrameFromPose(body, PlanarPose{xy(rng), xy(rng), yaw(rng)});
    for (auto& marker : frame.marker_world_m) *marker += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    for (int hidden = 0; hidden < trial % 3; ++hidden) frame.marker_world_m[(trial + hidden) % 4].reset();
    PlanarPose fit;
    ASSERT_TRUE(FitPlanarPose(body, frame, &fit, &error)) << error;
    const PlanarPose expected = Atan2Fit(body, frame);
    EXPECT_NEAR(std::remainder(fit.yaw_rad - expected.yaw_rad, 2.0 * M_PI), 0.0, 1e-12) << trial;
    EXPECT_NEAR(fit.x_m, expected.x_m, 1e-12) << trial;
    EXPECT_NEAR(fit.y_m, expected.y_m, 1e-12) << trial;
  }
}

TEST(RigidBodyTest, FitPlanarPoseRefusesBadFramesWithAnError) {
  RigidBody stacked;  // two markers one above the other: no heading in the plane
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"}, {{0.1, 0.2, 0.0}, {0.1, 0.2, 0.3}, {0.3, 0.2, 0.0}},
                                    &stacked, &error)) << error;
  Frame frame = FrameFromPose(stacked, PlanarPose{1.0, 2.0, 0.5});
  frame.frame_index = 12;
  frame.marker_world_m[2].reset();
  PlanarPose fit;
  EXPECT_FALSE(FitPlanarPose(stacked, frame, &fit, &error));
  EXPECT_EQ(error, "frame 12: the seen markers coincide in the body layout; no heading");
  // A non-finite position counts as not seen (no NaN pose, no crash).
  frame = FrameFromPose(stacked, PlanarPose{1.0, 2.0, 0.5});
  frame.frame_index = 13;
  frame.marker_world_m[0] = Eigen::Vector3d(std::nan(""), 0.0, 0.0);
  ASSERT_TRUE(FitPlanarPose(stacked, frame, &fit, &error)) << error;
  EXPECT_NEAR(fit.yaw_rad, 0.5, 1e-12);
  frame.marker_world_m[2].reset();
  EXPECT_FALSE(FitPlanarPose(stacked, frame, &fit, &error));
  EXPECT_EQ(error, "frame 13: 1 marker(s) seen, a planar pose needs at least 2");
  frame.marker_world_m.pop_back();
  EXPECT_FALSE(FitPlanarPose(stacked, frame, &fit, &error));
  EXPECT_EQ(error, "frame 13 has 2 markers, the body 3");
}

TEST(RigidBodyTest, WithOriginAtTheAffineBodyPoint) {
  const RigidBody body = SimulatedTruckBody();
  RigidBody moved;
  std::string error;
  ASSERT_TRUE(body.WithOriginAt(Eigen::Vector3d(1.0, 0.0, 0.0), /*planar=*/true, &moved, &error)) << error;
  // Planar: the origin under M1 on the ground plane, M1 keeps its height.
  EXPECT_NEAR(moved.marker_body_m(0).head<2>().norm(), 0.0, 1e-12);
  EXPECT_EQ(moved.marker_body_m(0).z(), body.marker_body_m(0).z());
  EXPECT_NEAR(moved.distance_m(1, 2), body.distance_m(1, 2), 1e-12);
  // Spatial: the origin is P itself, also in height.
  RigidBody spatial;
  const std::vector<Eigen::Vector3d> layout = {{0.1, 0.0, 0.02}, {-0.05, 0.08, -0.01}, {-0.05, -0.08, 0.04}};
  ASSERT_TRUE(RigidBody::FromLayout({"A", "B", "C"}, layout, &spatial, &error)) << error;
  const Eigen::Vector3d weights(0.5, 0.25, 0.25);
  ASSERT_TRUE(spatial.WithOriginAt(weights, /*planar=*/false, &moved, &error)) << error;
  const Eigen::Vector3d p = 0.5 * layout[0] + 0.25 * layout[1] + 0.25 * layout[2];
  for (int i = 0; i < 3; ++i) EXPECT_NEAR((moved.marker_body_m(i) - (layout[i] - p)).norm(), 0.0, 1e-15);
  EXPECT_FALSE(body.WithOriginAt(Eigen::Vector3d(0.5, 0.0, 0.0), true, &moved, &error));
  EXPECT_NE(error.find("sum to 1"), std::string::npos) << error;
}

TEST(RigidBodyTest, ParseOriginWeights) {
  Eigen::VectorXd weights;
  std::string error;
  ASSERT_TRUE(ParseOriginWeights("0.2,0.3,0.5", 3, &weights, &error)) << error;
  EXPECT_EQ(weights, Eigen::Vector3d(0.2, 0.3, 0.5));
  ASSERT_TRUE(ParseOriginWeights("", 3, &weights, &error)) << error;
  EXPECT_NEAR((weights - Eigen::Vector3d::Constant(1.0 / 3.0)).norm(), 0.0, 1e-15);
  // Decimal rounding is accepted and scaled to sum to exactly 1 (WithOriginAt).
  ASSERT_TRUE(ParseOriginWeights("0.3333333,0.3333333,0.3333334", 3, &weights, &error)) << error;
  RigidBody moved;
  EXPECT_TRUE(SimulatedTruckBody().WithOriginAt(weights, true, &moved, &error)) << error;
  ASSERT_TRUE(ParseOriginWeights("1.5,-0.25,-0.25", 3, &weights, &error)) << error;  // affine, outside
  EXPECT_FALSE(ParseOriginWeights("0.5,0.5", 3, &weights, &error));
  EXPECT_NE(error.find("2 weights for a body of 3 markers"), std::string::npos) << error;
  EXPECT_FALSE(ParseOriginWeights("0.5,0.6,0.1", 3, &weights, &error));
  EXPECT_NE(error.find("must sum to 1"), std::string::npos) << error;
  EXPECT_FALSE(ParseOriginWeights("0.5,x,0.5", 3, &weights, &error));
  EXPECT_NE(error.find("item 2 'x' is not a finite number"), std::string::npos) << error;
  EXPECT_FALSE(ParseOriginWeights("0.5,,0.5", 3, &weights, &error));
  EXPECT_FALSE(ParseOriginWeights("nan,0.5,0.5", 3, &weights, &error));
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

// Bound on a calibrated distance error from the noise: each marker's body
// position is a mean over n_seen frames of (measurement noise + pose-fit
// error), each at most stddev per axis, so its error is at most
// stddev sqrt(2 / n_seen) per axis; a distance error is the difference of two
// such errors along the pair's direction: stddev * 2 / sqrt(n_seen). Four
// of those standard deviations (for every pair: the maximum over up to 28).
double DistanceBoundM(double stddev_m, int n_seen) { return 4.0 * stddev_m * 2.0 / std::sqrt(n_seen); }

SimulatedBody3d Simulate3d(int num_markers, uint64_t seed, double duration_s) {
  RigidBodySimulator3dOptions options;
  options.seed = seed;
  options.num_markers = num_markers;
  options.duration_s = duration_s;
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

TEST(RigidBodyTest, CalibrateFromPartialFrames3d) {
  // No frame has every marker: frame f hides marker f % 5.
  SimulatedBody3d sim = Simulate3d(5, 11, 6.0);
  const int frames = sim.recording.num_frames();
  for (int f = 0; f < frames; ++f) sim.recording.SetMissing(f, f % 5);
  RigidBodyCalibrationOptions options;
  options.planar = false;
  options.align_x_with_motion = false;
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::Calibrate(sim.recording, options, &body, &error)) << error;
  const double bound_m = DistanceBoundM(0.0005, frames * 4 / 5);
  EXPECT_LT(testing_util::MaxDistanceErrorM(body, sim.body), bound_m);
  EXPECT_NEAR(body.Centroid().norm(), 0.0, 1e-9);  // origin at the centroid
  // Off: the complete-frame path is required.
  options.allow_partial_frames = false;
  EXPECT_FALSE(RigidBody::Calibrate(sim.recording, options, &body, &error));
  EXPECT_NE(error.find("every marker seen"), std::string::npos) << error;
}

TEST(RigidBodyTest, PartialCalibrationKeepsTheHandednessOfTheBody) {
  SimulatedBody3d sim = Simulate3d(5, 12, 4.0);
  const int frames = sim.recording.num_frames();
  for (int f = 0; f < frames; ++f) sim.recording.SetMissing(f, (f / 7) % 5);
  RigidBodyCalibrationOptions options;
  options.planar = false;
  options.align_x_with_motion = false;
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::Calibrate(sim.recording, options, &body, &error)) << error;
  // A proper rigid motion takes the calibrated layout onto the true one (a
  // mirror image would leave centimetre residuals on this 0.1 m body).
  RigidFit3d fit;
  ASSERT_TRUE(FitRigidTransform(body.markers_body_m(), sim.body.markers_body_m(), {}, &fit));
  EXPECT_LT(fit.rms_residual_m, DistanceBoundM(0.0005, frames * 4 / 5));
}

TEST(RigidBodyTest, CalibrateFromPartialFramesPlanar) {
  // A planar four-marker body on the simulated truck's trajectory; frame f hides marker f % 4.
  TruckSimulatorOptions truck;
  truck.seed = 5;
  truck.duration_s = 20.0;
  TruckSimulation drive;
  std::string error;
  ASSERT_TRUE(SimulateTruck(truck, &drive, &error)) << error;
  RigidBody truth;
  ASSERT_TRUE(RigidBody::FromLayout({"p:1", "p:2", "p:3", "p:4"},
                                    {{0.15, 0.02, 0.1}, {-0.1, 0.08, 0.1}, {-0.08, -0.09, 0.1}, {0.03, -0.01, 0.1}},
                                    &truth, &error)) << error;
  truth = truth.WithOriginAtCentroid();
  constexpr double kNoiseM = 0.001;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, kNoiseM);
  Recording recording(truth.labels(), 100.0);
  for (size_t f = 0; f < drive.T_world_body.size(); ++f) {
    const int frame = recording.AddFrame(0.01 * f);
    for (int i = 0; i < 4; ++i) {
      if (i == frame % 4) continue;
      const Eigen::Vector3d p = MarkerWorldPlanar(truth, drive.T_world_body[f], i);
      recording.SetPosition(frame, i, p + Eigen::Vector3d(noise(rng), noise(rng), 0.0));
    }
  }
  RigidBody body;
  ASSERT_TRUE(RigidBody::Calibrate(recording, RigidBodyCalibrationOptions(), &body, &error)) << error;
  const double bound_m = DistanceBoundM(kNoiseM, recording.num_frames() * 3 / 4);
  EXPECT_LT(testing_util::MaxDistanceErrorM(body, truth), bound_m);
  // Same frame as the truth: origin at the centroid, +x along the heading (the
  // heading from motion is good to ~1e-2 rad, so allow 2 mm at a 0.15 m radius).
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR((body.marker_body_m(i) - truth.marker_body_m(i)).norm(), 0.0, 2e-3) << "marker " << i;
  }
}

TEST(RigidBodyTest, PartialCalibrationChainsFramesForPairsNeverSeenTogether) {
  // Frames see {M1..M4} or {M2..M5}: M1 and M5 are never together, but the
  // three markers both sets share fix their relative position.
  SimulatedBody3d sim = Simulate3d(5, 13, 4.0);
  for (int f = 0; f < sim.recording.num_frames(); ++f) sim.recording.SetMissing(f, f % 2 == 0 ? 0 : 4);
  RigidBodyCalibrationOptions options;
  options.planar = false;
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::Calibrate(sim.recording, options, &body, &error)) << error;
  EXPECT_NEAR(body.distance_m(0, 4), sim.body.distance_m(0, 4),
              DistanceBoundM(0.0005, sim.recording.num_frames() / 2));
  EXPECT_LT(testing_util::MaxDistanceErrorM(body, sim.body), DistanceBoundM(0.0005, sim.recording.num_frames() / 2));
}

TEST(RigidBodyTest, PartialCalibrationErrorsNameTheMarkers) {
  RigidBodyCalibrationOptions options;
  options.planar = false;
  RigidBody body;
  std::string error;
  {  // A marker never seen.
    SimulatedBody3d sim = Simulate3d(4, 14, 1.0);
    for (int f = 0; f < sim.recording.num_frames(); ++f) sim.recording.SetMissing(f, 2);
    EXPECT_FALSE(RigidBody::Calibrate(sim.recording, options, &body, &error));
    EXPECT_NE(error.find("marker 'Sim3d:M3' is never seen"), std::string::npos) << error;
  }
  {  // Two triads never seen together: {M1, M2, M3} and {M4, M5, M6}.
    SimulatedBody3d sim = Simulate3d(6, 15, 1.0);
    for (int f = 0; f < sim.recording.num_frames(); ++f) {
      for (int i = 0; i < 3; ++i) sim.recording.SetMissing(f, f % 2 == 0 ? i : i + 3);
    }
    EXPECT_FALSE(RigidBody::Calibrate(sim.recording, options, &body, &error));
    EXPECT_NE(error.find("never seen together"), std::string::npos) << error;
    EXPECT_NE(error.find("'Sim3d:M1' and 'Sim3d:M4'"), std::string::npos) << error;
  }
  {  // Sets sharing only two markers leave a rotation about their line free.
    SimulatedBody3d sim = Simulate3d(6, 16, 1.0);
    for (int f = 0; f < sim.recording.num_frames(); ++f) {
      for (int i : (f % 2 == 0 ? std::vector<int>{0, 1} : std::vector<int>{4, 5})) sim.recording.SetMissing(f, i);
    }
    EXPECT_FALSE(RigidBody::Calibrate(sim.recording, options, &body, &error));
    EXPECT_NE(error.find("never seen together"), std::string::npos) << error;
  }
  {  // The planar truck seen two markers at a time: the mirror image is not fixed.
    TruckSimulatorOptions truck;
    truck.duration_s = 5.0;
    TruckSimulation drive;
    ASSERT_TRUE(SimulateTruck(truck, &drive, &error)) << error;
    for (int f = 0; f < drive.markers.num_frames(); ++f) drive.markers.SetMissing(f, f % 3);
    EXPECT_FALSE(RigidBody::Calibrate(drive.markers, RigidBodyCalibrationOptions(), &body, &error));
    EXPECT_NE(error.find("mirror image"), std::string::npos) << error;
    EXPECT_NE(error.find("truck:M"), std::string::npos) << error;
  }
}

TEST(RigidBodyTest, CalibrationErrorsForTooFewOrCoincidentMarkers) {
  // A 3D layout needs 3 markers (a spatial rigid fit needs 3 points).
  Recording two({"b:1", "b:2"}, 100.0);
  for (int f = 0; f < 20; ++f) {
    two.AddFrame(0.01 * f);
    two.SetPosition(f, 0, Eigen::Vector3d(0.01 * f, 0.0, 0.0));
    two.SetPosition(f, 1, Eigen::Vector3d(0.01 * f, 0.1, 0.0));
  }
  RigidBodyCalibrationOptions spatial;
  spatial.planar = false;
  spatial.align_x_with_motion = false;
  RigidBody body;
  std::string error;
  EXPECT_FALSE(RigidBody::Calibrate(two, spatial, &body, &error));
  EXPECT_EQ(error, "rigid body calibration: a 3D layout needs at least 3 markers, the recording has 2");
  ASSERT_TRUE(RigidBody::Calibrate(two, RigidBodyCalibrationOptions(), &body, &error)) << error;  // planar
  EXPECT_NEAR(body.distance_m(0, 1), 0.1, 1e-12);
  // Markers reported in one place in every frame: an error, not a crash.
  for (const bool planar : {true, false}) {
    Recording same({"c:1", "c:2", "c:3"}, 100.0);
    for (int f = 0; f < 20; ++f) {
      same.AddFrame(0.01 * f);
      for (int m = 0; m < 3; ++m) same.SetPosition(f, m, Eigen::Vector3d(0.01 * f, 0.2, 0.3));
    }
    RigidBodyCalibrationOptions options;
    options.planar = planar;
    EXPECT_FALSE(RigidBody::Calibrate(same, options, &body, &error)) << planar;
    EXPECT_NE(error.find("20 frames have their seen markers in one place"), std::string::npos) << error;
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
