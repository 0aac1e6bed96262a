// The spatial rigid body with white-noise jerk as a state model
// (state_model.h): the constant_acceleration_3d kinematics of
// constant_acceleration_3d.h on SpatialModelBase's manifold, marker map and
// pose fits (spatial_model_base.h).
//
// State, one block of 19 parameters:
//   [0, 3)   p      position_world_m
//   [3, 7)   q      q_world_body, Eigen storage order (x, y, z, w)
//   [7, 10)  v      velocity_world_mps
//   [10, 13) w      angular_velocity_body_radps
//   [13, 16) a      acceleration_world_mps2
//   [16, 19) alpha  angular_acceleration_body_radps2
// Tangent, 18 (ConstantAcceleration3dTangentIndex): dp, dtheta, dv, dw, da,
// dalpha (SpatialModelBase's Plus and Minus).
//
// Process residual of a step k -> k+1 (dt): Minus(x1, Step(x0)) with the
// mean step of constant_acceleration_3d.h, in tangent order; its covariance
// ConstantAcceleration3dProcessNoise; its Jacobians ProcessErrorWithJacobians.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/model/constant_acceleration_3d.h"
#include "mocap/model/constant_velocity_3d.h"  // QuaternionExp
#include "mocap/model/spatial_model_base.h"
#include "mocap/model/state_model.h"

namespace mocap {

struct ConstantAcceleration3dModel : SpatialModelBase<ConstantAcceleration3dModel, 19> {
  using Options = ConstantAcceleration3dOptions;
  static constexpr const char* kName = "constant_acceleration_3d";
  static_assert(kTangentSize == kCaTangentSize, "the tangent of constant_acceleration_3d.h");
  // The factors call ProcessErrorWithJacobians and the base's marker and
  // manifold Jacobians (automatic differentiation of the 38-parameter process
  // residual made its batch 6 times slower than constant_velocity_3d's).
  static constexpr bool kAnalyticJacobians = true;
  // Offsets in the state block of the accelerations (kP, kQ, kV, kW: the
  // base's).
  static constexpr int kA = 13;
  static constexpr int kAlpha = 16;
  // The prior of a first state's accelerations (InitialUncertainty has none):
  // a pose fit says nothing of them; a limb or head accelerates at up to a
  // few g and tens of rad/s^2.
  static constexpr double kInitialAccelerationStddevMps2 = 30.0;
  static constexpr double kInitialAngularAccelerationStddevRadps2 = 100.0;

  // The mean step of constant_acceleration_3d.h (out may alias x; the base's
  // ProcessError and Predict call it).
  template <typename T>
  static void Step(const T* x, double dt_s, T* out) {
    using Vector3 = Eigen::Matrix<T, 3, 1>;
    const T dt(dt_s);
    const T half_dt2(0.5 * dt_s * dt_s);
    const Eigen::Map<const Vector3> p(x + kP), v(x + kV), w(x + kW), a(x + kA), alpha(x + kAlpha);
    const Eigen::Map<const Eigen::Quaternion<T>> q(x + kQ);
    const Vector3 rotation_vector = w * dt + alpha * half_dt2;
    const Eigen::Quaternion<T> q_next = q * QuaternionExp(rotation_vector);
    // Through temporaries: out may alias x.
    const Vector3 p_next = p + v * dt + a * half_dt2;
    const Vector3 v_next = v + a * dt;
    const Vector3 w_next = w + alpha * dt;
    const Vector3 a_next = a;
    const Vector3 alpha_next = alpha;
    Eigen::Map<Vector3>(out + kP) = p_next;
    Eigen::Map<Eigen::Quaternion<T>>(out + kQ) = q_next;
    Eigen::Map<Vector3>(out + kV) = v_next;
    Eigen::Map<Vector3>(out + kW) = w_next;
    Eigen::Map<Vector3>(out + kA) = a_next;
    Eigen::Map<Vector3>(out + kAlpha) = alpha_next;
  }

  // ProcessError and its Jacobians J0, J1 (18 x 19 each). Every component but
  // e_theta is linear in the states:
  //   e_p = p1 - p0 - v0 dt - a0 dt^2/2,  e_v = v1 - v0 - a0 dt,
  //   e_w = w1 - w0 - alpha0 dt,  e_a = a1 - a0,  e_alpha = alpha1 - alpha0;
  // e_theta and its Jacobians with respect to q0, q1 and the step's rotation
  // vector phi = w0 dt + alpha0 dt^2/2 are RotationErrorWithJacobians'
  // (spatial_model_base.h), chained through d phi / d w0 = dt I and
  // d phi / d alpha0 = dt^2/2 I.
  static void ProcessErrorWithJacobians(const double* x0, const double* x1, const StepInput&,
                                        double dt_s, double* error, double* jacobian_0,
                                        double* jacobian_1) {
    const double half_dt2 = 0.5 * dt_s * dt_s;
    const Eigen::Map<const Eigen::Vector3d> w0(x0 + kW), alpha0(x0 + kAlpha);
    const RotationError rotation = RotationErrorWithJacobians(
        x0, x1, w0 * dt_s + alpha0 * half_dt2, jacobian_0 != nullptr, jacobian_1 != nullptr);
    for (int i = 0; i < 3; ++i) {
      error[kCaPosition + i] = x1[kP + i] - x0[kP + i] - x0[kV + i] * dt_s - x0[kA + i] * half_dt2;
      error[kCaRotation + i] = rotation.e_theta[i];
      error[kCaVelocity + i] = x1[kV + i] - x0[kV + i] - x0[kA + i] * dt_s;
      error[kCaAngularVelocity + i] = x1[kW + i] - x0[kW + i] - x0[kAlpha + i] * dt_s;
      error[kCaAcceleration + i] = x1[kA + i] - x0[kA + i];
      error[kCaAngularAcceleration + i] = x1[kAlpha + i] - x0[kAlpha + i];
    }
    using Jacobian = Eigen::Map<Eigen::Matrix<double, kTangentSize, kStateSize, Eigen::RowMajor>>;
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    if (jacobian_0 != nullptr) {
      Jacobian j(jacobian_0);
      j.setZero();
      j.block<3, 3>(kCaPosition, kP) = -I;
      j.block<3, 3>(kCaPosition, kV) = -dt_s * I;
      j.block<3, 3>(kCaPosition, kA) = -half_dt2 * I;
      j.block<3, 4>(kCaRotation, kQ) = rotation.d_q0;
      j.block<3, 3>(kCaRotation, kW) = rotation.d_rotation_vector * dt_s;
      j.block<3, 3>(kCaRotation, kAlpha) = rotation.d_rotation_vector * half_dt2;
      j.block<3, 3>(kCaVelocity, kV) = -I;
      j.block<3, 3>(kCaVelocity, kA) = -dt_s * I;
      j.block<3, 3>(kCaAngularVelocity, kW) = -I;
      j.block<3, 3>(kCaAngularVelocity, kAlpha) = -dt_s * I;
      j.block<3, 3>(kCaAcceleration, kA) = -I;
      j.block<3, 3>(kCaAngularAcceleration, kAlpha) = -I;
    }
    if (jacobian_1 != nullptr) {
      Jacobian j(jacobian_1);
      j.setZero();
      j.block<3, 3>(kCaPosition, kP) = I;
      j.block<3, 4>(kCaRotation, kQ) = rotation.d_q1;
      j.block<3, 3>(kCaVelocity, kV) = I;
      j.block<3, 3>(kCaAngularVelocity, kW) = I;
      j.block<3, 3>(kCaAcceleration, kA) = I;
      j.block<3, 3>(kCaAngularAcceleration, kAlpha) = I;
    }
  }
  static Eigen::Matrix<double, kTangentSize, kTangentSize> ProcessCovariance(const Options& options,
                                                                             double dt_s) {
    return ConstantAcceleration3dProcessNoise(options, dt_s);
  }

  static Eigen::Matrix<double, kTangentSize, 1> InitialStddev(const InitialUncertainty& u) {
    Eigen::Matrix<double, kTangentSize, 1> stddev;
    stddev << PoseAndTwistInitialStddev(u),
        Eigen::Vector3d::Constant(kInitialAccelerationStddevMps2),
        Eigen::Vector3d::Constant(kInitialAngularAccelerationStddevRadps2);
    return stddev;
  }
};

}  // namespace mocap
