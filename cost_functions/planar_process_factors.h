// Kinematic process factors between the window states of consecutive ticks
// k and k+1 (dt_s = t_{k+1} - t_k), with the kinematics of
// mocap/model/planar_kinematics.h shared with the EKF.
//
// Truck (the paper's model): parameter blocks, in this order,
//   pose_k    [3] (x_m, y_m, yaw_rad) of the body point P in the world frame,
//   pose_k1   [3] the same at tick k+1,
//   actuator  [4] (throttle_gain_mps_per_unit, throttle_offset_mps,
//                  steering_gain_radps_per_unit, steering_offset_radps),
// measurements: the delayed commands u_throttle(t_k - d_throttle) and
// u_steering(t_k - d_steering) (picked by the caller), so that
//   v = h u_throttle + m,  w = k u_steering + n,
//   e = f(pose_k, v, w, dt) - pose_k1,
//   r = S_q [ R(yaw_k)^T e_xy ; wrap(e_yaw) ]        (3 residuals, whitened)
// i.e. the position error is expressed in the body frame of pose_k (along and
// across the heading, where the process noise is independent) and the yaw
// error is wrapped to [-pi, pi). The actuator block is shared by
// all truck factors and anchored by ActuatorPriorFactor (r = S_a (a - a_prior)).
//
// Unicycle: parameter blocks state_k [5], state_k1 [5], each
// (x_m, y_m, yaw_rad, v_mps, w_radps), and
//   e = g(state_k, dt) - state_k1,
//   r = S_q [ R(yaw_k)^T e_xy ; wrap(e_yaw) ; e_v ; e_w ]   (5 residuals, whitened)
// with g the constant-speed, constant-turn-rate step (v and w random walks).
//
// S_q is the square-root information of the process noise of this step
// (cost_functions/whitening.h); it is built by the caller from the noise
// options and dt, because it depends on dt.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>

#include "cost_functions/whitening.h"
#include "mocap/model/planar_kinematics.h"

namespace mocap {

// Index names of the truck's actuator parameter block.
enum ActuatorParamIndex {
  kActThrottleGain = 0,   // h, m/s per command unit
  kActThrottleOffset = 1, // m, m/s
  kActSteeringGain = 2,   // k, rad/s per command unit
  kActSteeringOffset = 3, // n, rad/s
  kActuatorParamSize = 4
};

// (ex, ey) world-frame position error rotated into the body frame at yaw_rad:
// along = R(yaw)^T e . x, across = R(yaw)^T e . y.
template <typename T>
void BodyFrameError(const T& yaw_rad, const T& ex_m, const T& ey_m, T* along_m, T* across_m) {
  using std::cos;
  using std::sin;
  const T c = cos(yaw_rad);
  const T s = sin(yaw_rad);
  *along_m = c * ex_m + s * ey_m;
  *across_m = -s * ex_m + c * ey_m;
}

class TruckProcessFactor {
 public:
  TruckProcessFactor(double u_throttle_delayed, double u_steering_delayed, double dt_s,
                     const Eigen::Matrix3d& sqrt_information)
      : u_throttle_delayed_(u_throttle_delayed),
        u_steering_delayed_(u_steering_delayed),
        dt_s_(dt_s),
        sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const pose_k, const T* const pose_k1, const T* const actuator,
                  T* residuals_ptr) const {
    const T v_mps = actuator[kActThrottleGain] * T(u_throttle_delayed_) +
                    actuator[kActThrottleOffset];
    const T w_radps = actuator[kActSteeringGain] * T(u_steering_delayed_) +
                      actuator[kActSteeringOffset];
    T predicted[kTruckStateSize];
    PlanarKinematicsStep(pose_k, v_mps, w_radps, dt_s_, predicted);
    Eigen::Matrix<T, 3, 1> error;
    BodyFrameError(pose_k[kTruckYaw], predicted[kTruckX] - pose_k1[kTruckX],
                   predicted[kTruckY] - pose_k1[kTruckY], &error[0], &error[1]);
    error[2] = WrapAngleDiff(predicted[kTruckYaw] - pose_k1[kTruckYaw]);
    Eigen::Map<Eigen::Matrix<T, 3, 1>> residuals(residuals_ptr);
    residuals = sqrt_information_.template cast<T>() * error;
    return true;
  }

  static ceres::CostFunction* Create(double u_throttle_delayed, double u_steering_delayed,
                                     double dt_s, const Eigen::Matrix3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<TruckProcessFactor,
                                           3 /* pose error (along m, across m, yaw rad), whitened */,
                                           3 /* pose_k (x m, y m, yaw rad) */,
                                           3 /* pose_k1 (x m, y m, yaw rad) */,
                                           4 /* actuator (h, m m/s, k, n rad/s) */>(
        new TruckProcessFactor(u_throttle_delayed, u_steering_delayed, dt_s, sqrt_information));
  }

 private:
  const double u_throttle_delayed_;
  const double u_steering_delayed_;
  const double dt_s_;
  const Eigen::Matrix3d sqrt_information_;
};

// r = S_a (actuator - actuator_prior): keeps the online-refined actuator model
// near the fitted one (the paper's fixed model is the limit S_a -> infinity).
class ActuatorPriorFactor {
 public:
  ActuatorPriorFactor(const Eigen::Vector4d& actuator_prior,
                      const Eigen::Matrix4d& sqrt_information)
      : actuator_prior_(actuator_prior), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const actuator_ptr, T* residuals_ptr) const {
    Eigen::Map<const Eigen::Matrix<T, 4, 1>> actuator(actuator_ptr);
    Eigen::Map<Eigen::Matrix<T, 4, 1>> residuals(residuals_ptr);
    residuals = sqrt_information_.template cast<T>() *
                (actuator - actuator_prior_.template cast<T>());
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector4d& actuator_prior,
                                     const Eigen::Matrix4d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<ActuatorPriorFactor,
                                           4 /* actuator error, whitened */,
                                           4 /* actuator (h, m m/s, k, n rad/s) */>(
        new ActuatorPriorFactor(actuator_prior, sqrt_information));
  }

 private:
  const Eigen::Vector4d actuator_prior_;
  const Eigen::Matrix4d sqrt_information_;
};

class UnicycleProcessFactor {
 public:
  UnicycleProcessFactor(double dt_s, const Eigen::Matrix<double, 5, 5>& sqrt_information)
      : dt_s_(dt_s), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const state_k, const T* const state_k1, T* residuals_ptr) const {
    T predicted[kUnicycleStateSize];
    UnicycleStep(state_k, dt_s_, predicted);
    Eigen::Matrix<T, 5, 1> error;
    BodyFrameError(state_k[kUniYaw], predicted[kUniX] - state_k1[kUniX],
                   predicted[kUniY] - state_k1[kUniY], &error[0], &error[1]);
    error[kUniYaw] = WrapAngleDiff(predicted[kUniYaw] - state_k1[kUniYaw]);
    error[kUniV] = predicted[kUniV] - state_k1[kUniV];
    error[kUniW] = predicted[kUniW] - state_k1[kUniW];
    Eigen::Map<Eigen::Matrix<T, 5, 1>> residuals(residuals_ptr);
    residuals = sqrt_information_.template cast<T>() * error;
    return true;
  }

  static ceres::CostFunction* Create(double dt_s,
                                     const Eigen::Matrix<double, 5, 5>& sqrt_information) {
    return new ceres::AutoDiffCostFunction<
        UnicycleProcessFactor,
        5 /* state error (along m, across m, yaw rad, v m/s, w rad/s), whitened */,
        5 /* state_k (x m, y m, yaw rad, v m/s, w rad/s) */,
        5 /* state_k1 (x m, y m, yaw rad, v m/s, w rad/s) */>(
        new UnicycleProcessFactor(dt_s, sqrt_information));
  }

 private:
  const double dt_s_;
  const Eigen::Matrix<double, 5, 5> sqrt_information_;
};

}  // namespace mocap
