#include "cost_functions/planar_process_factors.h"

#include <cmath>
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "cost_functions/planar_pose_manifold.h"
#include "factor_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3d TruckSqrtInfo() {
  return SqrtInformationFromStddev<3>(Eigen::Vector3d(0.01, 0.005, 0.1));
}

TEST(PlanarPoseManifoldTest, PlusAndMinusWrapYaw) {
  const PlanarStateManifold manifold(3);
  const double x[3] = {1.0, 2.0, kPi - 0.05};
  const double delta[3] = {0.1, -0.2, 0.1};
  double y[3];
  ASSERT_TRUE(manifold.Plus(x, delta, y));
  EXPECT_NEAR(y[0], 1.1, 1e-15);
  EXPECT_NEAR(y[1], 1.8, 1e-15);
  EXPECT_NEAR(y[2], -kPi + 0.05, 1e-12);
  double back[3];
  ASSERT_TRUE(manifold.Minus(y, x, back));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(back[i], delta[i], 1e-12);
  double jacobian[9];
  ASSERT_TRUE(manifold.PlusJacobian(x, jacobian));
  EXPECT_EQ(jacobian[0], 1.0);
  EXPECT_EQ(jacobian[1], 0.0);
  EXPECT_EQ(jacobian[8], 1.0);
}

TEST(TruckProcessFactorTest, HandCheckedResidual) {
  // v = 0.01 * 10 + 0.1 = 0.2 m/s, w = 0 * 3 + 0.5 = 0.5 rad/s over 0.1 s.
  const double actuator[4] = {0.01, 0.1, 0.0, 0.5};
  const double pose_k[3] = {1.0, 2.0, 0.0};
  const double mid = 0.025;
  // pose_k1 is the prediction moved by +1 cm in world x (= along the heading at yaw 0).
  const double pose_k1[3] = {1.0 + 0.02 * std::cos(mid) + 0.01, 2.0 + 0.02 * std::sin(mid), 0.05};
  std::unique_ptr<ceres::CostFunction> cost(
      TruckProcessFactor::Create(10.0, 3.0, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {pose_k, pose_k1, actuator});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], -0.01 / 0.01, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(eval.residuals[2], 0.0, 1e-9);
  // d r_yaw / d n = dt / sigma_yaw = 0.1 / 0.1.
  EXPECT_NEAR(eval.J(2, 2, kActSteeringOffset, 4), 1.0, 1e-12);
  // d r_along / d m = dt * cos(mid - yaw_k) / sigma_along.
  EXPECT_NEAR(eval.J(2, 0, kActThrottleOffset, 4), 0.1 * std::cos(mid) / 0.01, 1e-9);
}

TEST(TruckProcessFactorTest, ErrorIsInBodyFrame) {
  // Heading +90 deg: a world +x error is across the heading (body -y).
  const double actuator[4] = {0.0, 0.0, 0.0, 0.0};  // standing still
  const double pose_k[3] = {0.0, 0.0, kPi / 2};
  const double pose_k1[3] = {-0.02, 0.0, kPi / 2};
  std::unique_ptr<ceres::CostFunction> cost(
      TruckProcessFactor::Create(0.0, 0.0, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {pose_k, pose_k1, actuator});
  ASSERT_TRUE(eval.ok);
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[1], -0.02 / 0.005, 1e-9);
}

TEST(TruckProcessFactorTest, GradientsIncludingYawWrapAndTinyDt) {
  const PlanarStateManifold manifold(3);
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold, nullptr};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const double actuator[4] = {0.03, -0.2, -0.02, 0.3};
  for (int trial = 0; trial < 20; ++trial) {
    const double pose_k[3] = {uniform(rng), uniform(rng), 3.0 * uniform(rng)};
    const double pose_k1[3] = {uniform(rng), uniform(rng), 3.0 * uniform(rng)};
    std::unique_ptr<ceres::CostFunction> cost(TruckProcessFactor::Create(
        80.0 + 10.0 * uniform(rng), 60.0 + 10 * uniform(rng), 0.1, TruckSqrtInfo()));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose_k, pose_k1, actuator}));
  }
  // Across the +-pi seam: pose_k1 is pose_k a little later, written on the other side.
  const double near_pi[3] = {0.5, -0.3, kPi - 1e-4};
  const double over_pi[3] = {0.51, -0.3, -kPi + 1e-3};
  std::unique_ptr<ceres::CostFunction> cost(
      TruckProcessFactor::Create(80.0, 60.0, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {near_pi, over_pi, actuator});
  ASSERT_TRUE(eval.ok);
  EXPECT_LT(std::abs(eval.residuals[2]), 0.5 / 0.1) << "yaw residual must be wrapped";
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {near_pi, over_pi, actuator}));
  // Tiny dt: the noise shrinks with sqrt(dt), the residual stays the pose difference.
  const double dt_s = 1e-9;
  const Eigen::Matrix3d tiny_info =
      SqrtInformationFromStddev<3>(Eigen::Vector3d(0.01, 0.005, 0.1) * std::sqrt(dt_s));
  std::unique_ptr<ceres::CostFunction> tiny(TruckProcessFactor::Create(80.0, 60.0, dt_s, tiny_info));
  const double same[3] = {0.5, -0.3, 0.2};
  const auto tiny_eval = EvaluateNanFilled(*tiny, {same, same, actuator});
  ASSERT_TRUE(tiny_eval.ok);
  ASSERT_TRUE(tiny_eval.AllFinite());
  // Standing at the same pose: the along-track residual is v dt / (sigma sqrt(dt)) -> 0.
  const double v_mps = 0.03 * 80.0 - 0.2;
  EXPECT_NEAR(tiny_eval.residuals[0], v_mps * std::sqrt(dt_s) / 0.01, 1e-9);
  EXPECT_NEAR(tiny_eval.residuals[1], 0.0, 1e-6);
  EXPECT_NEAR(tiny_eval.residuals[2], (-0.02 * 60.0 + 0.3) * std::sqrt(dt_s) / 0.1, 1e-9);
  // d r_yaw / d yaw_k1 = -1 / (sigma_yaw sqrt(dt)).
  EXPECT_NEAR(tiny_eval.J(1, 2, 2, 3), -1.0 / (0.1 * std::sqrt(dt_s)), 1e-3);
  EXPECT_TRUE(GradientsMatch(*tiny, manifolds, {same, same, actuator}));
}

TEST(ActuatorPriorFactorTest, HandCheckedAndGradients) {
  const Eigen::Vector4d prior(0.03, -2.0, -0.02, 1.4);
  const Eigen::Matrix4d S = SqrtInformationFromStddev<4>(Eigen::Vector4d(0.001, 0.1, 0.001, 0.1));
  std::unique_ptr<ceres::CostFunction> cost(ActuatorPriorFactor::Create(prior, S));
  const double actuator[4] = {0.031, -2.0, -0.02, 1.2};
  const auto eval = EvaluateNanFilled(*cost, {actuator});
  ASSERT_TRUE(eval.ok);
  EXPECT_NEAR(eval.residuals[0], 1.0, 1e-9);
  EXPECT_NEAR(eval.residuals[3], -2.0, 1e-9);
  EXPECT_TRUE(GradientsMatch(*cost, {nullptr}, {actuator}));
}

TEST(UnicycleProcessFactorTest, HandCheckedAndGradients) {
  Eigen::Matrix<double, 5, 1> stddev;
  stddev << 0.01, 0.01, 0.02, 0.05, 0.1;
  const Eigen::Matrix<double, 5, 5> S = SqrtInformationFromStddev<5>(stddev);
  std::unique_ptr<ceres::CostFunction> cost(UnicycleProcessFactor::Create(0.1, S));
  // Straight line at 1 m/s along +y (yaw 90 deg) for 0.1 s.
  const double state_k[5] = {0.0, 0.0, kPi / 2, 1.0, 0.0};
  const double state_k1[5] = {0.0, 0.1, kPi / 2, 1.2, 0.0};
  const auto eval = EvaluateNanFilled(*cost, {state_k, state_k1});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[3], -0.2 / 0.05, 1e-12);
  const PlanarStateManifold manifold(5);
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold};
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {state_k, state_k1}));
  const double seam_k[5] = {0.2, 0.1, kPi - 1e-5, 0.4, 0.5};
  const double seam_k1[5] = {0.16, 0.1, -kPi + 0.04, 0.4, 0.5};
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {seam_k, seam_k1}));
  const auto seam = EvaluateNanFilled(*cost, {seam_k, seam_k1});
  ASSERT_TRUE(seam.ok);
  EXPECT_LT(std::abs(seam.residuals[2]), 1.0);
}

}  // namespace
}  // namespace mocap
