// The options that EstimatorConfig shares between modes and models take effect
// for every estimator they apply to (ekf and window, truck, unicycle and
// constant_velocity_3d), and an option that does not apply is refused.
#include "mocap/estimation/estimator_factory.h"

#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace {

enum class TestModel { kTruck, kUnicycle, kSpatial };

struct Combination {
  std::string mode;
  TestModel model;
};

std::string Name(const Combination& c) {
  const char* model = c.model == TestModel::kTruck      ? "truck"
                      : c.model == TestModel::kUnicycle ? "unicycle"
                                                        : "constant_velocity_3d";
  return c.mode + "/" + model;
}

const std::vector<Combination>& AllCombinations() {
  static const std::vector<Combination> all = {
      {"ekf", TestModel::kTruck},    {"ekf", TestModel::kUnicycle},    {"ekf", TestModel::kSpatial},
      {"window", TestModel::kTruck}, {"window", TestModel::kUnicycle}, {"window", TestModel::kSpatial},
  };
  return all;
}

RigidBody Body(TestModel model) {
  std::vector<Eigen::Vector3d> layout;
  if (model == TestModel::kSpatial) {
    layout = {{0.1, 0.0, 0.0}, {0.0, 0.1, 0.0}, {0.0, 0.0, 0.1}, {-0.05, -0.05, 0.02}};
  } else {
    layout = {{0.1, 0.0, 0.0}, {0.0, 0.08, 0.0}, {-0.07, -0.03, 0.0}};
  }
  std::vector<std::string> labels;
  for (size_t i = 0; i < layout.size(); ++i) labels.push_back("b:M" + std::to_string(i + 1));
  RigidBody body;
  std::string error;
  EXPECT_TRUE(RigidBody::FromLayout(labels, layout, &body, &error)) << error;
  return body;
}

EstimatorConfig Config(const Combination& c) {
  EstimatorConfig config;
  config.mode = c.mode;
  config.spatial = c.model == TestModel::kSpatial;
  config.model.kind = c.model == TestModel::kTruck ? ProcessModelKind::kTruck
                                                   : ProcessModelKind::kUnicycle;
  // A truck that stands still without commands: v = h u + 0, w = k u + 0.
  config.model.truck.actuator.throttle_gain_mps_per_unit = 1.0;
  config.model.truck.actuator.steering_gain_radps_per_unit = 1.0;
  config.window.max_solve_ms = 1000.0;  // the tests check behaviour, not the load
  config.window_3d.max_solve_ms = 1000.0;
  return config;
}

// A body at rest at its layout (identity pose), every marker seen, with
// `offset_m` added to marker 0 (a marker that does not fit the layout).
Frame RestingFrame(const RigidBody& body, int index, double time_s, double offset_m = 0.0) {
  Frame frame;
  frame.frame_index = index;
  frame.time_s = time_s;
  for (int i = 0; i < body.num_markers(); ++i) {
    frame.marker_world_m.push_back(body.marker_body_m(i));
  }
  (*frame.marker_world_m[0]).x() += offset_m;
  return frame;
}

// 2 s of 10 Hz ticks with every marker seen, then `unseen_ticks` ticks without
// a frame; the last estimate.
Estimate RunThenLose(Estimator* estimator, const RigidBody& body, int unseen_ticks) {
  Estimate last;
  int tick = 0;
  for (; tick < 20; ++tick) {
    const double t = 0.1 * (tick + 1);
    last = estimator->Update({RestingFrame(body, tick, t)}, t);
  }
  for (int k = 0; k < unseen_ticks; ++k, ++tick) last = estimator->Update({}, 0.1 * (tick + 1));
  return last;
}

TEST(EstimatorFactoryTest, LostTimeoutReachesEveryModel) {
  for (const Combination& c : AllCombinations()) {
    SCOPED_TRACE(Name(c));
    const RigidBody body = Body(c.model);
    std::string error;
    EstimatorConfig config = Config(c);
    std::unique_ptr<Estimator> default_timeout = CreateEstimator(config, body, &error);
    ASSERT_NE(default_timeout, nullptr) << error;
    config.lost_timeout_s = 0.3;
    std::unique_ptr<Estimator> short_timeout = CreateEstimator(config, body, &error);
    ASSERT_NE(short_timeout, nullptr) << error;
    // 0.5 s without a marker: lost after 0.3 s, only predicted under the default 5 s.
    EXPECT_EQ(RunThenLose(short_timeout.get(), body, 5).status, EstimateStatus::kLost);
    EXPECT_EQ(RunThenLose(default_timeout.get(), body, 5).status, EstimateStatus::kPredicted);
  }
}

TEST(EstimatorFactoryTest, MarkerNoiseReachesEveryModel) {
  for (const Combination& c : AllCombinations()) {
    SCOPED_TRACE(Name(c));
    const RigidBody body = Body(c.model);
    std::string error;
    EstimatorConfig config = Config(c);
    config.marker_noise_stddev_m = 0.001;
    std::unique_ptr<Estimator> fine = CreateEstimator(config, body, &error);
    ASSERT_NE(fine, nullptr) << error;
    config.marker_noise_stddev_m = 0.01;
    std::unique_ptr<Estimator> coarse = CreateEstimator(config, body, &error);
    ASSERT_NE(coarse, nullptr) << error;
    const Estimate a = RunThenLose(fine.get(), body, 0);
    const Estimate b = RunThenLose(coarse.get(), body, 0);
    ASSERT_TRUE(a.covariance_valid && b.covariance_valid);
    // Ten times the noise: the position variance of a body held by its
    // markers grows (by up to 100; the process noise and the priors bound it).
    EXPECT_GT(b.pose_covariance(0, 0), 4.0 * a.pose_covariance(0, 0));
  }
}

// The gate of both modes (the window's: WindowOptions::use_gate, the same
// chi-square meaning as the EKF's) reaches every model.
TEST(EstimatorFactoryTest, GateReachesEveryEstimator) {
  for (const Combination& c : AllCombinations()) {
    SCOPED_TRACE(Name(c));
    const RigidBody body = Body(c.model);
    std::string error;
    EstimatorConfig config = Config(c);
    config.gate_chi2 = 1e4;  // wide: a 2 cm misfit passes
    std::unique_ptr<Estimator> wide = CreateEstimator(config, body, &error);
    ASSERT_NE(wide, nullptr) << error;
    // Narrow: the innovation covariance is dominated by the process noise of a
    // tick (the truck: 0.05 m/sqrt(s) along the heading), so 2 cm reads about 1.
    config.gate_chi2 = 1e-3;
    std::unique_ptr<Estimator> narrow = CreateEstimator(config, body, &error);
    ASSERT_NE(narrow, nullptr) << error;
    int rejected_wide = 0, rejected_narrow = 0;
    for (int tick = 0; tick < 20; ++tick) {
      const double t = 0.1 * (tick + 1);
      // Marker 0 off by 2 cm from tick 10: too far from the others for the
      // spatial EKF's re-anchoring (a rigid fit within 3 mm RMS) to take it.
      const double offset_m = tick >= 10 ? 0.02 : 0.0;
      rejected_wide += wide->Update({RestingFrame(body, tick, t, offset_m)}, t).markers_rejected;
      rejected_narrow += narrow->Update({RestingFrame(body, tick, t, offset_m)}, t).markers_rejected;
    }
    EXPECT_EQ(rejected_wide, 0);
    EXPECT_GT(rejected_narrow, 0);
  }
  EstimatorConfig bad = Config({"ekf", TestModel::kSpatial});
  bad.gate_chi2 = -1.0;
  std::string error;
  EXPECT_EQ(CreateEstimator(bad, Body(TestModel::kSpatial), &error), nullptr);
  EXPECT_NE(error.find("gate_chi2"), std::string::npos) << error;
  bad.gate_chi2.reset();
  bad.lost_timeout_s = 0.0;
  EXPECT_EQ(CreateEstimator(bad, Body(TestModel::kSpatial), &error), nullptr);
  EXPECT_NE(error.find("lost_timeout_s"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap

namespace mocap {
namespace {

// A truck whose commands never arrived is predicted at rest by both modes
// alike: the actuator's offsets (here 0.2 m/s and 0.3 rad/s, as a fit may
// give) are not applied to commands nobody sent.
TEST(EstimatorFactoryTest, TruckWithoutCommandsIsPredictedAtRestInBothModes) {
  std::vector<Eigen::Vector3d> positions;
  for (const std::string mode : {"ekf", "window"}) {
    SCOPED_TRACE(mode);
    const RigidBody body = Body(TestModel::kTruck);
    EstimatorConfig config = Config({mode, TestModel::kTruck});
    config.model.truck.actuator.throttle_offset_mps = 0.2;
    config.model.truck.actuator.steering_offset_radps = 0.3;
    std::string error;
    std::unique_ptr<Estimator> estimator = CreateEstimator(config, body, &error);
    ASSERT_NE(estimator, nullptr) << error;
    const Estimate e = RunThenLose(estimator.get(), body, 10);  // 1 s without markers
    EXPECT_EQ(e.status, EstimateStatus::kPredicted);
    EXPECT_LT(e.position_world_m.head<2>().norm(), 1e-3) << e.position_world_m.transpose();
    EXPECT_LT(std::abs(e.yaw_rad), 1e-3);
    EXPECT_LT(e.velocity_world_mps.norm(), 1e-9);
    positions.push_back(e.position_world_m);
  }
  EXPECT_LT((positions[0] - positions[1]).norm(), 1e-3);
}

}  // namespace
}  // namespace mocap
