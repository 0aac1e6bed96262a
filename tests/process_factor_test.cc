// ProcessFactor<Model> for the three state models and ParameterPriorFactor.
// The truck and unicycle cases are hand-checked here; the spatial model's
// singular points (rotations near pi, -q, tiny dt) are in spatial_factors_test.cc.
#include "cost_functions/process_factor.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"
#include "factor_test_util.h"
#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"
#include "spatial_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

using Matrix5 = Eigen::Matrix<double, 5, 5>;
using Vector5 = Eigen::Matrix<double, 5, 1>;

Eigen::Matrix3d TruckSqrtInfo() {
  return SqrtInformationFromStddev<3>(Eigen::Vector3d(0.01, 0.005, 0.1));
}

// ---- Truck ----

TEST(TruckProcessFactorTest, BlocksAreTwoPosesAndTheActuatorModel) {
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<TruckModel>::Create(Controls{10.0, 3.0}, 0.1, TruckSqrtInfo()));
  EXPECT_EQ(cost->num_residuals(), 3);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 3u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 3);
  EXPECT_EQ(cost->parameter_block_sizes()[1], 3);
  EXPECT_EQ(cost->parameter_block_sizes()[2], 4);
}

TEST(TruckProcessFactorTest, HandCheckedResidual) {
  // v = 0.01 * 10 + 0.1 = 0.2 m/s, w = 0 * 3 + 0.5 = 0.5 rad/s over 0.1 s.
  const double actuator[4] = {0.01, 0.1, 0.0, 0.5};
  const double pose_k[3] = {1.0, 2.0, 0.0};
  const double mid = 0.025;
  // pose_k1 is the prediction moved by +1 cm in world x (= along the heading at yaw 0).
  const double pose_k1[3] = {1.0 + 0.02 * std::cos(mid) + 0.01, 2.0 + 0.02 * std::sin(mid), 0.05};
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<TruckModel>::Create(Controls{10.0, 3.0}, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {pose_k, pose_k1, actuator});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], -0.01 / 0.01, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(eval.residuals[2], 0.0, 1e-9);
  // d r_yaw / d n = dt / sigma_yaw = 0.1 / 0.1.
  EXPECT_NEAR(eval.J(2, 2, kActSteeringOffset, 4), 1.0, 1e-12);
  // d r_yaw / d k = u_steering dt / sigma_yaw = 3.
  EXPECT_NEAR(eval.J(2, 2, kActSteeringGain, 4), 3.0, 1e-12);
  // d r_along / d m = dt * cos(mid - yaw_k) / sigma_along; d r_along / d h = u_throttle times that.
  EXPECT_NEAR(eval.J(2, 0, kActThrottleOffset, 4), 0.1 * std::cos(mid) / 0.01, 1e-9);
  EXPECT_NEAR(eval.J(2, 0, kActThrottleGain, 4), 10.0 * 0.1 * std::cos(mid) / 0.01, 1e-9);
  // d r / d pose_k1 = -S (yaw_k = 0: the body frame is the world frame).
  EXPECT_NEAR(eval.J(1, 0, 0, 3), -100.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 1, 1, 3), -200.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 2, 2, 3), -10.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 0, 1, 3), 0.0, 1e-12);
}

TEST(TruckProcessFactorTest, ErrorIsInBodyFrame) {
  // Heading +90 deg: a world +x error is across the heading (body -y).
  const double actuator[4] = {0.0, 0.0, 0.0, 0.0};  // standing still
  const double pose_k[3] = {0.0, 0.0, kPi / 2};
  const double pose_k1[3] = {-0.02, 0.0, kPi / 2};
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<TruckModel>::Create(Controls{0.0, 0.0}, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {pose_k, pose_k1, actuator});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[1], -0.02 / 0.005, 1e-9);
  EXPECT_NEAR(eval.residuals[2], 0.0, 1e-12);
}

TEST(TruckProcessFactorTest, ProcessSqrtInformationHandChecked) {
  TruckModelOptions options;
  options.speed_noise_m_per_sqrt_s = 0.05;
  options.lateral_noise_m_per_sqrt_s = 0.02;
  options.yaw_rate_noise_rad_per_sqrt_s = 0.1;
  // dt = 0.04 s: sqrt(dt) = 0.2, stddevs (0.01 m, 0.004 m, 0.02 rad).
  const Eigen::Matrix3d S = ProcessSqrtInformation<TruckModel>(options, 0.04);
  EXPECT_NEAR(S(0, 0), 100.0, 1e-9);
  EXPECT_NEAR(S(1, 1), 250.0, 1e-9);
  EXPECT_NEAR(S(2, 2), 50.0, 1e-9);
  EXPECT_EQ(S(0, 1), 0.0);
  EXPECT_EQ(S(1, 2), 0.0);
  EXPECT_EQ(S(2, 0), 0.0);
}

TEST(TruckProcessFactorTest, GradientsIncludingYawWrapAndTinyDt) {
  const StateManifold<TruckModel> manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold, nullptr};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const double actuator[4] = {0.03, -0.2, -0.02, 0.3};
  for (int trial = 0; trial < 20; ++trial) {
    const double pose_k[3] = {uniform(rng), uniform(rng), 3.0 * uniform(rng)};
    const double pose_k1[3] = {uniform(rng), uniform(rng), 3.0 * uniform(rng)};
    const Controls u{80.0 + 10.0 * uniform(rng), 60.0 + 10 * uniform(rng)};
    std::unique_ptr<ceres::CostFunction> cost(
        ProcessFactor<TruckModel>::Create(u, 0.1, TruckSqrtInfo()));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose_k, pose_k1, actuator}));
    const auto eval = EvaluateNanFilled(*cost, {pose_k, pose_k1, actuator});
    ASSERT_TRUE(eval.ok);
    ASSERT_TRUE(eval.AllFinite());
  }
  // Across the +-pi seam: pose_k1 is pose_k a little later, written on the other side.
  const double near_pi[3] = {0.5, -0.3, kPi - 1e-4};
  const double over_pi[3] = {0.51, -0.3, -kPi + 1e-3};
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<TruckModel>::Create(Controls{80.0, 60.0}, 0.1, TruckSqrtInfo()));
  const auto eval = EvaluateNanFilled(*cost, {near_pi, over_pi, actuator});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  // w = -0.02 * 60 + 0.3 = -0.9 rad/s: predicted yaw pi - 1e-4 - 0.09; the
  // wrapped difference to -pi + 1e-3 is -0.09 - 1.1e-3 rad.
  EXPECT_NEAR(eval.residuals[2], (-0.09 - 1.1e-3) / 0.1, 1e-9) << "yaw residual must be wrapped";
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {near_pi, over_pi, actuator}));
  // Tiny dt: the noise shrinks with sqrt(dt), the residual stays the pose difference.
  const double dt_s = 1e-9;
  TruckModelOptions options;
  options.speed_noise_m_per_sqrt_s = 0.01;
  options.lateral_noise_m_per_sqrt_s = 0.005;
  options.yaw_rate_noise_rad_per_sqrt_s = 0.1;
  const Eigen::Matrix3d tiny_info = ProcessSqrtInformation<TruckModel>(options, dt_s);
  EXPECT_NEAR(tiny_info(2, 2), 1.0 / (0.1 * std::sqrt(dt_s)), 1e-6);
  std::unique_ptr<ceres::CostFunction> tiny(
      ProcessFactor<TruckModel>::Create(Controls{80.0, 60.0}, dt_s, tiny_info));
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

// ---- Parameter prior (the truck's actuator model) ----

TEST(ParameterPriorFactorTest, HandCheckedAndGradients) {
  const Eigen::Vector4d prior(0.03, -2.0, -0.02, 1.4);
  const Eigen::Matrix4d S = SqrtInformationFromStddev<4>(Eigen::Vector4d(0.001, 0.1, 0.001, 0.1));
  std::unique_ptr<ceres::CostFunction> cost(ParameterPriorFactor<4>::Create(prior, S));
  ASSERT_EQ(cost->num_residuals(), 4);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 1u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 4);
  const double actuator[4] = {0.031, -2.0, -0.02, 1.2};
  const auto eval = EvaluateNanFilled(*cost, {actuator});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 1.0, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[2], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[3], -2.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 0, 4), 1000.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 3, 3, 4), 10.0, 1e-9);
  EXPECT_EQ(eval.J(0, 0, 1, 4), 0.0);
  EXPECT_TRUE(GradientsMatch(*cost, {nullptr}, {actuator}));
  // A non-diagonal information: |r|^2 = d^T I d with S = L^T.
  Eigen::Matrix4d information;
  information << 4.0, 1.0, 0.0, 0.5, 1.0, 3.0, 0.2, 0.0, 0.0, 0.2, 2.0, 0.1, 0.5, 0.0, 0.1, 1.0;
  std::unique_ptr<ceres::CostFunction> coupled(
      ParameterPriorFactor<4>::Create(prior, SqrtInformation(information)));
  const auto c = EvaluateNanFilled(*coupled, {actuator});
  ASSERT_TRUE(c.ok);
  ASSERT_TRUE(c.AllFinite());
  const Eigen::Vector4d d = Eigen::Vector4d(actuator) - prior;
  const double squared = c.residuals[0] * c.residuals[0] + c.residuals[1] * c.residuals[1] +
                         c.residuals[2] * c.residuals[2] + c.residuals[3] * c.residuals[3];
  EXPECT_NEAR(squared, d.dot(information * d), 1e-12);
  EXPECT_TRUE(GradientsMatch(*coupled, {nullptr}, {actuator}));
}

// ---- Unicycle ----

TEST(UnicycleProcessFactorTest, HandCheckedAndGradients) {
  Vector5 stddev;
  stddev << 0.01, 0.01, 0.02, 0.05, 0.1;
  const Matrix5 S = SqrtInformationFromStddev<5>(stddev);
  std::unique_ptr<ceres::CostFunction> cost(ProcessFactor<UnicycleModel>::Create({}, 0.1, S));
  EXPECT_EQ(cost->num_residuals(), 5);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 2u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 5);
  EXPECT_EQ(cost->parameter_block_sizes()[1], 5);
  // Straight line at 1 m/s along +y (yaw 90 deg) for 0.1 s.
  const double state_k[5] = {0.0, 0.0, kPi / 2, 1.0, 0.0};
  const double state_k1[5] = {0.0, 0.1, kPi / 2, 1.2, 0.0};
  const auto eval = EvaluateNanFilled(*cost, {state_k, state_k1});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[2], 0.0, 1e-12);
  EXPECT_NEAR(eval.residuals[3], -0.2 / 0.05, 1e-12);
  EXPECT_NEAR(eval.residuals[4], 0.0, 1e-12);
  // d r_along / d v_k = dt / sigma_along; d r_yaw / d w_k = dt / sigma_yaw.
  EXPECT_NEAR(eval.J(0, 0, kUniV, 5), 0.1 / 0.01, 1e-9);
  EXPECT_NEAR(eval.J(0, 2, kUniW, 5), 0.1 / 0.02, 1e-9);
  // d r_across / d w_k = v dt^2 / 2 / sigma_across (the mid-step heading).
  EXPECT_NEAR(eval.J(0, 1, kUniW, 5), 1.0 * 0.01 / 2.0 / 0.01, 1e-9);
  const StateManifold<UnicycleModel> manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold};
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {state_k, state_k1}));
  const double seam_k[5] = {0.2, 0.1, kPi - 1e-5, 0.4, 0.5};
  const double seam_k1[5] = {0.16, 0.1, -kPi + 0.04, 0.4, 0.5};
  EXPECT_TRUE(GradientsMatch(*cost, manifolds, {seam_k, seam_k1}));
  const auto seam = EvaluateNanFilled(*cost, {seam_k, seam_k1});
  ASSERT_TRUE(seam.ok);
  ASSERT_TRUE(seam.AllFinite());
  // Predicted yaw pi - 1e-5 + 0.05; wrapped difference to -pi + 0.04: 0.01 - 1e-5 rad.
  EXPECT_NEAR(seam.residuals[2], (0.01 - 1e-5) / 0.02, 1e-9);
}

TEST(UnicycleProcessFactorTest, ProcessCovarianceHandCheckedAndWhitened) {
  UnicycleModelOptions options;
  options.linear_acceleration_noise_mps2_sqrt_s = 0.5;
  options.angular_acceleration_noise_radps2_sqrt_s = 1.0;
  options.lateral_noise_m_per_sqrt_s = 0.01;
  // dt = 0.04 s: q [dt^3/3, dt^2/2; dt^2/2, dt] with q = 0.25 (along, v) and
  // q = 1 (yaw, w); lateral 1e-4 * 0.04.
  const double dt_s = 0.04;
  const Matrix5 sigma = UnicycleModel::ProcessCovariance(options, dt_s);
  Matrix5 expected = Matrix5::Zero();
  expected(0, 0) = 0.25 * 6.4e-5 / 3.0;
  expected(0, kUniV) = expected(kUniV, 0) = 0.25 * 1.6e-3 / 2.0;
  expected(kUniV, kUniV) = 0.25 * 0.04;
  expected(1, 1) = 1e-4 * 0.04;
  expected(kUniYaw, kUniYaw) = 6.4e-5 / 3.0;
  expected(kUniYaw, kUniW) = expected(kUniW, kUniYaw) = 1.6e-3 / 2.0;
  expected(kUniW, kUniW) = 0.04;
  EXPECT_LT((sigma - expected).cwiseAbs().maxCoeff(), 1e-15);
  // S^T S is the inverse covariance (a non-diagonal one: STYLE 4).
  const Matrix5 S = ProcessSqrtInformation<UnicycleModel>(options, dt_s);
  EXPECT_LT(((S.transpose() * S) * sigma - Matrix5::Identity()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(UnicycleProcessFactorTest, TinyDt) {
  const double dt_s = 1e-9;
  const UnicycleModelOptions options;
  const Matrix5 S = ProcessSqrtInformation<UnicycleModel>(options, dt_s);
  ASSERT_TRUE(S.allFinite());
  std::unique_ptr<ceres::CostFunction> cost(ProcessFactor<UnicycleModel>::Create({}, dt_s, S));
  const double same[5] = {0.5, -0.3, 0.2, 0.4, 0.5};
  const auto eval = EvaluateNanFilled(*cost, {same, same});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  // The state stands still: the along-track error is v dt cos(w dt / 2) ~ v dt,
  // the heading error w dt, the rates unchanged. With a zero rate error the
  // squared whitened norm of an (integral, rate) pair is e^2 (Sigma^-1)_00 =
  // 12 e^2 / (q dt^3), for the along-track and the heading pair alike.
  const double qa = options.linear_acceleration_noise_mps2_sqrt_s *
                    options.linear_acceleration_noise_mps2_sqrt_s;
  const double qw = options.angular_acceleration_noise_radps2_sqrt_s *
                    options.angular_acceleration_noise_radps2_sqrt_s;
  const double dt3 = dt_s * dt_s * dt_s;
  const double along_m = 0.4 * dt_s, yaw_rad = 0.5 * dt_s;
  const double expected = 12.0 * along_m * along_m / (qa * dt3) + 12.0 * yaw_rad * yaw_rad / (qw * dt3);
  const Eigen::Map<const Eigen::Matrix<double, 5, 1>> r(eval.residuals.data());
  // (yaw + w dt) - yaw loses ~1e-16 / 5e-10 of relative precision.
  EXPECT_NEAR(r.squaredNorm(), expected, 1e-6 * expected);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);  // across: v dt sin(w dt / 2) / its stddev
  const StateManifold<UnicycleModel> manifold;
  EXPECT_TRUE(GradientsMatch(*cost, {&manifold, &manifold}, {same, same}));
}

// ---- All models: layout, NaN-filled outputs, zero at the prediction, gradients ----

template <class Model>
typename Model::StepInput TestInput() {
  return {};
}
template <>
TruckModel::StepInput TestInput<TruckModel>() {
  return Controls{80.0, 60.0};
}

template <class Model>
std::vector<double> RandomState(std::mt19937* rng) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::vector<double> x(Model::kStateSize);
  for (double& v : x) v = uniform(*rng);
  if constexpr (Model::kEuclideanChart) {
    x[kTruckYaw] *= 3.0;
  } else {
    const Eigen::Vector3d rotation(3.0 * uniform(*rng), 3.0 * uniform(*rng), uniform(*rng));
    const Eigen::Quaterniond q = testing_util::ExpByAngleAxis(rotation);
    std::copy(q.coeffs().data(), q.coeffs().data() + 4, x.begin() + ConstantVelocity3dModel::kQ);
  }
  return x;
}

template <class Model>
class ProcessFactorAllModelsTest : public ::testing::Test {};
using AllModels =
    ::testing::Types<TruckModel, UnicycleModel, ConstantVelocity3dModel, ConstantAcceleration3dModel>;
TYPED_TEST_SUITE(ProcessFactorAllModelsTest, AllModels);

TYPED_TEST(ProcessFactorAllModelsTest, LayoutValuesAndGradients) {
  using Model = TypeParam;
  const double dt_s = 0.05;
  const auto S = ProcessSqrtInformation<Model>(typename Model::Options{}, dt_s);
  ASSERT_TRUE(S.allFinite());
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<Model>::Create(TestInput<Model>(), dt_s, S));
  EXPECT_EQ(cost->num_residuals(), Model::kTangentSize);
  const size_t num_blocks = Model::kParamSize > 0 ? 3 : 2;
  ASSERT_EQ(cost->parameter_block_sizes().size(), num_blocks);
  EXPECT_EQ(cost->parameter_block_sizes()[0], Model::kStateSize);
  EXPECT_EQ(cost->parameter_block_sizes()[1], Model::kStateSize);
  if (num_blocks == 3) {
    EXPECT_EQ(cost->parameter_block_sizes()[2], Model::kParamSize);
  }

  const StateManifold<Model> manifold;
  std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold};
  if (num_blocks == 3) manifolds.push_back(nullptr);
  const std::vector<double> params = {0.03, -0.2, -0.02, 0.3};  // the truck's (h, m, k, n)
  std::mt19937 rng(21);
  for (int trial = 0; trial < 10; ++trial) {
    const std::vector<double> x0 = RandomState<Model>(&rng);
    // At the model's own prediction the residual is zero.
    std::vector<double> x1(Model::kStateSize);
    Model::Predict(x0.data(), params.data(), TestInput<Model>(), dt_s, x1.data());
    std::vector<const double*> blocks = {x0.data(), x1.data()};
    if (num_blocks == 3) blocks.push_back(params.data());
    auto eval = EvaluateNanFilled(*cost, blocks);
    ASSERT_TRUE(eval.ok);
    ASSERT_TRUE(eval.AllFinite());
    for (double r : eval.residuals) EXPECT_NEAR(r, 0.0, 1e-7);
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, blocks, 1e-6)) << "at the prediction";
    // Off the prediction, and the residual-only path agrees with the full one.
    const std::vector<double> other = RandomState<Model>(&rng);
    blocks[1] = other.data();
    eval = EvaluateNanFilled(*cost, blocks);
    ASSERT_TRUE(eval.ok);
    ASSERT_TRUE(eval.AllFinite());
    std::vector<double> residuals_only(Model::kTangentSize,
                                       std::numeric_limits<double>::quiet_NaN());
    ASSERT_TRUE(cost->Evaluate(blocks.data(), residuals_only.data(), nullptr));
    for (int i = 0; i < Model::kTangentSize; ++i) {
      EXPECT_NEAR(residuals_only[i], eval.residuals[i], 1e-12 * (1.0 + std::abs(eval.residuals[i])));
    }
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, blocks, 1e-6)) << "off the prediction";
  }
}

}  // namespace
}  // namespace mocap
