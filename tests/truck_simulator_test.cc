#include "mocap/sim/truck_simulator.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "mocap/app/truth_csv.h"

namespace mocap {
namespace {

int HiddenSamples(const Recording& r, int marker) {
  int hidden = 0;
  for (int f = 0; f < r.num_frames(); ++f) hidden += r.IsSeen(f, marker) ? 0 : 1;
  return hidden;
}

TEST(TruckSimulatorTest, SameSeedSameOutputAndCasesShareTheDrive) {
  TruckSimulatorOptions options;
  options.seed = 5;
  options.path = DrivePath::kRandom;
  TruckSimulation a, b, c;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &a, &error)) << error;
  ASSERT_TRUE(SimulateTruck(options, &b, &error)) << error;
  ASSERT_TRUE(OcclusionCase(4, &options.occlusions, &error));
  ASSERT_TRUE(SimulateTruck(options, &c, &error)) << error;
  ASSERT_EQ(a.markers.num_frames(), 6001);
  for (int f = 0; f < a.markers.num_frames(); f += 97) {
    EXPECT_EQ(a.markers.Position(f, 1), b.markers.Position(f, 1));
    EXPECT_EQ(a.T_world_body[f].x_m, c.T_world_body[f].x_m);
  }
  options.seed = 6;
  TruckSimulation d;
  ASSERT_TRUE(SimulateTruck(options, &d, &error)) << error;
  EXPECT_NE(a.T_world_body.back().x_m, d.T_world_body.back().x_m);
}

TEST(TruckSimulatorTest, TheSevenCasesHideTheirMarkers) {
  // Hidden capture frames per marker (10 frames per 10 Hz tick).
  const int expected[8][3] = {{0, 0, 0},       {0, 0, 0},       {500, 0, 0},     {1000, 0, 0},
                              {1500, 1500, 1500}, {600, 0, 0}, {600, 600, 0}, {600, 600, 600}};
  for (int n = 1; n <= 7; ++n) {
    TruckSimulatorOptions options;
    std::string error;
    ASSERT_TRUE(OcclusionCase(n, &options.occlusions, &error));
    TruckSimulation sim;
    ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
    for (int m = 0; m < 3; ++m) EXPECT_EQ(HiddenSamples(sim.markers, m), expected[n][m]) << "case " << n;
    EXPECT_GE(options.duration_s, MinimumDurationS(options.occlusions, 10.0));
  }
  std::vector<OcclusionSpec> specs;
  std::string error;
  EXPECT_FALSE(OcclusionCase(8, &specs, &error));
  // Case 5: the first occlusion starts at tick 100 = frame 1000.
  TruckSimulatorOptions options;
  ASSERT_TRUE(OcclusionCase(5, &options.occlusions, &error));
  TruckSimulation sim;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  EXPECT_TRUE(sim.markers.IsSeen(999, 0));
  EXPECT_FALSE(sim.markers.IsSeen(1000, 0));
  EXPECT_FALSE(sim.markers.IsSeen(1199, 0));
  EXPECT_TRUE(sim.markers.IsSeen(1200, 0));
  EXPECT_FALSE(sim.markers.IsSeen(2000, 0));
}

TEST(TruckSimulatorTest, OcclusionSpecParsing) {
  std::vector<OcclusionSpec> specs;
  std::string error;
  ASSERT_TRUE(ParseOcclusionSpecs("1+3:100:20:3:100;all:400:5", 3, &specs, &error)) << error;
  ASSERT_EQ(specs.size(), 2u);
  EXPECT_EQ(specs[0].markers, (std::vector<int>{0, 2}));
  EXPECT_EQ(specs[0].repeats, 3);
  EXPECT_EQ(specs[0].spacing_ticks, 100);
  EXPECT_EQ(specs[1].markers.size(), 3u);
  EXPECT_NEAR(MinimumDurationS(specs, 10.0), 50.5, 1e-9);  // tick 405 + 10 s
  EXPECT_FALSE(ParseOcclusionSpecs("4:100:20", 3, &specs, &error));
  EXPECT_NE(error.find("marker '4'"), std::string::npos) << error;
  EXPECT_FALSE(ParseOcclusionSpecs("1:100", 3, &specs, &error));
  EXPECT_FALSE(ParseOcclusionSpecs("1:100:20:3:10", 3, &specs, &error));
  EXPECT_NE(error.find("SPACING"), std::string::npos) << error;
  TruckSimulatorOptions options;
  ASSERT_TRUE(ParseOcclusionSpecs("1:500:150", 3, &options.occlusions, &error));
  TruckSimulation sim;
  EXPECT_FALSE(SimulateTruck(options, &sim, &error));  // 60 s < 65 + 10 s recovery
  EXPECT_NE(error.find("too short"), std::string::npos) << error;
}

TEST(TruckSimulatorTest, MarkersFollowTheTruthWithTheSetNoise) {
  TruckSimulatorOptions options;
  options.marker_noise_m = 0.002;
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  double sum2 = 0.0;
  int n = 0;
  for (int f = 0; f < sim.markers.num_frames(); ++f) {
    for (int m = 0; m < 3; ++m) {
      const Eigen::Vector3d truth = MarkerWorldPlanar(sim.body, sim.T_world_body[f], m);
      EXPECT_LT((truth - sim.marker_world_true_m[f][m]).norm(), 1e-9);
      sum2 += (sim.markers.Position(f, m) - truth).head<2>().squaredNorm();
      n += 2;
    }
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.002, 0.0001);
  EXPECT_TRUE(sim.markers.planar);
  ASSERT_TRUE(sim.markers.controls(10).has_value());
  EXPECT_DOUBLE_EQ(sim.markers.controls(10)->u_throttle, 79.0);
  // Circle: radius about v / w = 0.97 m at a steady 0.21 m/s.
  EXPECT_NEAR(sim.speed_mps[3000], 0.21, 0.01);
  EXPECT_NEAR(sim.speed_mps[3000] / sim.yaw_rate_radps[3000], 0.97, 0.1);
}

TEST(TruckSimulatorTest, ThrottleStepReachesTheTruckAfterTheTransportDelay) {
  TruckSimulatorOptions options;
  options.path = DrivePath::kCalibration;
  options.seed = 2;
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  // Find the first throttle change (at a 10 Hz tick) and check the speed is
  // still settled 0.39 s later and moving after 0.5 s.
  int change = -1;
  for (int f = 1; f < sim.markers.num_frames() && change < 0; ++f) {
    if (sim.markers.controls(f)->u_throttle != sim.markers.controls(f - 1)->u_throttle) change = f;
  }
  ASSERT_GT(change, 0);
  EXPECT_EQ(change % 10, 0);
  EXPECT_NEAR(sim.speed_mps[change + 39], sim.speed_mps[change - 1], 1e-9);
  EXPECT_GT(std::abs(sim.speed_mps[change + 60] - sim.speed_mps[change - 1]), 0.005);
}

// The first throttle change of the seed-2 calibration drive (a 10 Hz tick).
int FirstThrottleChange(const TruckSimulation& sim) {
  for (int f = 1; f < sim.markers.num_frames(); ++f) {
    if (sim.markers.controls(f)->u_throttle != sim.markers.controls(f - 1)->u_throttle) return f;
  }
  return -1;
}

TEST(TruckSimulatorTest, FractionalDelayIsNotRoundedToTicks) {
  TruckSimulatorOptions options;
  options.path = DrivePath::kCalibration;
  options.seed = 2;
  options.throttle_delay_s = 0.37;  // 37 capture frames, 3.7 ticks
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  const int change = FirstThrottleChange(sim);
  ASSERT_GT(change, 0);
  // The new command acts from t_change + 0.37 s: the frame 0.38 s after the
  // change is the first one integrated with it.
  EXPECT_NEAR(sim.speed_mps[change + 37], sim.speed_mps[change - 1], 1e-12);
  EXPECT_GT(std::abs(sim.speed_mps[change + 38] - sim.speed_mps[change - 1]), 1e-5);
  // A 0.4 s delay (the default) still holds the old speed there.
  options.throttle_delay_s = 0.4;
  TruckSimulation whole;
  ASSERT_TRUE(SimulateTruck(options, &whole, &error)) << error;
  EXPECT_NEAR(whole.speed_mps[change + 38], sim.speed_mps[change - 1], 1e-12);
  EXPECT_GT(std::abs(whole.speed_mps[change + 41] - whole.speed_mps[change - 1]), 1e-5);
}

TEST(TruckSimulatorTest, DelaysMustBeWholeCapturePeriods) {
  TruckSimulatorOptions options;
  std::string error;
  options.steering_delay_s = 0.235;  // 23.5 frames at 100 Hz
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("steering_delay_s"), std::string::npos) << error;
  EXPECT_NE(error.find("whole number of capture"), std::string::npos) << error;
  options.steering_delay_s = 0.23;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.throttle_delay_s = -0.1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("throttle_delay_s"), std::string::npos) << error;
}

// Per-axis marker errors of a simulation against its noise-free markers.
std::vector<double> MarkerErrorsM(const TruckSimulation& sim) {
  std::vector<double> errors;
  for (int f = 0; f < sim.markers.num_frames(); ++f) {
    for (int m = 0; m < 3; ++m) {
      const Eigen::Vector3d e = sim.markers.Position(f, m) - sim.marker_world_true_m[f][m];
      errors.push_back(e.x());
      errors.push_back(e.y());
    }
  }
  return errors;
}

TEST(TruckSimulatorTest, HeavierTailedNoiseMix) {
  TruckSimulatorOptions options;
  options.marker_outlier_noise_m = 0.01;
  std::string error;
  TruckSimulation plain, zero_fraction, mixed;
  ASSERT_TRUE(SimulateTruck(TruckSimulatorOptions(), &plain, &error)) << error;
  // A fraction of 0 draws nothing from the outlier stream: the default output.
  ASSERT_TRUE(SimulateTruck(options, &zero_fraction, &error)) << error;
  EXPECT_EQ(MarkerErrorsM(plain), MarkerErrorsM(zero_fraction));
  options.marker_outlier_fraction = 0.1;
  ASSERT_TRUE(SimulateTruck(options, &mixed, &error)) << error;
  const std::vector<double> errors = MarkerErrorsM(mixed);
  double sum2 = 0.0;
  int beyond_5mm = 0;
  for (double e : errors) {
    sum2 += e * e;
    beyond_5mm += std::abs(e) > 0.005 ? 1 : 0;
  }
  // Variance 0.9 (1 mm)^2 + 0.1 (10 mm)^2 = (3.30 mm)^2; P(|e| > 5 mm) =
  // 0.1 P(|N(0, 10 mm)| > 5 mm) = 0.0617 (a 1 mm Gaussian: 6e-7). 36006 samples.
  EXPECT_NEAR(std::sqrt(sum2 / errors.size()), 0.00330, 0.00015);
  EXPECT_NEAR(static_cast<double>(beyond_5mm) / errors.size(), 0.0617, 0.006);
  options.marker_outlier_fraction = 1.5;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("marker_outlier_fraction"), std::string::npos) << error;
}

TEST(TruckSimulatorTest, MarkerCentroidOffTheRearAxle) {
  TruckSimulatorOptions options;
  options.marker_centroid_x_m = 0.03;
  options.marker_centroid_y_m = -0.02;
  TruckSimulation sim, above;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  ASSERT_TRUE(SimulateTruck(TruckSimulatorOptions(), &above, &error)) << error;
  EXPECT_LT((sim.body.Centroid() - Eigen::Vector3d(0.03, -0.02, 0.0)).norm(), 1e-12);
  EXPECT_LT(above.body.Centroid().norm(), 1e-12);
  // Same drive (the truth is the axle), the markers moved by the offset.
  const Eigen::Vector3d offset_body_m(0.03, -0.02, 0.0);
  for (int f = 0; f < sim.markers.num_frames(); f += 101) {
    EXPECT_EQ(sim.T_world_body[f].x_m, above.T_world_body[f].x_m);
    const PlanarPose centroid = PoseOfBodyPoint(sim.T_world_body[f], offset_body_m);
    const Eigen::Vector3d true_centroid =
        (sim.marker_world_true_m[f][0] + sim.marker_world_true_m[f][1] + sim.marker_world_true_m[f][2]) / 3.0;
    EXPECT_NEAR(centroid.x_m, true_centroid.x(), 1e-12);
    EXPECT_NEAR(centroid.y_m, true_centroid.y(), 1e-12);
  }
  // While turning, the centroid 3 cm ahead of the axle slides sideways at
  // w * 0.03 m (the axle's velocity is along the heading, up to the slip).
  double lateral_difference_mps = 0.0, expected_mps = 0.0;
  int n = 0;
  for (int f = 1000; f < 5000; ++f) {
    const PlanarPose& a0 = sim.T_world_body[f];
    const PlanarPose& a1 = sim.T_world_body[f + 1];
    const PlanarPose c0 = PoseOfBodyPoint(a0, offset_body_m), c1 = PoseOfBodyPoint(a1, offset_body_m);
    const double dt_s = 0.01;
    const double left_x = -std::sin(a0.yaw_rad), left_y = std::cos(a0.yaw_rad);
    const double axle_lateral = ((a1.x_m - a0.x_m) * left_x + (a1.y_m - a0.y_m) * left_y) / dt_s;
    const double centroid_lateral = ((c1.x_m - c0.x_m) * left_x + (c1.y_m - c0.y_m) * left_y) / dt_s;
    lateral_difference_mps += centroid_lateral - axle_lateral;
    expected_mps += sim.yaw_rate_radps[f] * 0.03;
    ++n;
  }
  EXPECT_GT(expected_mps / n, 0.005);  // the circle turns at about 0.22 rad/s
  EXPECT_NEAR(lateral_difference_mps / n, expected_mps / n, 1e-4);
  options.marker_centroid_x_m = 2.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("centroid"), std::string::npos) << error;
}

TEST(TruckSimulatorTest, WritesTheTruthCsv) {
  TruckSimulatorOptions options;
  options.duration_s = 1.0;
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  const std::string path = ::testing::TempDir() + "/truth_test.csv";
  ASSERT_TRUE(WriteTruthCsv(sim, path, &error)) << error;
  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header, "time_s,x_m,y_m,yaw_rad,truck:M1_x_m,truck:M1_y_m,truck:M2_x_m,truck:M2_y_m,"
                    "truck:M3_x_m,truck:M3_y_m");
  int rows = 0;
  for (std::string line; std::getline(in, line);) ++rows;
  EXPECT_EQ(rows, sim.markers.num_frames());
  EXPECT_FALSE(WriteTruthCsv(sim, "/nonexistent_dir/truth.csv", &error));
}

}  // namespace
}  // namespace mocap
