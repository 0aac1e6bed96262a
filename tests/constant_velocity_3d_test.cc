#include "mocap/model/constant_velocity_3d.h"

#include <cmath>
#include <random>
#include <string>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "mocap/core/math.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/tangent_linearization.h"

namespace mocap {
namespace {

using Cv = ConstantVelocity3dModel;
using State = Eigen::Matrix<double, Cv::kStateSize, 1>;

State GenericState() {
  SpatialState s;
  s.position_world_m = Eigen::Vector3d(0.3, -1.2, 0.9);
  s.q_world_body = QuaternionExp(Eigen::Vector3d(0.4, -0.7, 1.1));
  s.velocity_world_mps = Eigen::Vector3d(0.5, 0.2, -0.3);
  s.angular_velocity_body_radps = Eigen::Vector3d(1.3, -0.4, 2.2);
  return Cv::FromSpatialState(s);
}

State Predict(const State& x, double dt_s) {
  State next;
  Cv::Predict(x.data(), nullptr, {}, dt_s, next.data());
  return next;
}
State Plus(const State& x, const ErrorStateVector& d) {
  State out;
  Cv::Plus(x.data(), d.data(), out.data());
  return out;
}
ErrorStateVector Minus(const State& y, const State& x) {
  ErrorStateVector d;
  Cv::Minus(y.data(), x.data(), d.data());
  return d;
}
Eigen::Quaterniond Rotation(const State& x) { return Cv::ToSpatialState(x.data()).q_world_body; }

// Numerical tangent Jacobian of the step: column j is
// (f(x [+] h e_j) [-] f(x) - f(x [+] -h e_j) [-] f(x)) / (2 h).
ErrorStateMatrix NumericTransition(const State& x, double dt_s) {
  constexpr double h = 1e-6;
  ErrorStateMatrix F;
  const State centre = Predict(x, dt_s);
  for (int j = 0; j < kErrorStateSize; ++j) {
    ErrorStateVector d = ErrorStateVector::Zero();
    d[j] = h;
    F.col(j) = (Minus(Predict(Plus(x, d), dt_s), centre) - Minus(Predict(Plus(x, -d), dt_s), centre)) /
               (2 * h);
  }
  return F;
}

// The closed form of constant_velocity_3d.h: dtheta' = Exp(w dt)^T dtheta +
// Jr(w dt) dt dw, dp' = dp + dt dv (the test's oracle of the filter's F).
Eigen::Matrix3d RightJacobianSo3(const Eigen::Vector3d& phi_rad) {
  const double angle = phi_rad.norm();
  const Eigen::Matrix3d K = SkewSymmetric(phi_rad);
  if (angle < 1e-6) return Eigen::Matrix3d::Identity() - 0.5 * K + K * K / 6.0;
  const double a2 = angle * angle;
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(angle)) / a2 * K +
         (angle - std::sin(angle)) / (a2 * angle) * K * K;
}
ErrorStateMatrix ClosedFormTransition(const State& x, double dt_s) {
  ErrorStateMatrix F = ErrorStateMatrix::Identity();
  const Eigen::Vector3d phi = Cv::ToSpatialState(x.data()).angular_velocity_body_radps * dt_s;
  F.block<3, 3>(kErrPosition, kErrVelocity) = dt_s * Eigen::Matrix3d::Identity();
  F.block<3, 3>(kErrRotation, kErrRotation) = QuaternionExp(phi).toRotationMatrix().transpose();
  F.block<3, 3>(kErrRotation, kErrAngularVelocity) = dt_s * RightJacobianSo3(phi);
  return F;
}

TEST(ConstantVelocity3dTest, StepIsHandCheckable) {
  SpatialState s;
  s.position_world_m = Eigen::Vector3d(1.0, 2.0, 3.0);
  s.velocity_world_mps = Eigen::Vector3d(0.5, -1.0, 2.0);
  s.angular_velocity_body_radps = Eigen::Vector3d(0.0, 0.0, 1.0);
  const SpatialState next = Cv::ToSpatialState(Predict(Cv::FromSpatialState(s), 0.5).data());
  EXPECT_NEAR((next.position_world_m - Eigen::Vector3d(1.25, 1.5, 4.0)).norm(), 0.0, 1e-12);
  // Identity turned by w dt = 0.5 rad about z.
  const Eigen::Quaterniond expected(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));
  EXPECT_NEAR(next.q_world_body.angularDistance(expected), 0.0, 1e-12);
  EXPECT_EQ(next.velocity_world_mps, s.velocity_world_mps);
  EXPECT_EQ(next.angular_velocity_body_radps, s.angular_velocity_body_radps);
  // The angular velocity is in the body frame: q' = q Exp(w dt), not Exp(w dt) q.
  s.q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitX()));
  const SpatialState turned = Cv::ToSpatialState(Predict(Cv::FromSpatialState(s), 0.5).data());
  const Eigen::Quaterniond body_expected = s.q_world_body * expected;
  EXPECT_NEAR(turned.q_world_body.angularDistance(body_expected), 0.0, 1e-12);
  EXPECT_GT(turned.q_world_body.angularDistance(expected * s.q_world_body), 0.1);
}

// The filter's F, derived from the window's process residual
// (TangentLinearization), against numeric differences of the step and against
// the closed form; its Q is the model's process covariance (B = I in 3D).
TEST(ConstantVelocity3dTest, FilterTransitionMatchesNumericAndClosedForm) {
  const double dt_s = 0.05;
  const State generic = GenericState();
  State identity = generic;
  identity.segment<4>(Cv::kQ) = Eigen::Quaterniond::Identity().coeffs();
  State near_pi = generic;
  near_pi.segment<4>(Cv::kQ) = QuaternionExp(Eigen::Vector3d(0.0, 0.0, kPi - 1e-4)).coeffs();
  State still = generic;
  still.segment<3>(Cv::kW).setZero();  // Exp at exactly zero
  const ConstantVelocity3dOptions options;
  for (const State& x : {generic, identity, near_pi, still}) {
    State next;
    ErrorStateMatrix F, Q;
    TangentLinearization<Cv>::Step(x.data(), nullptr, {}, options, dt_s, next.data(), &F, &Q);
    const ErrorStateMatrix numeric = NumericTransition(x, dt_s);
    EXPECT_LT((F - numeric).cwiseAbs().maxCoeff(), 1e-7) << "F\n" << F << "\nnumeric\n" << numeric;
    EXPECT_LT((F - ClosedFormTransition(x, dt_s)).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((Q - ConstantVelocity3dProcessNoise(options, dt_s)).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT(Minus(next, Predict(x, dt_s)).norm(), 1e-15);
  }
}

TEST(ConstantVelocity3dTest, RightJacobianOracleMatchesDefinition) {
  for (const Eigen::Vector3d& phi : {Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(1e-8, 0, 0),
                                     Eigen::Vector3d(0.5, -1.0, 0.7), Eigen::Vector3d(0, 0, 3.0)}) {
    const Eigen::Matrix3d Jr = RightJacobianSo3(phi);
    for (int j = 0; j < 3; ++j) {
      const double h = 1e-6;
      const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(j);
      const Eigen::Vector3d column =
          (QuaternionLog(Eigen::Quaterniond(QuaternionExp(phi).conjugate() * QuaternionExp(Eigen::Vector3d(phi + d)))) -
           QuaternionLog(Eigen::Quaterniond(QuaternionExp(phi).conjugate() * QuaternionExp(Eigen::Vector3d(phi - d))))) /
          (2 * h);
      EXPECT_LT((Jr.col(j) - column).norm(), 1e-7) << "phi " << phi.transpose() << " col " << j;
    }
  }
}

TEST(ConstantVelocity3dTest, ProcessNoiseValues) {
  ConstantVelocity3dOptions options;
  options.linear_acceleration_noise_mps2_sqrt_s = 2.0;        // q_a = 4
  options.angular_acceleration_noise_radps2_sqrt_s = 3.0;     // q_alpha = 9
  const double dt = 0.1;
  const ErrorStateMatrix Q = ConstantVelocity3dProcessNoise(options, dt);
  EXPECT_NEAR(Q(kErrPosition, kErrPosition), 4.0 * dt * dt * dt / 3.0, 1e-15);
  EXPECT_NEAR(Q(kErrPosition + 1, kErrVelocity + 1), 4.0 * dt * dt / 2.0, 1e-15);
  EXPECT_NEAR(Q(kErrVelocity + 2, kErrVelocity + 2), 4.0 * dt, 1e-15);
  EXPECT_NEAR(Q(kErrRotation, kErrRotation), 9.0 * dt * dt * dt / 3.0, 1e-15);
  EXPECT_NEAR(Q(kErrAngularVelocity, kErrRotation), 9.0 * dt * dt / 2.0, 1e-15);
  EXPECT_NEAR(Q(kErrAngularVelocity + 1, kErrAngularVelocity + 1), 9.0 * dt, 1e-15);
  EXPECT_EQ(Q(kErrPosition, kErrRotation), 0.0);
  EXPECT_EQ(Q(kErrPosition, kErrPosition + 1), 0.0);
  EXPECT_LT((Q - Q.transpose()).cwiseAbs().maxCoeff(), 1e-18);
  const Eigen::SelfAdjointEigenSolver<ErrorStateMatrix> eigen(Q);
  EXPECT_GT(eigen.eigenvalues().minCoeff(), 0.0);
}

// The process noise is the covariance of the model's error: simulate the
// continuous white-acceleration model finely and compare the spread of the
// error of one step against Q.
TEST(ConstantVelocity3dTest, ProcessNoiseMatchesMonteCarlo) {
  ConstantVelocity3dOptions options;
  options.linear_acceleration_noise_mps2_sqrt_s = 1.5;
  options.angular_acceleration_noise_radps2_sqrt_s = 2.5;
  const double dt = 0.1;
  const int substeps = 50, runs = 4000;
  const double h = dt / substeps;
  std::mt19937_64 engine(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  const SpatialState start = Cv::ToSpatialState(GenericState().data());
  const State predicted = Predict(GenericState(), dt);
  ErrorStateMatrix sample = ErrorStateMatrix::Zero();
  for (int r = 0; r < runs; ++r) {
    SpatialState x = start;
    for (int k = 0; k < substeps; ++k) {
      Eigen::Vector3d a, alpha;
      for (int i = 0; i < 3; ++i) {
        a[i] = normal(engine) * options.linear_acceleration_noise_mps2_sqrt_s / std::sqrt(h);
        alpha[i] = normal(engine) * options.angular_acceleration_noise_radps2_sqrt_s / std::sqrt(h);
      }
      x.position_world_m += x.velocity_world_mps * h + 0.5 * a * h * h;
      x.q_world_body = x.q_world_body *
                       QuaternionExp(Eigen::Vector3d((x.angular_velocity_body_radps + 0.5 * alpha * h) * h));
      x.velocity_world_mps += a * h;
      x.angular_velocity_body_radps += alpha * h;
    }
    const ErrorStateVector e = Minus(Cv::FromSpatialState(x), predicted);
    sample += e * e.transpose();
  }
  sample /= runs;
  const ErrorStateMatrix Q = ConstantVelocity3dProcessNoise(options, dt);
  // Diagonal within 10% (4000 runs: about 2.2% sampling error per variance);
  // the rotation block within 15% (the noise turns with the body over the step).
  for (int i = 0; i < kErrorStateSize; ++i) {
    const double tolerance = (i >= kErrRotation && i < kErrVelocity) ? 0.15 : 0.10;
    EXPECT_NEAR(sample(i, i) / Q(i, i), 1.0, tolerance) << "index " << i;
  }
  EXPECT_NEAR(sample(kErrPosition, kErrVelocity) / Q(kErrPosition, kErrVelocity), 1.0, 0.1);
}

TEST(ConstantVelocity3dTest, ExpLogAndPlusMinusRoundTrip) {
  for (const Eigen::Vector3d& phi :
       {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-9, -2e-9, 3e-9), Eigen::Vector3d(0.3, -0.2, 0.1),
        Eigen::Vector3d(0, kPi - 1e-6, 0), Eigen::Vector3d(Eigen::Vector3d(1.0, 1.0, 1.0).normalized() * 3.0)}) {
    EXPECT_LT((QuaternionLog(QuaternionExp(phi)) - phi).norm(), 1e-9) << phi.transpose();
  }
  const State a = GenericState();
  ErrorStateVector d;
  d << 0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 1, 2, 3, -1, -2, -3;
  EXPECT_LT((Minus(Plus(a, d), a) - d).norm(), 1e-12);
  // The rotation error is in the body frame: q_b = q_a Exp(dtheta).
  const Eigen::Quaterniond body_turn = Rotation(a) * QuaternionExp(Eigen::Vector3d(0.4, -0.5, 0.6));
  EXPECT_NEAR(Rotation(Plus(a, d)).angularDistance(body_turn), 0.0, 1e-12);
}

// AmbientToTangent (the structured product the window's covariance and the
// linearisations use) is J * PlusJacobianAtZero(x), on random Jacobians and
// states, including a quaternion off the unit sphere and one with w < 0.
TEST(ConstantVelocity3dTest, AmbientToTangentIsTheProductWithThePlusJacobian) {
  using Model = ConstantVelocity3dModel;
  std::mt19937 rng(41);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    double x[Model::kStateSize];
    for (double& v : x) v = normal(rng);
    if (trial % 2 == 0) {
      Eigen::Map<Eigen::Quaterniond>(x + Model::kQ).normalize();
    }
    Eigen::Matrix<double, 12, Model::kStateSize, Eigen::RowMajor> J;
    for (int i = 0; i < J.size(); ++i) J.data()[i] = normal(rng);
    Eigen::Matrix<double, Model::kStateSize, Model::kTangentSize, Eigen::RowMajor> plus;
    Model::PlusJacobianAtZero(x, plus.data());
    const Eigen::Matrix<double, 12, Model::kTangentSize> expected = J * plus;
    EXPECT_LT((Model::AmbientToTangent(x, J) - expected).cwiseAbs().maxCoeff(), 1e-14);
    // The same through TangentLinearization, for a 3-row (marker) Jacobian.
    const Eigen::Matrix<double, 3, Model::kStateSize, Eigen::RowMajor> J3 = J.topRows<3>();
    EXPECT_LT((TangentLinearization<Model>::ToTangent(x, J3) - expected.topRows<3>())
                  .cwiseAbs()
                  .maxCoeff(),
              1e-14);
  }
}

TEST(ConstantVelocity3dTest, OptionsAreValidated) {
  std::string error;
  ConstantVelocity3dOptions options;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.linear_acceleration_noise_mps2_sqrt_s = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("linear_acceleration_noise_mps2_sqrt_s"), std::string::npos) << error;
  options = ConstantVelocity3dOptions();
  options.angular_acceleration_noise_radps2_sqrt_s = std::nan("");
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("angular_acceleration_noise_radps2_sqrt_s"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
