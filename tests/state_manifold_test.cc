// StateManifold<Model>: the planar R^2 x SO(2) (x R^2) charts by hand, and for
// all three models Minus(Plus(x, d), x) == d and the Jacobians against numeric
// differences. The spatial rotations at the singular points are in
// spatial_factors_test.cc (SpatialStateManifoldTest).
#include "cost_functions/state_manifold.h"

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/model/constant_acceleration_3d_model.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"
#include "spatial_test_util.h"

namespace mocap {
namespace {

using testing_util::NumericJacobian;

TEST(PlanarStateManifoldTest, PlusAndMinusWrapYaw) {
  const StateManifold<TruckModel> manifold;
  EXPECT_EQ(manifold.AmbientSize(), 3);
  EXPECT_EQ(manifold.TangentSize(), 3);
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
  // The yaw difference is wrapped to [-pi, pi): 3 rad the other way round.
  const double a[3] = {0.0, 0.0, -2.0};
  const double b[3] = {0.0, 0.0, 2.0};
  double d[3];
  ASSERT_TRUE(manifold.Minus(a, b, d));
  EXPECT_NEAR(d[2], 2.0 * kPi - 4.0, 1e-12);
  // Plus lands in [-pi, pi): exactly pi is -pi.
  const double zero[3] = {0.0, 0.0, 0.0};
  const double half_turn[3] = {0.0, 0.0, kPi};
  ASSERT_TRUE(manifold.Plus(zero, half_turn, y));
  EXPECT_NEAR(y[2], -kPi, 1e-15);
}

TEST(PlanarStateManifoldTest, UnicycleWrapsOnlyTheYaw) {
  const StateManifold<UnicycleModel> manifold;
  EXPECT_EQ(manifold.AmbientSize(), 5);
  EXPECT_EQ(manifold.TangentSize(), 5);
  const double x[5] = {1.0, 2.0, -kPi + 0.01, 4.0, 3.0};
  const double delta[5] = {0.5, 0.5, -0.03, 3.5, 4.0};
  double y[5];
  ASSERT_TRUE(manifold.Plus(x, delta, y));
  EXPECT_NEAR(y[2], kPi - 0.02, 1e-12);
  EXPECT_NEAR(y[3], 7.5, 1e-15);  // speed and yaw rate are not wrapped
  EXPECT_NEAR(y[4], 7.0, 1e-15);
  double back[5];
  ASSERT_TRUE(manifold.Minus(y, x, back));
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(back[i], delta[i], 1e-12);
}

template <class Model>
void ExpectIdentityJacobians(const double* x) {
  const StateManifold<Model> manifold;
  constexpr int n = Model::kStateSize;
  std::vector<double> plus(n * n, std::numeric_limits<double>::quiet_NaN());
  std::vector<double> minus(n * n, std::numeric_limits<double>::quiet_NaN());
  ASSERT_TRUE(manifold.PlusJacobian(x, plus.data()));
  ASSERT_TRUE(manifold.MinusJacobian(x, minus.data()));
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      EXPECT_EQ(plus[r * n + c], r == c ? 1.0 : 0.0) << r << "," << c;
      EXPECT_EQ(minus[r * n + c], r == c ? 1.0 : 0.0) << r << "," << c;
    }
  }
}

TEST(PlanarStateManifoldTest, JacobiansAreTheIdentity) {
  for (const double yaw : {0.0, 1.0, kPi - 1e-9, -kPi}) {
    const double truck[3] = {0.3, -0.4, yaw};
    ExpectIdentityJacobians<TruckModel>(truck);
    const double unicycle[5] = {0.3, -0.4, yaw, 1.0, -0.5};
    ExpectIdentityJacobians<UnicycleModel>(unicycle);
  }
}

// ---- All models ----

template <class Model>
using StateVector = Eigen::Matrix<double, Model::kStateSize, 1>;
template <class Model>
using TangentVector = Eigen::Matrix<double, Model::kTangentSize, 1>;

template <class Model>
StateVector<Model> RandomState(std::mt19937* rng) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  StateVector<Model> x;
  for (int i = 0; i < x.size(); ++i) x[i] = uniform(*rng);
  if constexpr (Model::kEuclideanChart) {
    x[kTruckYaw] *= kPi;
  } else {
    const Eigen::Quaterniond q = testing_util::ExpByAngleAxis(
        Eigen::Vector3d(3.0 * uniform(*rng), 3.0 * uniform(*rng), 3.0 * uniform(*rng)));
    x.template segment<4>(ConstantVelocity3dModel::kQ) = q.coeffs();
  }
  return x;
}

// A tangent vector whose rotation part is below pi (where Minus inverts Plus).
template <class Model>
TangentVector<Model> RandomDelta(std::mt19937* rng) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  TangentVector<Model> d;
  for (int i = 0; i < d.size(); ++i) d[i] = uniform(*rng);
  if constexpr (Model::kEuclideanChart) {
    d[kTruckYaw] *= 3.1;
  } else {
    d.template segment<3>(kErrRotation) *= 1.7;  // |dtheta| < 1.7 sqrt(3) < pi
  }
  return d;
}

template <class Model>
class StateManifoldAllModelsTest : public ::testing::Test {};
using AllModels =
    ::testing::Types<TruckModel, UnicycleModel, ConstantVelocity3dModel, ConstantAcceleration3dModel>;
TYPED_TEST_SUITE(StateManifoldAllModelsTest, AllModels);

TYPED_TEST(StateManifoldAllModelsTest, MinusInvertsPlus) {
  using Model = TypeParam;
  const StateManifold<Model> manifold;
  EXPECT_EQ(manifold.AmbientSize(), Model::kStateSize);
  EXPECT_EQ(manifold.TangentSize(), Model::kTangentSize);
  std::mt19937 rng(17);
  for (int trial = 0; trial < 50; ++trial) {
    const StateVector<Model> x = RandomState<Model>(&rng);
    const TangentVector<Model> d =
        trial == 0 ? TangentVector<Model>::Zero().eval() : RandomDelta<Model>(&rng);
    StateVector<Model> y;
    TangentVector<Model> back;
    y.setConstant(std::numeric_limits<double>::quiet_NaN());
    back.setConstant(std::numeric_limits<double>::quiet_NaN());
    ASSERT_TRUE(manifold.Plus(x.data(), d.data(), y.data()));
    ASSERT_TRUE(manifold.Minus(y.data(), x.data(), back.data()));
    ASSERT_TRUE(back.allFinite());
    EXPECT_LT((back - d).norm(), 1e-12) << "trial " << trial;
    // Minus(x, x) == 0.
    ASSERT_TRUE(manifold.Minus(x.data(), x.data(), back.data()));
    EXPECT_LT(back.norm(), 1e-15);
  }
}

TYPED_TEST(StateManifoldAllModelsTest, JacobiansMatchNumericDifferences) {
  using Model = TypeParam;
  const StateManifold<Model> manifold;
  constexpr int kAmbient = Model::kStateSize;
  constexpr int kTangent = Model::kTangentSize;
  std::mt19937 rng(19);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd x = RandomState<Model>(&rng);  // NumericJacobian's argument
    Eigen::Matrix<double, kAmbient, kTangent, Eigen::RowMajor> plus;
    Eigen::Matrix<double, kTangent, kAmbient, Eigen::RowMajor> minus;
    plus.setConstant(std::numeric_limits<double>::quiet_NaN());
    minus.setConstant(std::numeric_limits<double>::quiet_NaN());
    ASSERT_TRUE(manifold.PlusJacobian(x.data(), plus.data()));
    ASSERT_TRUE(manifold.MinusJacobian(x.data(), minus.data()));
    ASSERT_TRUE(plus.allFinite());
    ASSERT_TRUE(minus.allFinite());
    const Eigen::MatrixXd plus_numeric = NumericJacobian(
        [&](const double* delta, double* out) { manifold.Plus(x.data(), delta, out); },
        Eigen::VectorXd::Zero(kTangent), kAmbient);
    const Eigen::MatrixXd minus_numeric = NumericJacobian(
        [&](const double* y, double* out) { manifold.Minus(y, x.data(), out); }, x, kTangent);
    EXPECT_LT((Eigen::MatrixXd(plus) - plus_numeric).cwiseAbs().maxCoeff(), 1e-8) << trial;
    EXPECT_LT((Eigen::MatrixXd(minus) - minus_numeric).cwiseAbs().maxCoeff(), 1e-7) << trial;
    const Eigen::MatrixXd product = Eigen::MatrixXd(minus) * Eigen::MatrixXd(plus);
    EXPECT_LT((product - Eigen::MatrixXd::Identity(kTangent, kTangent)).cwiseAbs().maxCoeff(),
              1e-12)
        << trial;
  }
}

}  // namespace
}  // namespace mocap
