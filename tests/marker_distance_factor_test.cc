#include "cost_functions/marker_distance_factor.h"

#include <cmath>
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "factor_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

TEST(MarkerDistanceFactorTest, HandCheckedResidualAndJacobian) {
  std::unique_ptr<ceres::CostFunction> cost(MarkerDistanceFactorOf<2>::Create(0.45, 0.001));
  const double a[2] = {0.3, 0.0};
  const double b[2] = {0.0, 0.4};  // |a - b| = 0.5
  const auto eval = EvaluateNanFilled(*cost, {a, b});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 50.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 0, 2), 600.0, 1e-9);   // (a - b) / |a - b| / stddev
  EXPECT_NEAR(eval.J(0, 0, 1, 2), -800.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 0, 0, 2), -600.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 0, 1, 2), 800.0, 1e-9);
}

TEST(MarkerDistanceFactorTest, GradientsAtRandomPoints) {
  std::unique_ptr<ceres::CostFunction> cost(MarkerDistanceFactorOf<2>::Create(0.2, 0.002));
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> uniform(-0.3, 0.3);
  for (int trial = 0; trial < 20; ++trial) {
    const double a[2] = {uniform(rng), uniform(rng)};
    const double b[2] = {uniform(rng), uniform(rng)};
    EXPECT_TRUE(GradientsMatch(*cost, {nullptr, nullptr}, {a, b}));
  }
}

TEST(MarkerDistanceFactorTest, CoincidentMarkersStayFinite) {
  std::unique_ptr<ceres::CostFunction> cost(MarkerDistanceFactorOf<2>::Create(0.2, 0.002));
  const double a[2] = {0.1, -0.1};
  const auto eval = EvaluateNanFilled(*cost, {a, a});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite()) << "the norm's derivative is singular at coincidence";
  EXPECT_NEAR(eval.residuals[0], -100.0, 1e-12);
  for (const auto& j : eval.jacobians) for (double v : j) EXPECT_EQ(v, 0.0);
  // Just apart (1 nm): the Jacobian is the unit direction over the stddev, finite.
  const double b[2] = {0.1 + 1e-9, -0.1};
  const auto near = EvaluateNanFilled(*cost, {b, a});
  ASSERT_TRUE(near.ok);
  ASSERT_TRUE(near.AllFinite());
  EXPECT_NEAR(near.J(0, 0, 0, 2), 500.0, 1e-6);
  EXPECT_NEAR(near.J(0, 0, 1, 2), 0.0, 1e-6);
}

TEST(LayoutGaugeFactorTest, ZeroAtCalibrationAndMeasuresTranslationAndRotation) {
  const std::vector<Eigen::Vector2d> layout = {{0.2, 0.0}, {-0.1, 0.1}, {-0.1, -0.1}};
  std::unique_ptr<ceres::CostFunction> cost(LayoutGaugeFactorOf<2>::Create(layout, 1e-4));
  ASSERT_EQ(cost->num_residuals(), 3);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 3u);
  auto evaluate = [&](const std::vector<Eigen::Vector2d>& l) {
    return EvaluateNanFilled(*cost, {l[0].data(), l[1].data(), l[2].data()});
  };
  const auto at_calibration = evaluate(layout);
  ASSERT_TRUE(at_calibration.ok);
  ASSERT_TRUE(at_calibration.AllFinite());
  for (double r : at_calibration.residuals) EXPECT_NEAR(r, 0.0, 1e-12);

  std::vector<Eigen::Vector2d> shifted = layout;
  for (auto& m : shifted) m += Eigen::Vector2d(0.001, -0.002);
  const auto translation = evaluate(shifted);
  ASSERT_TRUE(translation.ok);
  EXPECT_NEAR(translation.residuals[0], 10.0, 1e-9);
  EXPECT_NEAR(translation.residuals[1], -20.0, 1e-9);
  EXPECT_NEAR(translation.residuals[2], 0.0, 1e-9);

  const double angle = 0.05;
  const Eigen::Rotation2Dd rotation(angle);
  std::vector<Eigen::Vector2d> rotated = layout;
  for (auto& m : rotated) m = rotation * m;  // the centroid is the origin
  const auto rotation_eval = evaluate(rotated);
  ASSERT_TRUE(rotation_eval.ok);
  const double rms_radius = std::sqrt((0.04 + 0.02 + 0.02) / 3.0);
  // rho0 I0^-1 sum a_i x (R a_i) = rho0 sin(angle) (linear in the layout).
  EXPECT_NEAR(rotation_eval.residuals[2], rms_radius * std::sin(angle) / 1e-4, 1e-6);
  EXPECT_NEAR(rotation_eval.residuals[0], 0.0, 1e-9);

  // A change of shape only (no rigid motion) is not the gauge's business.
  std::vector<Eigen::Vector2d> stretched = {{0.22, 0.0}, {-0.11, 0.1}, {-0.11, -0.1}};
  const auto shape = evaluate(stretched);
  for (double r : shape.residuals) EXPECT_NEAR(r, 0.0, 1e-9);

  EXPECT_TRUE(GradientsMatch(*cost, {nullptr, nullptr, nullptr},
                             {rotated[0].data(), rotated[1].data(), rotated[2].data()}));
  EXPECT_TRUE(LayoutGaugeFactorOf<2>::CanHold(layout));
  EXPECT_FALSE(LayoutGaugeFactorOf<2>::CanHold({{0.1, 0.2}, {0.1, 0.2}}));  // coincident
  EXPECT_FALSE(LayoutGaugeFactorOf<2>::CanHold({{0.1, 0.2}}));
}

}  // namespace
}  // namespace mocap
