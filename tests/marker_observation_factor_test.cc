#include "cost_functions/marker_observation_factor.h"

#include <cmath>
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "cost_functions/planar_pose_manifold.h"
#include "cost_functions/whitening.h"
#include "factor_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

constexpr double kPi = 3.14159265358979323846;

TEST(MarkerObservationFactorTest, HandCheckedResidualAndJacobian) {
  const Eigen::Matrix2d S = SqrtInformationFromStddev<2>(Eigen::Vector2d(0.001, 0.002));
  // Body at (1, 2) heading +y: the body-frame marker (0.1, 0) is at world (1, 2.1).
  const double pose[3] = {1.0, 2.0, kPi / 2};
  const double marker_body[2] = {0.1, 0.0};
  std::unique_ptr<ceres::CostFunction> cost(
      MarkerObservationFactor::Create(Eigen::Vector2d(1.001, 2.1), S));
  const auto eval = EvaluateNanFilled(*cost, {pose, marker_body});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], -1.0, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);
  // d r / d x = S, d r_x / d yaw = -(R' b)_x... = -0.1 cos(yaw) ... at yaw 90 deg: -0.1 / 0.001.
  EXPECT_NEAR(eval.J(0, 0, 0, 3), 1000.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 1, 1, 3), 500.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 2, 3), -100.0, 1e-9);
  // d r / d marker_body = S R: R(90 deg) = [0 -1; 1 0].
  EXPECT_NEAR(eval.J(1, 0, 1, 2), -1000.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 1, 0, 2), 500.0, 1e-9);
}

TEST(MarkerObservationFactorTest, GradientsAtRandomPointsAndNearPi) {
  Eigen::Matrix2d information;
  information << 2e6, 3e5, 3e5, 1e6;  // non-diagonal
  const Eigen::Matrix2d S = SqrtInformation(information);
  const PlanarStateManifold manifold(3);
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, nullptr};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const double pose[3] = {uniform(rng), uniform(rng), kPi * uniform(rng)};
    const double marker_body[2] = {0.2 * uniform(rng), 0.2 * uniform(rng)};
    std::unique_ptr<ceres::CostFunction> cost(
        MarkerObservationFactor::Create(Eigen::Vector2d(uniform(rng), uniform(rng)), S));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose, marker_body}));
  }
  for (double yaw : {kPi - 1e-9, -kPi + 1e-9, 0.0, 1e-12}) {
    const double pose[3] = {0.3, 0.4, yaw};
    const double marker_body[2] = {0.15, -0.05};
    std::unique_ptr<ceres::CostFunction> cost(
        MarkerObservationFactor::Create(Eigen::Vector2d(0.2, 0.4), S));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose, marker_body})) << "yaw " << yaw;
  }
}

TEST(MarkerObservationFactorTest, UnicycleStateBlockIgnoresSpeeds) {
  const Eigen::Matrix2d S = SqrtInformationFromStddev<2>(Eigen::Vector2d(0.001, 0.001));
  std::unique_ptr<ceres::CostFunction> cost(
      MarkerObservationFactor::Create(Eigen::Vector2d(1.0, 2.1), S, 5));
  ASSERT_EQ(cost->parameter_block_sizes()[0], 5);
  const double state[5] = {1.0, 2.0, kPi / 2, 0.7, -0.2};
  const double marker_body[2] = {0.1, 0.0};
  const auto eval = EvaluateNanFilled(*cost, {state, marker_body});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-9);
  EXPECT_EQ(eval.J(0, 0, 3, 5), 0.0);
  EXPECT_EQ(eval.J(0, 1, 4, 5), 0.0);
  const PlanarStateManifold manifold(5);
  EXPECT_TRUE(GradientsMatch(*cost, {&manifold, nullptr}, {state, marker_body}));
}

}  // namespace
}  // namespace mocap
