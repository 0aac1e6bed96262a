// The factors of the spatial model (ConstantVelocity3dModel): its state
// manifold, the process factor, the marker observation factor and the layout
// factors (distance, gauge). Expected values are computed here with
// Eigen::AngleAxisd, not with the model's QuaternionExp / QuaternionLog.
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "cost_functions/marker_observation_factor.h"
#include "cost_functions/process_factor.h"
#include "cost_functions/marker_distance_factor.h"
#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"
#include "factor_test_util.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "spatial_test_util.h"

namespace mocap {
namespace {

using testing_util::Cv3dState;
using testing_util::Cv3dTangent;
using testing_util::EvaluateNanFilled;
using testing_util::ExpByAngleAxis;
using testing_util::GradientsMatch;
using testing_util::LogByAngleAxis;
using testing_util::MakeCv3dState;
using testing_util::NumericJacobian;
using testing_util::QuaternionOf;
using testing_util::TestRotations;

using Cv = ConstantVelocity3dModel;
using CvManifold = StateManifold<Cv>;
using Matrix12 = Eigen::Matrix<double, 12, 12>;

// Row-major PlusJacobian (13 x 12) and MinusJacobian (12 x 13) as Eigen matrices.
Eigen::MatrixXd PlusJacobianOf(const Cv3dState& x) {
  Eigen::Matrix<double, 13, 12, Eigen::RowMajor> j;
  j.setConstant(std::numeric_limits<double>::quiet_NaN());
  EXPECT_TRUE(CvManifold().PlusJacobian(x.data(), j.data()));
  return j;
}
Eigen::MatrixXd MinusJacobianOf(const Cv3dState& x) {
  Eigen::Matrix<double, 12, 13, Eigen::RowMajor> j;
  j.setConstant(std::numeric_limits<double>::quiet_NaN());
  EXPECT_TRUE(CvManifold().MinusJacobian(x.data(), j.data()));
  return j;
}

Cv3dState GenericState(const Eigen::Quaterniond& q) {
  return MakeCv3dState(Eigen::Vector3d(0.1, 0.2, 0.3), q, Eigen::Vector3d(1.0, -0.5, 0.25),
                       Eigen::Vector3d(0.5, -1.0, 2.0));
}

// ---- The state manifold R^3 x SO(3) x R^6 (right, body-frame perturbation) ----

TEST(SpatialStateManifoldTest, SizesAndHandCheckedPlus) {
  const CvManifold manifold;
  EXPECT_EQ(manifold.AmbientSize(), 13);
  EXPECT_EQ(manifold.TangentSize(), 12);
  const Eigen::Quaterniond q0 = ExpByAngleAxis(Eigen::Vector3d(0.0, 0.0, kPi / 2));
  const Cv3dState x = GenericState(q0);
  Cv3dTangent delta;
  delta << 0.01, -0.02, 0.03, /* dtheta, body */ 0.3, 0.0, 0.0, 0.1, 0.2, 0.3, -0.1, -0.2, -0.3;
  Cv3dState y;
  y.setConstant(std::numeric_limits<double>::quiet_NaN());
  ASSERT_TRUE(manifold.Plus(x.data(), delta.data(), y.data()));
  ASSERT_TRUE(y.allFinite());
  EXPECT_NEAR(y[0], 0.11, 1e-15);
  EXPECT_NEAR(y[1], 0.18, 1e-15);
  EXPECT_NEAR(y[2], 0.33, 1e-15);
  EXPECT_NEAR(y[7], 1.1, 1e-15);
  EXPECT_NEAR(y[8], -0.3, 1e-15);
  EXPECT_NEAR(y[9], 0.55, 1e-15);
  EXPECT_NEAR(y[10], 0.4, 1e-15);
  EXPECT_NEAR(y[11], -1.2, 1e-15);
  EXPECT_NEAR(y[12], 1.7, 1e-15);
  // A rotation about the BODY x axis after turning 90 deg about world z is a
  // rotation about world y: R(y) = Rz(90) Rx(0.3) maps body x to world y and
  // body y to world (0, cos 0.3, sin 0.3) rotated by Rz(90) = (-cos 0.3, 0, sin 0.3).
  const Eigen::Matrix3d R = QuaternionOf(y).toRotationMatrix();
  EXPECT_LT((R.col(0) - Eigen::Vector3d(0.0, 1.0, 0.0)).norm(), 1e-12);
  EXPECT_LT((R.col(1) - Eigen::Vector3d(-std::cos(0.3), 0.0, std::sin(0.3))).norm(), 1e-12);
  EXPECT_NEAR(QuaternionOf(y).norm(), 1.0, 1e-15);
}

TEST(SpatialStateManifoldTest, HandCheckedMinusTakesTheShorterRotation) {
  const CvManifold manifold;
  const Eigen::Quaterniond q0 = ExpByAngleAxis(Eigen::Vector3d(0.4, -0.9, 0.3));
  const Cv3dState x = GenericState(q0);
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 2.0, -2.0) / 3.0;
  for (const double angle : {0.2, kPi - 1e-3, kPi + 0.1, -0.05}) {
    Cv3dState y = x;
    y.segment<3>(Cv::kP) += Eigen::Vector3d(0.5, 0.0, -0.5);
    y.segment<3>(Cv::kW) += Eigen::Vector3d(0.0, 1.0, 0.0);
    y.segment<4>(Cv::kQ) = (q0 * Eigen::AngleAxisd(angle, axis)).coeffs();
    Cv3dTangent d;
    d.setConstant(std::numeric_limits<double>::quiet_NaN());
    ASSERT_TRUE(manifold.Minus(y.data(), x.data(), d.data()));
    ASSERT_TRUE(d.allFinite());
    // The rotation angle of the result is in [0, pi]: pi + 0.1 about axis is
    // pi - 0.1 about -axis.
    const double shorter = angle > kPi ? angle - 2.0 * kPi : angle;
    const Eigen::Vector3d expected_rotation = shorter * axis;
    EXPECT_LT((d.segment<3>(kErrRotation) - expected_rotation).norm(), 1e-9) << "angle " << angle;
    EXPECT_LT((d.segment<3>(kErrPosition) - Eigen::Vector3d(0.5, 0.0, -0.5)).norm(), 1e-15);
    EXPECT_LT(d.segment<3>(kErrVelocity).norm(), 1e-15);
    EXPECT_LT((d.segment<3>(kErrAngularVelocity) - Eigen::Vector3d(0.0, 1.0, 0.0)).norm(), 1e-15);
    // -q is the same rotation: the same difference.
    Cv3dState y_negated = y;
    y_negated.segment<4>(Cv::kQ) = -y.segment<4>(Cv::kQ);
    Cv3dTangent d_negated;
    ASSERT_TRUE(manifold.Minus(y_negated.data(), x.data(), d_negated.data()));
    EXPECT_LT((d_negated - d).norm(), 1e-9) << "angle " << angle;
  }
}

TEST(SpatialStateManifoldTest, RoundTripsAtSingularPoints) {
  const CvManifold manifold;
  const std::vector<Eigen::Vector3d> rotation_deltas = {
      Eigen::Vector3d::Zero(),
      Eigen::Vector3d(1e-10, 0.0, 0.0),
      Eigen::Vector3d(1e-8, -2e-8, 3e-9),
      Eigen::Vector3d(0.1, -0.2, 0.05),
      Eigen::Vector3d(0.0, 0.0, kPi / 2 - 1e-4),
      Eigen::Vector3d(0.0, kPi - 1e-4, 0.0),
      Eigen::Vector3d(1.0, -1.0, 1.0).normalized() * (kPi - 1e-3)};
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x = GenericState(q0);
    for (const Eigen::Vector3d& dtheta : rotation_deltas) {
      Cv3dTangent delta;
      delta << 0.01, 0.02, -0.03, dtheta, -0.5, 0.25, 0.0, 0.3, -0.3, 1e-9;
      Cv3dState y;
      ASSERT_TRUE(manifold.Plus(x.data(), delta.data(), y.data()));
      // Independently: q0 (x) Exp(dtheta) by AngleAxisd (as rotations: up to sign).
      const Eigen::Quaterniond expected_q = q0 * ExpByAngleAxis(dtheta);
      EXPECT_NEAR(std::abs(QuaternionOf(y).dot(expected_q)), 1.0, 1e-12);
      Cv3dTangent back;
      ASSERT_TRUE(manifold.Minus(y.data(), x.data(), back.data()));
      EXPECT_LT((back - delta).norm(), 1e-9)
          << "q0 " << q0.coeffs().transpose() << " dtheta " << dtheta.transpose();
      // And the other way: Plus(x, Minus(y, x)) == y (as rotations).
      Cv3dState again;
      ASSERT_TRUE(manifold.Plus(x.data(), back.data(), again.data()));
      EXPECT_NEAR(std::abs(QuaternionOf(again).dot(QuaternionOf(y))), 1.0, 1e-12);
      EXPECT_LT((again.segment<3>(Cv::kP) - y.segment<3>(Cv::kP)).norm(), 1e-15);
    }
  }
}

TEST(SpatialStateManifoldTest, JacobiansMatchNumericDifferences) {
  const CvManifold manifold;
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x = GenericState(q0);
    // PlusJacobian = d Plus(x, delta) / d delta at 0.
    const Eigen::MatrixXd plus_jacobian = PlusJacobianOf(x);
    ASSERT_TRUE(plus_jacobian.allFinite());
    const Eigen::MatrixXd plus_numeric = NumericJacobian(
        [&](const double* delta, double* out) { manifold.Plus(x.data(), delta, out); },
        Eigen::VectorXd::Zero(12), 13);
    EXPECT_LT((plus_jacobian - plus_numeric).cwiseAbs().maxCoeff(), 1e-9)
        << "q0 " << q0.coeffs().transpose();
    // By hand: the quaternion rows are d (q0 (x) [dtheta / 2, 1]) / d dtheta,
    // column a = (q0 (x) [e_a / 2, 0]).coeffs(); the vector rows the identity.
    for (int a = 0; a < 3; ++a) {
      Eigen::Quaterniond pure(0.0, 0.0, 0.0, 0.0);
      pure.vec()[a] = 0.5;
      const Eigen::Vector4d column = (q0 * pure).coeffs();
      for (int r = 0; r < 4; ++r) {
        EXPECT_NEAR(plus_jacobian(Cv::kQ + r, kErrRotation + a), column[r], 1e-15);
      }
      EXPECT_EQ(plus_jacobian(Cv::kP + a, kErrPosition + a), 1.0);
      EXPECT_EQ(plus_jacobian(Cv::kV + a, kErrVelocity + a), 1.0);
      EXPECT_EQ(plus_jacobian(Cv::kW + a, kErrAngularVelocity + a), 1.0);
    }
    // MinusJacobian = d Minus(y, x) / d y at y = x.
    const Eigen::MatrixXd minus_jacobian = MinusJacobianOf(x);
    ASSERT_TRUE(minus_jacobian.allFinite());
    const Eigen::MatrixXd minus_numeric = NumericJacobian(
        [&](const double* y, double* out) { manifold.Minus(y, x.data(), out); },
        Eigen::VectorXd(x), 12);
    EXPECT_LT((minus_jacobian - minus_numeric).cwiseAbs().maxCoeff(), 1e-7)
        << "q0 " << q0.coeffs().transpose();
    // Minus inverts Plus to first order: MinusJacobian PlusJacobian = I.
    EXPECT_LT((minus_jacobian * plus_jacobian - Matrix12::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// MinusJacobianAt (the prior's d (x [-] x0) / dx away from x0) against numeric
// differences, with the relative rotation tiny, generic, near pi and exactly
// -q (the same rotation stored with the opposite sign).
TEST(SpatialStateManifoldTest, MinusJacobianAwayFromTheReference) {
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x0 = GenericState(q0);
    std::vector<Cv3dState> ys;
    for (const Eigen::Vector3d& relative :
         {Eigen::Vector3d(1e-9, 0.0, -1e-9), Eigen::Vector3d(0.3, 0.2, -0.1),
          Eigen::Vector3d(0.0, 0.0, kPi - 1e-3)}) {
      Cv3dState y = x0;
      y.segment<4>(Cv::kQ) = (q0 * ExpByAngleAxis(relative)).coeffs();
      y.segment<3>(Cv::kV) += Eigen::Vector3d(0.1, 0.0, 0.0);
      ys.push_back(y);
    }
    Cv3dState negated = x0;
    negated.segment<4>(Cv::kQ) = -x0.segment<4>(Cv::kQ);
    ys.push_back(negated);
    for (const Cv3dState& y : ys) {
      Eigen::Matrix<double, 12, 13, Eigen::RowMajor> jacobian;
      Cv3dTangent value;
      CvManifold::MinusJacobianAt(y.data(), x0.data(), jacobian.data(), value.data());
      ASSERT_TRUE(jacobian.allFinite());
      Cv3dTangent expected_value;
      Cv::Minus(y.data(), x0.data(), expected_value.data());
      EXPECT_LT((value - expected_value).norm(), 1e-15);
      const Eigen::MatrixXd numeric = NumericJacobian(
          [&](const double* in, double* out) { Cv::Minus(in, x0.data(), out); },
          Eigen::VectorXd(y), 12);
      // The tangent part (what the solver uses) must match: J * PlusJacobian(y).
      const Eigen::MatrixXd plus_jacobian = PlusJacobianOf(y);
      EXPECT_LT(((Eigen::MatrixXd(jacobian) - numeric) * plus_jacobian).cwiseAbs().maxCoeff(), 1e-6)
          << "q0 " << q0.coeffs().transpose() << " y.q " << y.segment<4>(Cv::kQ).transpose();
    }
  }
}

// ---- Process factor (constant_velocity_3d) ----

// x1 exactly at the prediction from x0, computed with AngleAxisd.
Cv3dState HandPrediction(const Cv3dState& x0, double dt_s) {
  Cv3dState x1 = x0;
  x1.segment<3>(Cv::kP) = x0.segment<3>(Cv::kP) + dt_s * x0.segment<3>(Cv::kV);
  x1.segment<4>(Cv::kQ) =
      (QuaternionOf(x0) * ExpByAngleAxis(dt_s * Eigen::Vector3d(x0.segment<3>(Cv::kW)))).coeffs();
  return x1;
}

// The step covariance by hand, tangent order (p, theta, v, w).
Matrix12 HandProcessCovariance(double qa, double qw, double dt_s) {
  Matrix12 q = Matrix12::Zero();
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const double dt3 = dt_s * dt_s * dt_s / 3.0, dt2 = dt_s * dt_s / 2.0;
  q.block<3, 3>(0, 0) = qa * dt3 * I;
  q.block<3, 3>(0, 6) = qa * dt2 * I;
  q.block<3, 3>(6, 0) = qa * dt2 * I;
  q.block<3, 3>(6, 6) = qa * dt_s * I;
  q.block<3, 3>(3, 3) = qw * dt3 * I;
  q.block<3, 3>(3, 9) = qw * dt2 * I;
  q.block<3, 3>(9, 3) = qw * dt2 * I;
  q.block<3, 3>(9, 9) = qw * dt_s * I;
  return q;
}

TEST(SpatialProcessFactorTest, BlocksAreTwoStates) {
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<Cv>::Create({}, 0.1, Matrix12::Identity()));
  EXPECT_EQ(cost->num_residuals(), 12);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 2u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 13);
  EXPECT_EQ(cost->parameter_block_sizes()[1], 13);
}

TEST(SpatialProcessFactorTest, ZeroAtThePredictionAndHandCheckedOffsets) {
  const double dt_s = 0.1;
  std::unique_ptr<ceres::CostFunction> cost(
      ProcessFactor<Cv>::Create({}, dt_s, Matrix12::Identity()));
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x0 = GenericState(q0);
    Cv3dState x1 = HandPrediction(x0, dt_s);
    auto e = EvaluateNanFilled(*cost, {x0.data(), x1.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (double r : e.residuals) EXPECT_NEAR(r, 0.0, 1e-9);
    // -q1 is the same rotation: still zero (the shorter rotation is taken).
    x1.segment<4>(Cv::kQ) = -x1.segment<4>(Cv::kQ);
    e = EvaluateNanFilled(*cost, {x0.data(), x1.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (double r : e.residuals) EXPECT_NEAR(r, 0.0, 1e-9);
  }
  // Offsets, tangent order (p, theta, v, w): e_p = +1 cm along x, e_theta =
  // 0.01 rad about the body z of the prediction, e_v = -0.2 m/s along y,
  // e_w = +0.3 rad/s about z.
  const Cv3dState x0 = GenericState(TestRotations()[2]);
  Cv3dState x1 = HandPrediction(x0, dt_s);
  x1[Cv::kP + 0] += 0.01;
  x1[Cv::kV + 1] -= 0.2;
  x1[Cv::kW + 2] += 0.3;
  x1.segment<4>(Cv::kQ) =
      (QuaternionOf(x1) * Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitZ())).coeffs();
  const double expected[12] = {0.01, 0, 0, 0, 0, 0.01, 0, -0.2, 0, 0, 0, 0.3};
  const auto e = EvaluateNanFilled(*cost, {x0.data(), x1.data()});
  ASSERT_TRUE(e.ok);
  ASSERT_TRUE(e.AllFinite());
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(e.residuals[i], expected[i], 1e-9) << "residual " << i;
  // With S = diag(1..12) each residual is scaled by its row.
  Matrix12 S = Matrix12::Zero();
  for (int i = 0; i < 12; ++i) S(i, i) = i + 1.0;
  std::unique_ptr<ceres::CostFunction> scaled(ProcessFactor<Cv>::Create({}, dt_s, S));
  const auto es = EvaluateNanFilled(*scaled, {x0.data(), x1.data()});
  ASSERT_TRUE(es.ok);
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(es.residuals[i], (i + 1.0) * expected[i], 1e-9);
  // Hand-checked Jacobian entries: d e_p / d p_k1 = I, d e_p / d v_k = -dt I,
  // d e_v / d v_k1 = I, d e_w / d w_k = -I (ambient columns).
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(e.J(1, kErrPosition + a, Cv::kP + a, 13), 1.0, 1e-12);
    EXPECT_NEAR(e.J(0, kErrPosition + a, Cv::kV + a, 13), -dt_s, 1e-12);
    EXPECT_NEAR(e.J(1, kErrVelocity + a, Cv::kV + a, 13), 1.0, 1e-12);
    EXPECT_NEAR(e.J(0, kErrAngularVelocity + a, Cv::kW + a, 13), -1.0, 1e-12);
    EXPECT_NEAR(e.J(0, kErrVelocity + a, Cv::kP + a, 13), 0.0, 1e-12);
  }
}

TEST(SpatialProcessFactorTest, GradientCheckAtSingularPoints) {
  const CvManifold manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&manifold, &manifold};
  for (const double dt_s : {0.05, 1e-6}) {
    const ConstantVelocity3dOptions options;
    const Matrix12 S = ProcessSqrtInformation<Cv>(options, dt_s);
    ASSERT_TRUE(S.allFinite());
    std::unique_ptr<ceres::CostFunction> cost(ProcessFactor<Cv>::Create({}, dt_s, S));
    for (const Eigen::Quaterniond& q0 : TestRotations()) {
      for (const Eigen::Vector3d& w0 :
           {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-9, 0, 0), Eigen::Vector3d(2.0, -1.0, 0.5),
            Eigen::Vector3d(0.0, (kPi - 1e-3) / dt_s, 0.0)}) {
        Cv3dState x0 = GenericState(q0);
        x0.segment<3>(Cv::kW) = w0;
        // At the prediction (a zero rotation residual: Log at identity) ...
        Cv3dState x1 = HandPrediction(x0, dt_s);
        EXPECT_TRUE(GradientsMatch(*cost, manifolds, {x0.data(), x1.data()}, 1e-6))
            << "dt " << dt_s << " q0 " << q0.coeffs().transpose() << " w0 " << w0.transpose();
        auto e = EvaluateNanFilled(*cost, {x0.data(), x1.data()});
        ASSERT_TRUE(e.ok);
        ASSERT_TRUE(e.AllFinite());
        // ... at the prediction stored as -q (Log at -identity) ...
        Cv3dState x1_negated = x1;
        x1_negated.segment<4>(Cv::kQ) = -x1.segment<4>(Cv::kQ);
        EXPECT_TRUE(GradientsMatch(*cost, manifolds, {x0.data(), x1_negated.data()}, 1e-6))
            << "-q1: dt " << dt_s << " q0 " << q0.coeffs().transpose() << " w0 " << w0.transpose();
        // ... and off it.
        x1.segment<4>(Cv::kQ) =
            (QuaternionOf(x1) * ExpByAngleAxis(Eigen::Vector3d(0.02, -0.03, 0.01))).coeffs();
        x1.segment<3>(Cv::kP) += Eigen::Vector3d(0.001, 0.002, -0.001);
        x1.segment<3>(Cv::kW) += Eigen::Vector3d(0.1, 0.0, -0.1);
        EXPECT_TRUE(GradientsMatch(*cost, manifolds, {x0.data(), x1.data()}, 1e-6))
            << "off: dt " << dt_s << " q0 " << q0.coeffs().transpose() << " w0 " << w0.transpose();
        e = EvaluateNanFilled(*cost, {x0.data(), x1.data()});
        ASSERT_TRUE(e.ok);
        ASSERT_TRUE(e.AllFinite());
      }
    }
  }
}

// Two identical states over a tiny step: the error is (-v dt, -w dt, 0, 0)
// and its whitened square |r|^2 = e^T Q^-1 e with Q by hand.
TEST(SpatialProcessFactorTest, TinyStepWhitensTheHandCheckedError) {
  ConstantVelocity3dOptions options;
  options.linear_acceleration_noise_mps2_sqrt_s = 1.5;
  options.angular_acceleration_noise_radps2_sqrt_s = 4.0;
  for (const double dt_s : {1e-3, 1e-6}) {
    const Matrix12 S = ProcessSqrtInformation<Cv>(options, dt_s);
    std::unique_ptr<ceres::CostFunction> cost(ProcessFactor<Cv>::Create({}, dt_s, S));
    const Cv3dState x = GenericState(TestRotations()[2]);
    const auto e = EvaluateNanFilled(*cost, {x.data(), x.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    Cv3dTangent error = Cv3dTangent::Zero();
    error.segment<3>(kErrPosition) = -dt_s * x.segment<3>(Cv::kV);
    error.segment<3>(kErrRotation) = -dt_s * x.segment<3>(Cv::kW);
    const Eigen::Map<const Cv3dTangent> r(e.residuals.data());
    const Matrix12 Q = HandProcessCovariance(1.5 * 1.5, 16.0, dt_s);
    const double expected = error.dot(Q.ldlt().solve(error));
    EXPECT_NEAR(r.squaredNorm(), expected, 1e-6 * expected) << "dt " << dt_s;
  }
}

TEST(SpatialProcessFactorTest, SqrtInformationWhitensTheNonDiagonalNoise) {
  ConstantVelocity3dOptions options;
  options.linear_acceleration_noise_mps2_sqrt_s = 1.5;
  options.angular_acceleration_noise_radps2_sqrt_s = 4.0;
  for (const double dt_s : {0.02, 1e-6}) {
    const Matrix12 S = ProcessSqrtInformation<Cv>(options, dt_s);
    ASSERT_TRUE(S.allFinite());
    const Matrix12 Q = HandProcessCovariance(1.5 * 1.5, 16.0, dt_s);
    EXPECT_GT(Q(kErrPosition, kErrVelocity), 0.0);  // really non-diagonal
    EXPECT_GT(Q(kErrRotation + 2, kErrAngularVelocity + 2), 0.0);
    // S^T S == Q^-1, i.e. S Q S^T == I and S^T S Q == I.
    const Matrix12 whitened = S * Q * S.transpose();
    EXPECT_LT((whitened - Matrix12::Identity()).cwiseAbs().maxCoeff(), 1e-9) << "dt " << dt_s;
    const Matrix12 product = S.transpose() * S * Q;
    EXPECT_LT((product - Matrix12::Identity()).cwiseAbs().maxCoeff(), 1e-6) << "dt " << dt_s;
    // S couples position and velocity (it is not the diagonal approximation).
    EXPECT_GT(std::abs((S.transpose() * S)(kErrPosition, kErrVelocity)), 0.0);
    EXPECT_EQ((S.transpose() * S)(kErrPosition, kErrRotation), 0.0);
  }
}

// ---- Marker observation factor (MarkerObservationFactor<ConstantVelocity3dModel>) ----

TEST(SpatialMarkerObservationFactorTest, HandCheckedResidualsAndJacobians) {
  const Eigen::Matrix3d S = Eigen::Matrix3d::Identity() / 0.001;
  // Body turned 90 degrees about z: the marker on body x is on world y.
  const Cv3dState x = MakeCv3dState(Eigen::Vector3d(1.0, 2.0, 3.0),
                                    ExpByAngleAxis(Eigen::Vector3d(0.0, 0.0, kPi / 2)),
                                    Eigen::Vector3d(0.3, 0.0, 0.0), Eigen::Vector3d(0.0, 0.1, 0.0));
  const Eigen::Vector3d marker_body_m(0.1, 0.0, 0.0);
  std::unique_ptr<ceres::CostFunction> cost(
      MarkerObservationFactor<Cv>::Create(Eigen::Vector3d(1.0, 2.1, 3.002), S));
  ASSERT_EQ(cost->num_residuals(), 3);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 2u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 13);
  EXPECT_EQ(cost->parameter_block_sizes()[1], 3);
  const auto e = EvaluateNanFilled(*cost, {x.data(), marker_body_m.data()});
  ASSERT_TRUE(e.ok);
  ASSERT_TRUE(e.AllFinite());
  EXPECT_NEAR(e.residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(e.residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(e.residuals[2], -2.0, 1e-9);  // 2 mm below the measurement, whitened by 1 mm
  // d r / d p = S; velocities do not enter.
  const Eigen::Matrix3d R90 = (Eigen::Matrix3d() << 0, -1, 0, 1, 0, 0, 0, 0, 1).finished();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(e.J(0, r, Cv::kP + c, 13), S(r, c), 1e-9);
      EXPECT_EQ(e.J(0, r, Cv::kV + c, 13), 0.0);
      EXPECT_EQ(e.J(0, r, Cv::kW + c, 13), 0.0);
      // d r / d marker_body = S R(q).
      EXPECT_NEAR(e.J(1, r, c, 3), 1000.0 * R90(r, c), 1e-9);
    }
  }
  // Through the manifold, d r / d dtheta (body frame) = -S R [l]x: for l = 0.1 x,
  // dtheta x l = (0, 0.1 dtheta_z, -0.1 dtheta_y), rotated by R(90 deg about z)
  // (-0.1 dtheta_z, 0, -0.1 dtheta_y), whitened by 1000.
  const Eigen::Map<const Eigen::Matrix<double, 3, 13, Eigen::RowMajor>> j_state(e.jacobians[0].data());
  const Eigen::MatrixXd tangent = j_state * PlusJacobianOf(x);
  Eigen::Matrix3d expected_rotation = Eigen::Matrix3d::Zero();
  expected_rotation(0, 2) = -100.0;
  expected_rotation(2, 1) = -100.0;
  EXPECT_LT((tangent.block<3, 3>(0, kErrRotation) - expected_rotation).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(SpatialMarkerObservationFactorTest, GradientCheckThroughTheStateManifold) {
  const CvManifold manifold;
  // Non-diagonal information: whitening by S = L^T.
  Eigen::Matrix3d information;
  information << 4e6, 1e6, 0.0, 1e6, 3e6, 5e5, 0.0, 5e5, 2e6;
  const Eigen::Matrix3d S = SqrtInformation(information);
  EXPECT_LT((S.transpose() * S - information).cwiseAbs().maxCoeff(), 1e-6);
  const Eigen::Vector3d marker_body_m(0.05, -0.08, 0.12);
  for (const Eigen::Quaterniond& q : TestRotations()) {
    const Cv3dState x = MakeCv3dState(Eigen::Vector3d(0.3, -0.2, 1.1), q,
                                      Eigen::Vector3d(1.0, 0.0, 0.0), Eigen::Vector3d(0.0, 0.0, 1.0));
    std::unique_ptr<ceres::CostFunction> cost(
        MarkerObservationFactor<Cv>::Create(Eigen::Vector3d(0.35, -0.1, 1.05), S));
    EXPECT_TRUE(GradientsMatch(*cost, {&manifold, nullptr}, {x.data(), marker_body_m.data()}, 1e-7))
        << "q " << q.coeffs().transpose();
    const auto e = EvaluateNanFilled(*cost, {x.data(), marker_body_m.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    // The value by hand: S (R l + p - z).
    const Eigen::Vector3d expected =
        S * (q.toRotationMatrix() * marker_body_m + Eigen::Vector3d(0.3, -0.2, 1.1) -
             Eigen::Vector3d(0.35, -0.1, 1.05));
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(e.residuals[i], expected[i], 1e-6);
    // d r / d marker_body = S R.
    const Eigen::Matrix3d expected_layout = S * q.toRotationMatrix();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(e.J(1, r, c, 3), expected_layout(r, c), 1e-6);
    }
  }
}

// ---- The model's analytic Jacobians (kAnalyticJacobians) against autodiff ----

// Evaluates with only the Jacobian of block `only` requested (the other nullptr).
testing_util::Evaluation EvaluateOneJacobian(const ceres::CostFunction& cost,
                                             const std::vector<const double*>& parameters,
                                             int only) {
  testing_util::Evaluation e = EvaluateNanFilled(cost, parameters);
  std::vector<double*> jacobians(parameters.size(), nullptr);
  jacobians[only] = e.jacobians[only].data();
  for (auto& j : e.jacobians) std::fill(j.begin(), j.end(), std::numeric_limits<double>::quiet_NaN());
  std::fill(e.residuals.begin(), e.residuals.end(), std::numeric_limits<double>::quiet_NaN());
  e.ok = cost.Evaluate(parameters.data(), e.residuals.data(), jacobians.data());
  return e;
}

// residual_tolerance: the two compute the unwhitened error in different orders,
// so their residuals differ by rounding (~1e-16 m) times the whitening S.
::testing::AssertionResult SameEvaluation(const testing_util::Evaluation& a,
                                          const testing_util::Evaluation& b,
                                          const std::vector<int>& blocks,
                                          double residual_tolerance = 1e-12) {
  if (!a.ok || !b.ok) return ::testing::AssertionFailure() << "Evaluate returned false";
  for (size_t i = 0; i < a.residuals.size(); ++i) {
    if (!(std::abs(a.residuals[i] - b.residuals[i]) <=
          residual_tolerance * (1.0 + std::abs(b.residuals[i])))) {
      return ::testing::AssertionFailure()
             << "residual " << i << ": " << a.residuals[i] << " vs " << b.residuals[i];
    }
  }
  for (int block : blocks) {
    double scale = 1.0;
    for (double v : b.jacobians[block]) scale = std::max(scale, std::abs(v));
    for (size_t i = 0; i < a.jacobians[block].size(); ++i) {
      if (!(std::abs(a.jacobians[block][i] - b.jacobians[block][i]) <= 1e-12 * scale)) {
        return ::testing::AssertionFailure() << "block " << block << " entry " << i << ": "
                                             << a.jacobians[block][i] << " vs "
                                             << b.jacobians[block][i];
      }
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(SpatialAnalyticJacobiansTest, ProcessFactorEqualsAutoDiff) {
  for (const double dt_s : {0.05, 1e-6}) {
    const Matrix12 S = ProcessSqrtInformation<Cv>(ConstantVelocity3dOptions{}, dt_s);
    std::unique_ptr<ceres::CostFunction> analytic(ProcessFactor<Cv>::Create({}, dt_s, S));
    std::unique_ptr<ceres::CostFunction> autodiff(ProcessFactor<Cv>::CreateAutoDiff({}, dt_s, S));
    const double tolerance = 1e-14 * S.cwiseAbs().maxCoeff();
    for (const Eigen::Quaterniond& q0 : TestRotations()) {
      for (const Eigen::Vector3d& w0 :
           {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-9, 0, 0), Eigen::Vector3d(2.0, -1.0, 0.5),
            Eigen::Vector3d(0.0, (kPi - 1e-3) / dt_s, 0.0)}) {
        Cv3dState x0 = GenericState(q0);
        x0.segment<3>(Cv::kW) = w0;
        const Cv3dState at = HandPrediction(x0, dt_s);
        Cv3dState negated = at;
        negated.segment<4>(Cv::kQ) = -at.segment<4>(Cv::kQ);
        Cv3dState off = at;
        off.segment<4>(Cv::kQ) =
            (QuaternionOf(at) * ExpByAngleAxis(Eigen::Vector3d(0.02, -0.03, 0.01))).coeffs();
        off.segment<3>(Cv::kV) += Eigen::Vector3d(0.1, 0.0, -0.1);
        // Large residual rotations (1 rad, pi - 1e-3, and pi + 1e-3, which Log
        // wraps to the shorter rotation through w < 0), each also as -q, and one
        // quaternion off the unit sphere (the Jacobians must hold there too).
        std::vector<Cv3dState> far;
        for (const double angle : {1.0, kPi - 1e-3, kPi + 1e-3}) {
          Cv3dState x = at;
          x.segment<4>(Cv::kQ) =
              (QuaternionOf(at) * ExpByAngleAxis(angle * Eigen::Vector3d(0.6, -0.48, 0.64))).coeffs();
          far.push_back(x);
          x.segment<4>(Cv::kQ) = -x.segment<4>(Cv::kQ);
          far.push_back(x);
        }
        Cv3dState scaled = off;
        scaled.segment<4>(Cv::kQ) *= 1.01;
        far.push_back(scaled);
        std::vector<const Cv3dState*> cases = {&at, &negated, &off};
        for (const Cv3dState& x : far) cases.push_back(&x);
        for (const Cv3dState* x1 : cases) {
          const std::vector<const double*> blocks = {x0.data(), x1->data()};
          EXPECT_TRUE(SameEvaluation(EvaluateNanFilled(*analytic, blocks),
                                     EvaluateNanFilled(*autodiff, blocks), {0, 1}, tolerance))
              << "dt " << dt_s << " q0 " << q0.coeffs().transpose() << " w0 " << w0.transpose()
              << " q1 " << x1->segment<4>(Cv::kQ).transpose();
          // One Jacobian requested at a time (the other pointer nullptr).
          for (int only : {0, 1}) {
            const auto a = EvaluateOneJacobian(*analytic, blocks, only);
            EXPECT_TRUE(SameEvaluation(a, EvaluateNanFilled(*autodiff, blocks), {only}, tolerance));
          }
          // Residuals only.
          std::vector<double> residuals(12, std::numeric_limits<double>::quiet_NaN());
          ASSERT_TRUE(analytic->Evaluate(blocks.data(), residuals.data(), nullptr));
          const auto reference = EvaluateNanFilled(*autodiff, blocks);
          for (int i = 0; i < 12; ++i) {
            EXPECT_NEAR(residuals[i], reference.residuals[i], tolerance * (1.0 + std::abs(residuals[i])));
          }
        }
      }
    }
  }
}

TEST(SpatialAnalyticJacobiansTest, MarkerObservationFactorEqualsAutoDiff) {
  Eigen::Matrix3d information;
  information << 4e6, 1e6, 0.0, 1e6, 3e6, 5e5, 0.0, 5e5, 2e6;
  const Eigen::Matrix3d S = SqrtInformation(information);
  const Eigen::Vector3d z(0.35, -0.1, 1.05);
  std::unique_ptr<ceres::CostFunction> analytic(MarkerObservationFactor<Cv>::Create(z, S));
  std::unique_ptr<ceres::CostFunction> autodiff(MarkerObservationFactor<Cv>::CreateAutoDiff(z, S));
  for (const Eigen::Quaterniond& q : TestRotations()) {
    for (const Eigen::Vector3d& marker_body_m :
         {Eigen::Vector3d(0.05, -0.08, 0.12), Eigen::Vector3d(0.0, 0.0, 0.0),
          Eigen::Vector3d(-0.2, 0.0, 0.0)}) {
      const Cv3dState x = MakeCv3dState(Eigen::Vector3d(0.3, -0.2, 1.1), q,
                                        Eigen::Vector3d(1.0, 0.0, 0.0), Eigen::Vector3d(0.0, 0.0, 1.0));
      const std::vector<const double*> blocks = {x.data(), marker_body_m.data()};
      EXPECT_TRUE(SameEvaluation(EvaluateNanFilled(*analytic, blocks),
                                 EvaluateNanFilled(*autodiff, blocks), {0, 1}))
          << "q " << q.coeffs().transpose() << " l " << marker_body_m.transpose();
      for (int only : {0, 1}) {
        EXPECT_TRUE(SameEvaluation(EvaluateOneJacobian(*analytic, blocks, only),
                                   EvaluateNanFilled(*autodiff, blocks), {only}));
      }
    }
  }
}

// ---- Layout factors (marker_distance_factor.h) ----

TEST(SpatialDistanceAndGaugeFactorTest, DistanceFactorHandCheckedAndGradients) {
  // a - b = (0.2, 0.3, 0.6): |a - b| = 0.7 exactly (4 + 9 + 36 = 49).
  const Eigen::Vector3d a(0.3, 0.1, 0.5), b(0.1, -0.2, -0.1);
  std::unique_ptr<ceres::CostFunction> cost(MarkerDistanceFactorOf<3>::Create(0.65, 0.001));
  const auto e = EvaluateNanFilled(*cost, {a.data(), b.data()});
  ASSERT_TRUE(e.ok);
  ASSERT_TRUE(e.AllFinite());
  EXPECT_NEAR(e.residuals[0], 50.0, 1e-9);
  const double unit[3] = {2.0 / 7.0, 3.0 / 7.0, 6.0 / 7.0};
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(e.J(0, 0, c, 3), 1000.0 * unit[c], 1e-9);
    EXPECT_NEAR(e.J(1, 0, c, 3), -1000.0 * unit[c], 1e-9);
  }
  EXPECT_TRUE(GradientsMatch(*cost, {nullptr, nullptr}, {a.data(), b.data()}));
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> uniform(-0.3, 0.3);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Vector3d p(uniform(rng), uniform(rng), uniform(rng));
    const Eigen::Vector3d q(uniform(rng), uniform(rng), uniform(rng));
    EXPECT_TRUE(GradientsMatch(*cost, {nullptr, nullptr}, {p.data(), q.data()}));
  }
  // Coincident markers: finite, a zero subgradient.
  const auto c = EvaluateNanFilled(*cost, {a.data(), a.data()});
  ASSERT_TRUE(c.ok);
  ASSERT_TRUE(c.AllFinite());
  EXPECT_NEAR(c.residuals[0], -650.0, 1e-9);
  for (const auto& j : c.jacobians) for (double v : j) EXPECT_EQ(v, 0.0);
  // Just apart (1 nm along z): the unit direction over the stddev.
  const Eigen::Vector3d apart = a + Eigen::Vector3d(0.0, 0.0, 1e-9);
  const auto n = EvaluateNanFilled(*cost, {apart.data(), a.data()});
  ASSERT_TRUE(n.ok);
  ASSERT_TRUE(n.AllFinite());
  EXPECT_NEAR(n.J(0, 0, 2, 3), 1000.0, 1e-3);
  EXPECT_NEAR(n.J(0, 0, 0, 3), 0.0, 1e-3);
}

TEST(SpatialDistanceAndGaugeFactorTest, GaugeHoldsTheRigidMotionOfTheLayout) {
  const std::vector<Eigen::Vector3d> l0 = {
      {0.1, 0.0, 0.01}, {-0.03, 0.08, -0.02}, {-0.04, -0.07, 0.0}, {0.01, 0.02, 0.06}};
  EXPECT_TRUE(LayoutGaugeFactorOf<3>::CanHold(l0));
  EXPECT_FALSE(LayoutGaugeFactorOf<3>::CanHold({{0, 0, 0}, {0.1, 0, 0}, {0.2, 0, 0}}));
  EXPECT_FALSE(LayoutGaugeFactorOf<3>::CanHold({{0, 0, 0}, {0.1, 0, 0}}));
  constexpr double kStddevM = 1e-3;
  std::unique_ptr<ceres::CostFunction> cost(LayoutGaugeFactorOf<3>::Create(l0, kStddevM));
  ASSERT_EQ(cost->num_residuals(), 6);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 4u);
  // Centroid (0.01, 0.0075, 0.0125) and rms radius by hand.
  const Eigen::Vector3d centroid0(0.04 / 4.0, 0.03 / 4.0, 0.05 / 4.0);
  double rms0 = 0.0;
  for (const Eigen::Vector3d& l : l0) rms0 += (l - centroid0).squaredNorm() / 4.0;
  rms0 = std::sqrt(rms0);
  std::vector<const double*> calibrated;
  for (const Eigen::Vector3d& l : l0) calibrated.push_back(l.data());
  const auto at_calibration = EvaluateNanFilled(*cost, calibrated);
  ASSERT_TRUE(at_calibration.ok);
  ASSERT_TRUE(at_calibration.AllFinite());
  for (double r : at_calibration.residuals) EXPECT_NEAR(r, 0.0, 1e-12);
  // Moved rigidly by a small rotation phi and a shift t: r = [t; rho0 phi] / stddev
  // to first order (phi = 1e-4 rad: second-order terms ~1e-8 m).
  const Eigen::Vector3d phi(1e-4, -2e-4, 0.5e-4), shift(0.002, -0.001, 0.0005);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix();
  std::vector<Eigen::Vector3d> moved;
  for (const Eigen::Vector3d& l : l0) moved.push_back(R * (l - centroid0) + centroid0 + shift);
  std::vector<const double*> blocks;
  for (const Eigen::Vector3d& l : moved) blocks.push_back(l.data());
  const auto e = EvaluateNanFilled(*cost, blocks);
  ASSERT_TRUE(e.ok);
  ASSERT_TRUE(e.AllFinite());
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(e.residuals[i], shift(i) / kStddevM, 1e-9);
    EXPECT_NEAR(e.residuals[3 + i], rms0 * phi(i) / kStddevM, 1e-4);
  }
  EXPECT_TRUE(GradientsMatch(*cost, std::vector<const ceres::Manifold*>(4, nullptr), blocks));
  // A change of shape with no net rotation (one marker pushed along its radius) leaves it at 0.
  std::vector<Eigen::Vector3d> stretched = l0;
  stretched[0] += 0.01 * (l0[0] - centroid0).normalized();
  for (Eigen::Vector3d& l : stretched) l -= 0.01 * (l0[0] - centroid0).normalized() / 4.0;
  std::vector<const double*> stretched_blocks;
  for (const Eigen::Vector3d& l : stretched) stretched_blocks.push_back(l.data());
  const auto z = EvaluateNanFilled(*cost, stretched_blocks);
  ASSERT_TRUE(z.ok);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(z.residuals[i], 0.0, 1e-9) << i;
}

}  // namespace
}  // namespace mocap
