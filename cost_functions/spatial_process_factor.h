// Spatial process factor: the constant_velocity_3d model
// (mocap/model/constant_velocity_3d.h) between consecutive states k and k+1,
// dt apart.
//
//   e_p     = p_{k+1} - p_k - v_k dt                                (world, m)
//   e_v     = v_{k+1} - v_k                                         (world, m/s)
//   e_theta = Log( (q_k (x) Exp(w_k dt))^-1 (x) q_{k+1} )           (body frame of k+1, rad)
//   e_w     = w_{k+1} - w_k                                         (body, rad/s)
//   r = S [e_p; e_v; e_theta; e_w]                                  (12 residuals)
//
// Under white accelerations (density q_a, world) and angular accelerations
// (q_alpha, body), (e_p, e_v) ~ N(0, q_a [dt^3/3, dt^2/2; dt^2/2, dt] (x) I3),
// and likewise (e_theta, e_w) with q_alpha. S is the square-root information of
// that 12 x 12 block-diagonal covariance (S^T S = Q^-1, non-diagonal within
// each 6 x 6 block; computed once in Create with whitening.h).
// Log returns the shorter rotation (angle in [0, pi]); Exp and Log are
// exact at zero for Jets (ceres/rotation.h).
//
// Parameter blocks, in this order (quaternions in Eigen's storage order
// x, y, z, w, each with ceres::EigenQuaternionManifold):
//   p_k [3] m, q_k [4], v_k [3] m/s, w_k [3] rad/s (body),
//   p_k+1 [3], q_k+1 [4], v_k+1 [3], w_k+1 [3].
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <glog/logging.h>

#include "cost_functions/whitening.h"
#include "mocap/model/constant_velocity_3d.h"

namespace mocap {

class SpatialProcessFactor {
 public:
  using SqrtInformation = Eigen::Matrix<double, 12, 12>;

  SpatialProcessFactor(double dt_s, const SqrtInformation& sqrt_information)
      : dt_s_(dt_s), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const p0, const T* const q0, const T* const v0, const T* const w0,
                  const T* const p1, const T* const q1, const T* const v1, const T* const w1,
                  T* residuals_ptr) const {
    T p_pred[3], q_pred[4], v_pred[3], w_pred[3];
    ConstantVelocity3dStep(p0, q0, v0, w0, dt_s_, p_pred, q_pred, v_pred, w_pred);
    const Eigen::Map<const Eigen::Quaternion<T>> q_predicted(q_pred);
    const Eigen::Map<const Eigen::Quaternion<T>> q_next(q1);
    Eigen::Matrix<T, 12, 1> error;
    for (int a = 0; a < 3; ++a) {
      error[a] = p1[a] - p_pred[a];
      error[3 + a] = v1[a] - v_pred[a];
      error[9 + a] = w1[a] - w_pred[a];
    }
    const Eigen::Quaternion<T> q_error = q_predicted.conjugate() * q_next;
    error.template segment<3>(6) = QuaternionLog(q_error);
    Eigen::Map<Eigen::Matrix<T, 12, 1>> residuals(residuals_ptr);
    residuals = sqrt_information_.cast<T>() * error;
    return true;
  }

  // The square-root information of the step's process noise, residual order
  // (p, v, theta, w).
  static SqrtInformation ProcessSqrtInformation(const ConstantVelocity3dOptions& model,
                                                double dt_s) {
    CHECK_GT(dt_s, 0.0);
    const double qa = model.linear_acceleration_noise_mps2_sqrt_s *
                      model.linear_acceleration_noise_mps2_sqrt_s;
    const double qw = model.angular_acceleration_noise_radps2_sqrt_s *
                      model.angular_acceleration_noise_radps2_sqrt_s;
    Eigen::Matrix<double, 12, 12> covariance = Eigen::Matrix<double, 12, 12>::Zero();
    covariance.topLeftCorner<6, 6>() = IntegratedRandomWalkCovariance(qa, dt_s);
    covariance.bottomRightCorner<6, 6>() = IntegratedRandomWalkCovariance(qw, dt_s);
    return SqrtInformationFromCovariance(covariance);
  }

  static ceres::CostFunction* Create(double dt_s, const SqrtInformation& sqrt_information) {
    CHECK_GT(dt_s, 0.0);
    return new ceres::AutoDiffCostFunction<
        SpatialProcessFactor, 12 /* (p m, v m/s, theta rad, w rad/s) errors, whitened */,
        3 /* p_k position_world_m */, 4 /* q_k q_world_body (x, y, z, w) */,
        3 /* v_k velocity_world_mps */, 3 /* w_k angular_velocity_body_radps */,
        3 /* p_k+1 */, 4 /* q_k+1 */, 3 /* v_k+1 */, 3 /* w_k+1 */>(
        new SpatialProcessFactor(dt_s, sqrt_information));
  }

 private:
  const double dt_s_;
  const SqrtInformation sqrt_information_;
};

}  // namespace mocap
