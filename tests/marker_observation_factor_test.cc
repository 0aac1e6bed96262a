// MarkerObservationFactor<Model>: planar (truck and unicycle states) by hand,
// and for all three models the layout, the value against R l + p computed
// here, and gradient checks through the state manifold. The spatial model's
// hand-checked Jacobians and singular rotations are in spatial_factors_test.cc.
#include "cost_functions/marker_observation_factor.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"
#include "factor_test_util.h"
#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/tangent_linearization.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"
#include "spatial_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

TEST(MarkerObservationFactorTest, HandCheckedResidualAndJacobian) {
  const Eigen::Matrix2d S = SqrtInformationFromStddev<2>(Eigen::Vector2d(0.001, 0.002));
  // Body at (1, 2) heading +y: the body-frame marker (0.1, 0) is at world (1, 2.1).
  const double pose[3] = {1.0, 2.0, kPi / 2};
  const double marker_body[2] = {0.1, 0.0};
  std::unique_ptr<ceres::CostFunction> cost(
      MarkerObservationFactor<TruckModel>::Create(Eigen::Vector2d(1.001, 2.1), S));
  ASSERT_EQ(cost->num_residuals(), 2);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 2u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 3);
  EXPECT_EQ(cost->parameter_block_sizes()[1], 2);
  const auto eval = EvaluateNanFilled(*cost, {pose, marker_body});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], -1.0, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);
  // d r / d (x, y) = S; d r / d yaw = S dR/dyaw l = S (-sin, cos) 0.1 = (-100, 0) at 90 deg.
  EXPECT_NEAR(eval.J(0, 0, 0, 3), 1000.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 1, 1, 3), 500.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 1, 3), 0.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 2, 3), -100.0, 1e-9);
  EXPECT_NEAR(eval.J(0, 1, 2, 3), 0.0, 1e-9);
  // d r / d marker_body = S R: R(90 deg) = [0 -1; 1 0].
  EXPECT_NEAR(eval.J(1, 0, 0, 2), 0.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 0, 1, 2), -1000.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 1, 0, 2), 500.0, 1e-9);
  EXPECT_NEAR(eval.J(1, 1, 1, 2), 0.0, 1e-9);
}

TEST(MarkerObservationFactorTest, GradientsAtRandomPointsAndNearPi) {
  Eigen::Matrix2d information;
  information << 2e6, 3e5, 3e5, 1e6;  // non-diagonal
  const Eigen::Matrix2d S = SqrtInformation(information);
  EXPECT_LT((S.transpose() * S - information).cwiseAbs().maxCoeff(), 1e-6);
  const StateManifold<TruckModel> manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, nullptr};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const double pose[3] = {uniform(rng), uniform(rng), kPi * uniform(rng)};
    const double marker_body[2] = {0.2 * uniform(rng), 0.2 * uniform(rng)};
    std::unique_ptr<ceres::CostFunction> cost(MarkerObservationFactor<TruckModel>::Create(
        Eigen::Vector2d(uniform(rng), uniform(rng)), S));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose, marker_body}));
  }
  for (double yaw : {kPi - 1e-9, -kPi + 1e-9, -kPi, 0.0, 1e-12}) {
    const double pose[3] = {0.3, 0.4, yaw};
    const double marker_body[2] = {0.15, -0.05};
    std::unique_ptr<ceres::CostFunction> cost(
        MarkerObservationFactor<TruckModel>::Create(Eigen::Vector2d(0.2, 0.4), S));
    EXPECT_TRUE(GradientsMatch(*cost, manifolds, {pose, marker_body})) << "yaw " << yaw;
    const auto eval = EvaluateNanFilled(*cost, {pose, marker_body});
    ASSERT_TRUE(eval.ok);
    ASSERT_TRUE(eval.AllFinite());
    // By hand: S (R(yaw) l + p - z).
    const Eigen::Vector2d expected =
        S * (Rotation2d(yaw) * Eigen::Vector2d(0.15, -0.05) + Eigen::Vector2d(0.3, 0.4) -
             Eigen::Vector2d(0.2, 0.4));
    EXPECT_NEAR(eval.residuals[0], expected[0], 1e-6) << "yaw " << yaw;
    EXPECT_NEAR(eval.residuals[1], expected[1], 1e-6) << "yaw " << yaw;
  }
}

TEST(MarkerObservationFactorTest, UnicycleStateBlockIgnoresSpeeds) {
  const Eigen::Matrix2d S = SqrtInformationFromStddev<2>(Eigen::Vector2d(0.001, 0.001));
  std::unique_ptr<ceres::CostFunction> cost(
      MarkerObservationFactor<UnicycleModel>::Create(Eigen::Vector2d(1.0, 2.1), S));
  ASSERT_EQ(cost->parameter_block_sizes()[0], 5);
  ASSERT_EQ(cost->parameter_block_sizes()[1], 2);
  const double state[5] = {1.0, 2.0, kPi / 2, 0.7, -0.2};
  const double marker_body[2] = {0.1, 0.0};
  const auto eval = EvaluateNanFilled(*cost, {state, marker_body});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(eval.residuals[1], 0.0, 1e-9);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(eval.J(0, r, kUniV, 5), 0.0);
    EXPECT_EQ(eval.J(0, r, kUniW, 5), 0.0);
  }
  EXPECT_NEAR(eval.J(0, 0, kUniYaw, 5), -100.0, 1e-9);
  const StateManifold<UnicycleModel> manifold;
  EXPECT_TRUE(GradientsMatch(*cost, {&manifold, nullptr}, {state, marker_body}));
}

// ---- All models ----

template <class Model>
class MarkerObservationAllModelsTest : public ::testing::Test {};
using AllModels =
    ::testing::Types<TruckModel, UnicycleModel, ConstantVelocity3dModel, ConstantAcceleration3dModel>;
TYPED_TEST_SUITE(MarkerObservationAllModelsTest, AllModels);

TYPED_TEST(MarkerObservationAllModelsTest, ValueAgainstHandMarkerMapAndGradients) {
  using Model = TypeParam;
  constexpr int kDim = Model::kMarkerDim;
  using Vector = Eigen::Matrix<double, kDim, 1>;
  using Matrix = Eigen::Matrix<double, kDim, kDim>;
  const Matrix S = Matrix::Identity() / 0.002;
  const StateManifold<Model> manifold;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<double> x(Model::kStateSize);
    for (double& v : x) v = uniform(rng);
    // The marker map by hand: rotation and position of the state.
    Matrix R;
    Vector p;
    if constexpr (Model::kMarkerDim == 2) {
      x[kTruckYaw] *= kPi;
      R = Rotation2d(x[kTruckYaw]);
      p = Vector(x[kTruckX], x[kTruckY]);
    } else {
      const Eigen::Quaterniond q = testing_util::ExpByAngleAxis(
          Eigen::Vector3d(3.0 * uniform(rng), uniform(rng), -2.0 * uniform(rng)));
      std::copy(q.coeffs().data(), q.coeffs().data() + 4, x.begin() + ConstantVelocity3dModel::kQ);
      R = q.toRotationMatrix();
      p = Vector(x[0], x[1], x[2]);
    }
    Vector marker_body_m, z_m;
    for (int i = 0; i < kDim; ++i) {
      marker_body_m[i] = 0.2 * uniform(rng);
      z_m[i] = uniform(rng);
    }
    std::unique_ptr<ceres::CostFunction> cost(MarkerObservationFactor<Model>::Create(z_m, S));
    ASSERT_EQ(cost->num_residuals(), kDim);
    ASSERT_EQ(cost->parameter_block_sizes().size(), 2u);
    EXPECT_EQ(cost->parameter_block_sizes()[0], Model::kStateSize);
    EXPECT_EQ(cost->parameter_block_sizes()[1], kDim);
    const auto eval = EvaluateNanFilled(*cost, {x.data(), marker_body_m.data()});
    ASSERT_TRUE(eval.ok);
    ASSERT_TRUE(eval.AllFinite());
    const Vector expected = S * (R * marker_body_m + p - z_m);
    const Matrix expected_layout_jacobian = S * R;
    for (int r = 0; r < kDim; ++r) {
      EXPECT_NEAR(eval.residuals[r], expected[r], 1e-9);
      for (int c = 0; c < kDim; ++c) {
        EXPECT_NEAR(eval.J(1, r, c, kDim), expected_layout_jacobian(r, c), 1e-9);
      }
    }
    EXPECT_TRUE(GradientsMatch(*cost, {&manifold, nullptr}, {x.data(), marker_body_m.data()}));
  }
}

// The window's gate reads a marker's covariance through the pose block of the
// state covariance only (state_model.h: the marker map depends on the pose):
// H = dMarkerWorld/dtangent has zero columns past kPoseTangentSize, and its
// pose columns are not all zero.
TYPED_TEST(MarkerObservationAllModelsTest, MarkerMapDependsOnThePoseOnly) {
  using Model = TypeParam;
  constexpr int kPose = Model::kPoseTangentSize;
  constexpr int kTangent = Model::kTangentSize;
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<double> x(Model::kStateSize);
    for (double& v : x) v = uniform(rng);
    if constexpr (Model::kMarkerDim == 3) {
      const Eigen::Quaterniond q = testing_util::ExpByAngleAxis(
          Eigen::Vector3d(3.0 * uniform(rng), uniform(rng), -2.0 * uniform(rng)));
      std::copy(q.coeffs().data(), q.coeffs().data() + 4, x.begin() + ConstantVelocity3dModel::kQ);
    }
    Eigen::Matrix<double, Model::kMarkerDim, 1> marker_body_m, z;
    for (int i = 0; i < Model::kMarkerDim; ++i) marker_body_m[i] = 0.2 * uniform(rng);
    Eigen::Matrix<double, Model::kMarkerDim, kTangent> H;
    TangentLinearization<Model>::Marker(x.data(), marker_body_m.data(), &z, &H);
    if constexpr (kTangent > kPose) {  // (the truck's state is its pose)
      EXPECT_EQ(H.template rightCols<kTangent - kPose>().cwiseAbs().maxCoeff(), 0.0);
    }
    EXPECT_GT(H.template leftCols<kPose>().cwiseAbs().maxCoeff(), 0.5);
  }
}

}  // namespace
}  // namespace mocap
