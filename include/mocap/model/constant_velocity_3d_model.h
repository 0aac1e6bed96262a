// The spatial rigid body as a state model (state_model.h), the
// constant_velocity_3d kinematics of constant_velocity_3d.h. The manifold, the
// marker map and the pose fits are SpatialModelBase's (spatial_model_base.h).
//
// State, one block of 13 parameters:
//   [0, 3)   p  position_world_m
//   [3, 7)   q  q_world_body, Eigen storage order (x, y, z, w)
//   [7, 10)  v  velocity_world_mps
//   [10, 13) w  angular_velocity_body_radps
// Tangent, 12 (ErrorStateIndex, the EKF's error state): dp (world, m),
// dtheta (body frame, rad), dv (world, m/s), dw (body, rad/s), with
//   Plus(x, d):  p + dp,  q (x) Exp(dtheta),  v + dv,  w + dw
//   Minus(y, x): y.p - x.p,  Log(x.q^-1 (x) y.q),  y.v - x.v,  y.w - x.w
// (the right, body-frame perturbation; Log takes the shorter rotation). The
// same convention serves the EKF, the window, its prior and its covariance, so
// the window's covariance is in the Estimate's convention as it is.
//
// Process residual of a step k -> k+1 (dt), in tangent order:
//   e_p = p1 - p0 - v0 dt,   e_theta = Log((q0 (x) Exp(w0 dt))^-1 (x) q1),
//   e_v = v1 - v0,           e_w = w1 - w0
// with the covariance of white accelerations: (e_p, e_v) ~ q_a [dt^3/3, dt^2/2;
// dt^2/2, dt] (x) I3, and (e_theta, e_w) likewise with q_alpha.
#pragma once

#include <cmath>
#include <string>

#include <ceres/jet.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/control_history.h"
#include "mocap/model/spatial_model_base.h"
#include "mocap/model/state_model.h"

namespace mocap {

struct ConstantVelocity3dModel : SpatialModelBase<ConstantVelocity3dModel, 13> {
  using Options = ConstantVelocity3dOptions;
  static constexpr const char* kName = "constant_velocity_3d";
  static_assert(kTangentSize == kErrorStateSize, "the tangent is the EKF's error state");
  static_assert(kW - 1 == kErrAngularVelocity, "the base's twist is the EKF's error state");
  // The factors of the spatial window call the Jacobians below: automatic
  // differentiation of the 26-parameter process residual dominated the tick.
  static constexpr bool kAnalyticJacobians = true;

  // The mean step of constant_velocity_3d.h (the base's ProcessError and
  // Predict call it).
  template <typename T>
  static void Step(const T* x, double dt_s, T* out) {
    ConstantVelocity3dStep(x + kP, x + kQ, x + kV, x + kW, dt_s, out + kP, out + kQ, out + kV,
                           out + kW);
  }
  // Covariance of ProcessError over a step of dt_s: ConstantVelocity3dProcessNoise.
  static ErrorStateMatrix ProcessCovariance(const Options& options, double dt_s) {
    return ConstantVelocity3dProcessNoise(options, dt_s);
  }
  static Eigen::Matrix<double, kTangentSize, 1> InitialStddev(const InitialUncertainty& u) {
    return PoseAndTwistInitialStddev(u);
  }

  // ---- Jacobians (kAnalyticJacobians), with respect to the ambient parameters,
  // row-major. Each equals the derivative of the templated function above
  // (the factor tests check them against automatic and numeric differences).

  // ProcessError and its Jacobians J0, J1 (12 x 13 each). e_p, e_v, e_w are
  // linear in the states (constant Jacobians -I, -dt I, I); e_theta and its
  // Jacobians with respect to q0, q1 and the step's rotation vector w0 dt are
  // RotationErrorWithJacobians' (spatial_model_base.h).
  static void ProcessErrorWithJacobians(const double* x0, const double* x1, const StepInput&,
                                        double dt_s, double* error, double* jacobian_0,
                                        double* jacobian_1) {
    const Eigen::Map<const Eigen::Vector3d> w0(x0 + kW);
    const RotationError rotation =
        RotationErrorWithJacobians(x0, x1, w0 * dt_s, jacobian_0 != nullptr, jacobian_1 != nullptr);
    for (int a = 0; a < 3; ++a) {
      error[kErrPosition + a] = x1[kP + a] - x0[kP + a] - x0[kV + a] * dt_s;
      error[kErrRotation + a] = rotation.e_theta[a];
      error[kErrVelocity + a] = x1[kV + a] - x0[kV + a];
      error[kErrAngularVelocity + a] = x1[kW + a] - x0[kW + a];
    }
    using Jacobian = Eigen::Map<Eigen::Matrix<double, kTangentSize, kStateSize, Eigen::RowMajor>>;
    if (jacobian_0 != nullptr) {
      Jacobian j(jacobian_0);
      j.setZero();
      j.block<3, 3>(kErrPosition, kP) = -Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrPosition, kV) = -dt_s * Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrVelocity, kV) = -Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrAngularVelocity, kW) = -Eigen::Matrix3d::Identity();
      j.block<3, 4>(kErrRotation, kQ) = rotation.d_q0;
      j.block<3, 3>(kErrRotation, kW) = rotation.d_rotation_vector * dt_s;
    }
    if (jacobian_1 != nullptr) {
      Jacobian j(jacobian_1);
      j.setZero();
      j.block<3, 3>(kErrPosition, kP).setIdentity();
      j.block<3, 3>(kErrVelocity, kV).setIdentity();
      j.block<3, 3>(kErrAngularVelocity, kW).setIdentity();
      j.block<3, 4>(kErrRotation, kQ) = rotation.d_q1;
    }
  }

  // The state as a SpatialState (the simulator's type) and back.
  static Eigen::Matrix<double, kStateSize, 1> FromSpatialState(const SpatialState& s) {
    Eigen::Matrix<double, kStateSize, 1> x;
    x << s.position_world_m, s.q_world_body.normalized().coeffs(), s.velocity_world_mps,
        s.angular_velocity_body_radps;
    return x;
  }
  static SpatialState ToSpatialState(const double* x) {
    SpatialState s;
    s.position_world_m = Eigen::Map<const Eigen::Vector3d>(x + kP);
    s.q_world_body = Eigen::Map<const Eigen::Quaterniond>(x + kQ).normalized();
    s.velocity_world_mps = Eigen::Map<const Eigen::Vector3d>(x + kV);
    s.angular_velocity_body_radps = Eigen::Map<const Eigen::Vector3d>(x + kW);
    return s;
  }
};

}  // namespace mocap
