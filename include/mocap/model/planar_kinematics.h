// Planar kinematic process models, templated on the scalar so that the EKF
// (double) and the Ceres window factors (ceres::Jet) share one definition.
//
// Both models integrate the unicycle kinematics over one step dt_s with the
// heading taken at mid-step (second order in w*dt):
//   x'     = x + v dt cos(theta + w dt / 2)
//   y'     = y + v dt sin(theta + w dt / 2)
//   theta' = theta + w dt
// truck:    state (x_m, y_m, yaw_rad); v and w come from the delayed commands
//           through the paper's linear actuator models
//             v = h * u_throttle(t - d_throttle) + m,  w = k * u_steering(t - d_steering) + n.
// unicycle: state (x_m, y_m, yaw_rad, v_mps, w_radps); v and w are constant over
//           the step and perturbed by random-walk accelerations (process noise).
#pragma once

#include <cmath>

#include "mocap/core/math.h"

namespace mocap {

// Index names of the planar state vectors.
enum TruckStateIndex { kTruckX = 0, kTruckY = 1, kTruckYaw = 2, kTruckStateSize = 3 };
enum UnicycleStateIndex {
  kUniX = 0, kUniY = 1, kUniYaw = 2, kUniV = 3, kUniW = 4, kUnicycleStateSize = 5
};

// The paper's linear actuator models with transport delays, in SI units:
// v_mps = throttle_gain * u_throttle + throttle_offset_mps, and
// w_radps = steering_gain * u_steering + steering_offset_radps.
struct TruckActuatorModel {
  double throttle_gain_mps_per_unit = 0.0;   // paper's h
  double throttle_offset_mps = 0.0;          // paper's m
  double steering_gain_radps_per_unit = 0.0; // paper's k
  double steering_offset_radps = 0.0;        // paper's n
  int throttle_delay_ticks = 4;
  int steering_delay_ticks = 2;

  double SpeedMps(double u_throttle_delayed) const {
    return throttle_gain_mps_per_unit * u_throttle_delayed + throttle_offset_mps;
  }
  double YawRateRadps(double u_steering_delayed) const {
    return steering_gain_radps_per_unit * u_steering_delayed + steering_offset_radps;
  }
};

// One step of the planar kinematics: pose (x, y, yaw) moved by speed v and yaw
// rate w over dt_s. pose and next may not alias.
template <typename T>
void PlanarKinematicsStep(const T* pose, const T& v_mps, const T& w_radps, double dt_s, T* next) {
  using std::cos;
  using std::sin;
  const T mid_yaw = pose[2] + T(0.5 * dt_s) * w_radps;
  next[0] = pose[0] + v_mps * T(dt_s) * cos(mid_yaw);
  next[1] = pose[1] + v_mps * T(dt_s) * sin(mid_yaw);
  next[2] = pose[2] + w_radps * T(dt_s);
}

// Unicycle step: state (x, y, yaw, v, w) -> next with v, w held.
template <typename T>
void UnicycleStep(const T* state, double dt_s, T* next) {
  PlanarKinematicsStep(state, state[kUniV], state[kUniW], dt_s, next);
  next[kUniV] = state[kUniV];
  next[kUniW] = state[kUniW];
}

// Wraps an angle to (-pi, pi].
inline double WrapAngleRad(double angle_rad) {
  double wrapped = std::fmod(angle_rad + kPi, 2.0 * kPi);
  if (wrapped <= 0.0) wrapped += 2.0 * kPi;
  return wrapped - kPi;
}

}  // namespace mocap
