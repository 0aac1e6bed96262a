#include <cmath>
#include <memory>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "cost_functions/spatial_marginalization_prior.h"
#include "cost_functions/spatial_marker_observation_factor.h"
#include "cost_functions/spatial_process_factor.h"
#include "cost_functions/whitening.h"
#include "mocap/model/constant_velocity_3d.h"
#include "factor_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

constexpr double kPi = 3.14159265358979323846;

// Eigen storage (x, y, z, w) of a rotation vector.
Eigen::Vector4d Q(const Eigen::Vector3d& rotation_vector_rad) {
  return QuaternionExp(rotation_vector_rad).coeffs();
}

// Rotations at the singular points: identity, tiny, generic, near pi, and a
// quaternion stored with w < 0 (the same rotation as -q).
std::vector<Eigen::Vector4d> TestRotations() {
  return {Q(Eigen::Vector3d::Zero()),
          Q(Eigen::Vector3d(1e-9, -1e-9, 2e-9)),
          Q(Eigen::Vector3d(0.4, -0.9, 0.3)),
          Q(Eigen::Vector3d(0.0, kPi - 1e-6, 0.0)),
          Q(Eigen::Vector3d(1.0, 1.0, 0.0).normalized() * (kPi - 1e-3)),
          -Q(Eigen::Vector3d(0.2, 0.1, -0.5))};
}

TEST(SpatialMarkerObservationFactorTest, HandCheckedResiduals) {
  const Eigen::Vector3d marker_body_m(0.1, 0.0, 0.0);
  const Eigen::Matrix3d S = Eigen::Matrix3d::Identity() / 0.001;
  const Eigen::Vector3d p(1.0, 2.0, 3.0);
  // Body turned 90 degrees about z: the marker on body x is on world y.
  const Eigen::Vector4d q = Q(Eigen::Vector3d(0.0, 0.0, kPi / 2));
  std::unique_ptr<ceres::CostFunction> cost(
      SpatialMarkerObservationFactor::Create(Eigen::Vector3d(1.0, 2.1, 3.002), marker_body_m, S));
  const auto e = EvaluateNanFilled(*cost, {p.data(), q.data()});
  ASSERT_TRUE(e.ok);
  ASSERT_TRUE(e.AllFinite());
  EXPECT_NEAR(e.residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(e.residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(e.residuals[2], -2.0, 1e-9);  // 2 mm below the measurement, whitened by 1 mm
  // d r / d p = S.
  EXPECT_NEAR(e.J(0, 0, 0, 3), 1000.0, 1e-9);
  EXPECT_NEAR(e.J(0, 1, 0, 3), 0.0, 1e-9);
}

TEST(SpatialMarkerObservationFactorTest, GradientCheckWithQuaternionManifold) {
  ceres::EigenQuaternionManifold quaternion_manifold;
  const Eigen::Vector3d p(0.3, -0.2, 1.1);
  // Non-diagonal information: whitening by S = L^T.
  Eigen::Matrix3d information;
  information << 4e6, 1e6, 0.0, 1e6, 3e6, 5e5, 0.0, 5e5, 2e6;
  const Eigen::Matrix3d S = SqrtInformation(information);
  EXPECT_LT((S.transpose() * S - information).cwiseAbs().maxCoeff(), 1e-6);
  for (const Eigen::Vector4d& q : TestRotations()) {
    std::unique_ptr<ceres::CostFunction> cost(SpatialMarkerObservationFactor::Create(
        Eigen::Vector3d(0.35, -0.1, 1.05), Eigen::Vector3d(0.05, -0.08, 0.12), S));
    EXPECT_TRUE(GradientsMatch(*cost, {nullptr, &quaternion_manifold}, {p.data(), q.data()}, 1e-7))
        << "q " << q.transpose();
  }
}

struct ProcessCase {
  Eigen::Vector3d p0, v0, w0, p1, v1, w1;
  Eigen::Vector4d q0, q1;
};

ProcessCase ExactProcessCase(const Eigen::Vector4d& q0, const Eigen::Vector3d& w0, double dt_s) {
  ProcessCase c;
  c.p0 = Eigen::Vector3d(0.1, 0.2, 0.3);
  c.v0 = Eigen::Vector3d(1.0, -0.5, 0.25);
  c.w0 = w0;
  c.q0 = q0;
  c.p1.setZero();
  c.v1.setZero();
  c.w1.setZero();
  c.q1.setZero();
  ConstantVelocity3dStep(c.p0.data(), c.q0.data(), c.v0.data(), c.w0.data(), dt_s, c.p1.data(),
                         c.q1.data(), c.v1.data(), c.w1.data());
  return c;
}

std::vector<const double*> Blocks(const ProcessCase& c) {
  return {c.p0.data(), c.q0.data(), c.v0.data(), c.w0.data(),
          c.p1.data(), c.q1.data(), c.v1.data(), c.w1.data()};
}

TEST(SpatialProcessFactorTest, ZeroAtThePredictionAndHandCheckedOffsets) {
  const double dt_s = 0.1;
  const SpatialProcessFactor::SqrtInformation S = SpatialProcessFactor::SqrtInformation::Identity();
  std::unique_ptr<ceres::CostFunction> cost(SpatialProcessFactor::Create(dt_s, S));
  for (const Eigen::Vector4d& q0 : TestRotations()) {
    ProcessCase c = ExactProcessCase(q0, Eigen::Vector3d(0.5, -1.0, 2.0), dt_s);
    auto e = EvaluateNanFilled(*cost, Blocks(c));
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (double r : e.residuals) EXPECT_NEAR(r, 0.0, 1e-9);
    // -q1 is the same rotation: still zero (the shorter rotation is taken).
    c.q1 = -c.q1;
    e = EvaluateNanFilled(*cost, Blocks(c));
    ASSERT_TRUE(e.ok);
    for (double r : e.residuals) EXPECT_NEAR(r, 0.0, 1e-9);
  }
  // Offsets with S = I: e_p = 1 cm along x, e_v, e_theta = 0.01 rad about body z.
  ProcessCase c = ExactProcessCase(TestRotations()[2], Eigen::Vector3d(0.5, -1.0, 2.0), dt_s);
  c.p1.x() += 0.01;
  c.v1.y() -= 0.2;
  c.w1.z() += 0.3;
  const Eigen::Quaterniond q1(Eigen::Map<const Eigen::Quaterniond>(c.q1.data()) *
                              QuaternionExp(Eigen::Vector3d(0.0, 0.0, 0.01)));
  c.q1 = q1.coeffs();
  const auto e = EvaluateNanFilled(*cost, Blocks(c));
  ASSERT_TRUE(e.ok);
  const double expected[12] = {0.01, 0, 0, 0, -0.2, 0, 0, 0, 0.01, 0, 0, 0.3};
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(e.residuals[i], expected[i], 1e-9) << "residual " << i;
}

TEST(SpatialProcessFactorTest, GradientCheckAtSingularPoints) {
  ceres::EigenQuaternionManifold qm;
  const double dt_s = 0.05;
  ConstantVelocity3dOptions model;
  const SpatialProcessFactor::SqrtInformation S =
      SpatialProcessFactor::ProcessSqrtInformation(model, dt_s);
  std::unique_ptr<ceres::CostFunction> cost(SpatialProcessFactor::Create(dt_s, S));
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &qm,     nullptr, nullptr,
                                                         nullptr, &qm,     nullptr, nullptr};
  for (const Eigen::Vector4d& q0 : TestRotations()) {
    for (const Eigen::Vector3d& w0 :
         {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-9, 0, 0), Eigen::Vector3d(2.0, -1.0, 0.5)}) {
      // At the prediction (a zero rotation residual: Log at identity) and off it.
      ProcessCase c = ExactProcessCase(q0, w0, dt_s);
      EXPECT_TRUE(GradientsMatch(*cost, manifolds, Blocks(c), 1e-6))
          << "q0 " << q0.transpose() << " w0 " << w0.transpose();
      const Eigen::Quaterniond off(Eigen::Map<const Eigen::Quaterniond>(c.q1.data()) *
                                   QuaternionExp(Eigen::Vector3d(0.02, -0.03, 0.01)));
      c.q1 = off.coeffs();
      c.p1 += Eigen::Vector3d(0.001, 0.002, -0.001);
      c.w1 += Eigen::Vector3d(0.1, 0.0, -0.1);
      EXPECT_TRUE(GradientsMatch(*cost, manifolds, Blocks(c), 1e-6))
          << "off: q0 " << q0.transpose() << " w0 " << w0.transpose();
    }
  }
}

TEST(SpatialProcessFactorTest, SqrtInformationWhitensTheNonDiagonalNoise) {
  ConstantVelocity3dOptions model;
  model.linear_acceleration_noise_mps2_sqrt_s = 1.5;
  model.angular_acceleration_noise_radps2_sqrt_s = 4.0;
  const double dt_s = 0.02;
  const SpatialProcessFactor::SqrtInformation S =
      SpatialProcessFactor::ProcessSqrtInformation(model, dt_s);
  Eigen::Matrix<double, 12, 12> covariance = Eigen::Matrix<double, 12, 12>::Zero();
  covariance.topLeftCorner<6, 6>() = IntegratedRandomWalkCovariance(1.5 * 1.5, dt_s);
  covariance.bottomRightCorner<6, 6>() = IntegratedRandomWalkCovariance(16.0, dt_s);
  // S^T S == Q^-1, i.e. S Q S^T == I.
  const Eigen::Matrix<double, 12, 12> whitened = S * covariance * S.transpose();
  EXPECT_LT((whitened - Eigen::Matrix<double, 12, 12>::Identity()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT(std::abs(covariance(0, 3)), 0.0);  // really non-diagonal
}

TEST(SpatialMarginalizationPriorTest, TangentMinusInvertsTheManifoldPlus) {
  ceres::EigenQuaternionManifold qm;
  for (const Eigen::Vector4d& q0 : TestRotations()) {
    for (const Eigen::Vector3d& delta :
         {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-10, 0, 0), Eigen::Vector3d(0.1, -0.2, 0.05),
          Eigen::Vector3d(0, 0, kPi / 2 - 1e-4)}) {
      Eigen::Vector4d q;
      ASSERT_TRUE(qm.Plus(q0.data(), delta.data(), q.data()));
      const Eigen::Quaterniond q0_eigen(q0[3], q0[0], q0[1], q0[2]);
      const Eigen::Vector3d back = EigenQuaternionTangentMinus(q.data(), q0_eigen);
      EXPECT_LT((back - delta).norm(), 1e-9) << "q0 " << q0.transpose() << " delta " << delta.transpose();
    }
  }
}

TEST(SpatialMarginalizationPriorTest, ValueAndGradientCheck) {
  using Kind = SpatialMarginalizationPrior::BlockKind;
  ceres::EigenQuaternionManifold qm;
  Eigen::MatrixXd J(6, 6);
  J << 2, 0.5, 0, 0, 0.1, 0,
       0, 3, 0.2, 0, 0, 0,
       0, 0, 1, 0.3, 0, 0,
       0, 0, 0, 4, 0.5, 0.1,
       0, 0, 0, 0, 5, 0.2,
       0, 0, 0, 0, 0, 6;
  Eigen::VectorXd r0(6);
  r0 << 0.1, -0.2, 0.3, -0.4, 0.5, -0.6;
  for (const Eigen::Vector4d& q0 : TestRotations()) {
    const Eigen::Vector4d p0(1.0, 2.0, 3.0, 0.0);
    std::unique_ptr<ceres::CostFunction> cost(
        SpatialMarginalizationPrior::Create({Kind::kEuclidean3, Kind::kQuaternion}, {p0, q0}, J, r0));
    // At x0 the residual is r0.
    auto e = EvaluateNanFilled(*cost, {p0.data(), q0.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(e.residuals[i], r0[i], 1e-12);
    EXPECT_TRUE(GradientsMatch(*cost, {nullptr, &qm}, {p0.data(), q0.data()}, 1e-7));
    const Eigen::Vector3d delta(0.05, -0.02, 0.03);
    Eigen::Vector4d q;
    ASSERT_TRUE(qm.Plus(q0.data(), delta.data(), q.data()));
    const Eigen::Vector4d p = p0 + Eigen::Vector4d(0.01, 0.0, -0.01, 0.0);
    EXPECT_TRUE(GradientsMatch(*cost, {nullptr, &qm}, {p.data(), q.data()}, 1e-7));
    e = EvaluateNanFilled(*cost, {p.data(), q.data()});
    Eigen::VectorXd dx(6);
    dx << 0.01, 0.0, -0.01, delta;
    const Eigen::VectorXd expected = r0 + J * dx;
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(e.residuals[i], expected[i], 1e-12);
  }
}

// A variable with only a prior: the solve lands where J (x [-] x0) = -r0.
TEST(SpatialMarginalizationPriorTest, PriorOnlyVariableSolvesToItsMean) {
  using Kind = SpatialMarginalizationPrior::BlockKind;
  const Eigen::Vector4d q0 = Q(Eigen::Vector3d(0.0, kPi - 1e-3, 0.0));  // near pi
  const Eigen::MatrixXd J = Eigen::MatrixXd::Identity(3, 3) * 10.0;
  const Eigen::Vector3d r0(0.5, -1.0, 0.2);  // mean at delta = -r0 / 10
  Eigen::Vector4d q = q0;
  ceres::EigenQuaternionManifold* qm = new ceres::EigenQuaternionManifold;
  ceres::Problem problem;
  problem.AddParameterBlock(q.data(), 4, qm);
  problem.AddResidualBlock(SpatialMarginalizationPrior::Create({Kind::kQuaternion}, {q0}, J, r0),
                           nullptr, q.data());
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  EXPECT_LT(summary.final_cost, 1e-16);
  const Eigen::Vector3d delta =
      EigenQuaternionTangentMinus(q.data(), Eigen::Quaterniond(q0[3], q0[0], q0[1], q0[2]));
  EXPECT_LT((delta + r0 / 10.0).norm(), 1e-9) << delta.transpose();
}

}  // namespace
}  // namespace mocap
