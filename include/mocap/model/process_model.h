// Options of the planar process models shared by both estimator modes:
// `truck` (the paper's, driven by the delayed commands) and `unicycle`
// (control-free: x, y, yaw, v, w with random-walk accelerations). The equations
// are in planar_kinematics.h.
#pragma once

#include <string>

#include "mocap/model/planar_kinematics.h"

namespace mocap {

enum class ProcessModelKind { kTruck, kUnicycle };
const char* ToString(ProcessModelKind kind);
// "truck" or "unicycle"; false with *error naming the accepted values otherwise.
bool ParseProcessModelKind(const std::string& text, ProcessModelKind* kind, std::string* error);

// The window's prior on the truck's actuator model (h, m, k, n), a parameter
// block refined online at the fitted values with these standard deviations
// (units of h: m/s per command unit; m: m/s; k: rad/s per unit; n: rad/s).
// estimate = false holds the block constant (the paper's fixed model).
struct ActuatorPriorOptions {
  bool estimate = true;
  double throttle_gain_stddev = 0.002;
  double throttle_offset_stddev_mps = 0.1;
  double steering_gain_stddev = 0.002;
  double steering_offset_stddev_radps = 0.1;
  // Random walk of the block in the window (window_smoother.h,
  // MarginalizeOldest): when a state leaves, the marginalization prior's
  // covariance of (h, m, k, n) grows by diag(q^2) * dt, so that the
  // information gathered over a long run stays bounded and the block can follow
  // a slowly changing truck. Units: the block's units per sqrt(s). 0: constant
  // (the information then grows without bound). Defaults, stated, not fitted:
  // over 100 s the offsets drift by 1e-2 (a tenth of their prior stddev, 0.1)
  // and the gains by 1e-3 (half of their prior stddev, 0.002).
  double throttle_gain_random_walk_per_sqrt_s = 1e-4;
  double throttle_offset_random_walk_mps_per_sqrt_s = 1e-3;
  double steering_gain_random_walk_per_sqrt_s = 1e-4;
  double steering_offset_random_walk_radps_per_sqrt_s = 1e-3;
};

struct TruckModelOptions {
  // The linear actuator models (h, m, k, n) and the transport delays in ticks.
  TruckActuatorModel actuator;
  ActuatorPriorOptions actuator_prior;
  // Rate of the ticks the delays are counted in (the paper's 10 Hz controller),
  // so delay_s = delay_ticks / delay_tick_rate_hz whatever the estimator's rate.
  double delay_tick_rate_hz = 10.0;
  // White noise on the speed and yaw rate given by the actuator models: the
  // position variance along the heading grows by speed_noise^2 * dt (m^2) and
  // the yaw variance by yaw_rate_noise^2 * dt (rad^2). Units m/s * sqrt(s) and
  // rad/s * sqrt(s) (= m/sqrt(s), rad/sqrt(s)). Defaults tuned on the simulated
  // truck (case 1 NEES about 2.9 for 3 dof).
  double speed_noise_m_per_sqrt_s = 0.05;
  double yaw_rate_noise_rad_per_sqrt_s = 0.05;
  // Lateral white noise (slip across the heading), m/sqrt(s).
  double lateral_noise_m_per_sqrt_s = 0.02;

  double throttle_delay_s() const { return actuator.throttle_delay_ticks / delay_tick_rate_hz; }
  double steering_delay_s() const { return actuator.steering_delay_ticks / delay_tick_rate_hz; }
  bool IsValid(std::string* error) const;
};

struct UnicycleModelOptions {
  // Random-walk (white) accelerations: the speed variance grows by
  // linear_acceleration_noise^2 * dt ((m/s)^2), the yaw-rate variance by
  // angular_acceleration_noise^2 * dt ((rad/s)^2). Units m/s^2 * sqrt(s) and
  // rad/s^2 * sqrt(s).
  double linear_acceleration_noise_mps2_sqrt_s = 0.5;
  double angular_acceleration_noise_radps2_sqrt_s = 1.0;
  // Lateral white noise (slip across the heading), m/sqrt(s).
  double lateral_noise_m_per_sqrt_s = 0.01;
  bool IsValid(std::string* error) const;
};

struct PlanarModelOptions {
  ProcessModelKind kind = ProcessModelKind::kTruck;
  TruckModelOptions truck;
  UnicycleModelOptions unicycle;
  bool IsValid(std::string* error) const;
};

}  // namespace mocap
