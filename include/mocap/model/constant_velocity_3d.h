// The `constant_velocity_3d` process model of a spatial rigid body: its
// kinematics and noise, which ConstantVelocity3dModel
// (constant_velocity_3d_model.h) gives every estimator (ekf.h, window_smoother.h).
//
// State (SpatialState): position_world_m p, orientation q_world_body q (a unit
// quaternion, Eigen storage x, y, z, w), velocity_world_mps v (of the body
// origin, world frame) and angular_velocity_body_radps w (body frame).
//
// Continuous model: dp/dt = v, dq/dt = 1/2 q (x) [0, w], dv/dt = a, dw/dt = alpha,
// with a (world frame) and alpha (body frame) white noises of densities
// q_a = linear_acceleration_noise^2 and q_alpha = angular_acceleration_noise^2.
//
// Discrete step over dt (exact for the mean):
//   p' = p + v dt,   q' = q (x) Exp(w dt),   v' = v,   w' = w
// where Exp maps a rotation vector (axis * angle, rad) to a unit quaternion.
//
// Error state (12, ErrorStateIndex): dp (world, m), dtheta (body frame, rad:
// q_true = q (x) Exp(dtheta)), dv (world, m/s), dw (body, rad/s); the model's
// Plus and Minus. Its transition (what the filter derives from the process
// residual, tangent_linearization.h; constant_velocity_3d_test checks it):
//   dp'     = dp + dt dv
//   dtheta' = Exp(w dt)^T dtheta + Jr(w dt) dt dw
//   dv'     = dv,  dw' = dw
// (Jr the right Jacobian of SO(3)), and the process noise of a step
//   Q[p,v]         = q_a     [dt^3/3 I, dt^2/2 I; dt^2/2 I, dt I]
//   Q[theta,w]     = q_alpha [dt^3/3 I, dt^2/2 I; dt^2/2 I, dt I]
// (the rotation of the noise over one short step is neglected).
#pragma once

#include <cmath>
#include <string>

#include <ceres/rotation.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mocap {

struct ConstantVelocity3dOptions {
  // Densities of the white linear (world frame) and angular (body frame)
  // accelerations: over dt the velocity variance grows by noise^2 * dt.
  // Units m/s^2 * sqrt(s) and rad/s^2 * sqrt(s).
  double linear_acceleration_noise_mps2_sqrt_s = 2.0;
  double angular_acceleration_noise_radps2_sqrt_s = 2.0;

  bool IsValid(std::string* error) const;
};

struct SpatialState {
  Eigen::Vector3d position_world_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_world_body = Eigen::Quaterniond::Identity();
  Eigen::Vector3d velocity_world_mps = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_velocity_body_radps = Eigen::Vector3d::Zero();
};

// Indices of the 12-dimensional error state.
enum ErrorStateIndex : int {
  kErrPosition = 0,          // dp, world, m
  kErrRotation = 3,          // dtheta, body frame, rad
  kErrVelocity = 6,          // dv, world, m/s
  kErrAngularVelocity = 9,   // dw, body frame, rad/s
  kErrorStateSize = 12,
};

using ErrorStateMatrix = Eigen::Matrix<double, kErrorStateSize, kErrorStateSize>;
using ErrorStateVector = Eigen::Matrix<double, kErrorStateSize, 1>;

// Exp: rotation vector (rad, axis * angle) -> unit quaternion (Eigen storage).
// Templated for Ceres Jets; exact at zero (first order there).
template <typename T>
Eigen::Quaternion<T> QuaternionExp(const Eigen::Matrix<T, 3, 1>& rotation_vector_rad) {
  T q_wxyz[4];
  ceres::AngleAxisToQuaternion(rotation_vector_rad.data(), q_wxyz);
  return Eigen::Quaternion<T>(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]);
}

// Log: unit quaternion -> rotation vector (rad) of angle in [0, pi] (the
// shorter of q and -q). Templated for Ceres Jets. q is first replaced by the
// representative with w >= 0 (the same rotation): the zero-rotation branch of
// ceres::QuaternionToAngleAxis assumes w = +1, so at q = -identity (a state
// stored as -q) its Jet derivative would have the wrong sign.
template <typename T>
Eigen::Matrix<T, 3, 1> QuaternionLog(const Eigen::Quaternion<T>& q) {
  const T sign = q.w() < T(0.0) ? T(-1.0) : T(1.0);
  const T q_wxyz[4] = {sign * q.w(), sign * q.x(), sign * q.y(), sign * q.z()};
  Eigen::Matrix<T, 3, 1> rotation_vector_rad;
  ceres::QuaternionToAngleAxis(q_wxyz, rotation_vector_rad.data());
  return rotation_vector_rad;
}

template <typename T>
Eigen::Matrix<T, 3, 3> SkewSymmetric(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> m;
  m << T(0), -v.z(), v.y(), v.z(), T(0), -v.x(), -v.y(), v.x(), T(0);
  return m;
}

// One mean step of the model over dt_s (see the file comment). Raw arrays, Eigen
// quaternion storage (x, y, z, w), for use inside Ceres factors.
template <typename T>
void ConstantVelocity3dStep(const T* position_world_m, const T* q_world_body,
                            const T* velocity_world_mps, const T* angular_velocity_body_radps,
                            double dt_s, T* next_position_world_m, T* next_q_world_body,
                            T* next_velocity_world_mps, T* next_angular_velocity_body_radps) {
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(position_world_m);
  const Eigen::Map<const Eigen::Quaternion<T>> q(q_world_body);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> v(velocity_world_mps);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> w(angular_velocity_body_radps);
  const Eigen::Matrix<T, 3, 1> rotation_vector = w * T(dt_s);
  const Eigen::Quaternion<T> q_next = q * QuaternionExp(rotation_vector);
  // Through temporaries: the outputs may alias the inputs.
  const Eigen::Matrix<T, 3, 1> p_next = p + v * T(dt_s);
  const Eigen::Matrix<T, 3, 1> v_next = v;
  const Eigen::Matrix<T, 3, 1> w_next = w;
  Eigen::Map<Eigen::Matrix<T, 3, 1>> p_out(next_position_world_m);
  Eigen::Map<Eigen::Quaternion<T>> q_out(next_q_world_body);
  Eigen::Map<Eigen::Matrix<T, 3, 1>> v_out(next_velocity_world_mps);
  Eigen::Map<Eigen::Matrix<T, 3, 1>> w_out(next_angular_velocity_body_radps);
  p_out = p_next;
  q_out = q_next;
  v_out = v_next;
  w_out = w_next;
}

// Process noise Q (12 x 12) of a step of dt_s.
ErrorStateMatrix ConstantVelocity3dProcessNoise(const ConstantVelocity3dOptions& options,
                                                double dt_s);

// The covariance of the white-noise-acceleration pair (integral, rate) over dt
// for a density q: q [dt^3/3 I, dt^2/2 I; dt^2/2 I, dt I] (6 x 6).
Eigen::Matrix<double, 6, 6> IntegratedRandomWalkCovariance(double density, double dt_s);


}  // namespace mocap
