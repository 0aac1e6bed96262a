// The paper's truck as a state model (state_model.h): planar pose
// (x_m, y_m, yaw_rad) of the body point P, driven by the delayed throttle and
// steering commands through the linear actuator models
//   v = h u_throttle(t - d_throttle) + m,   w = k u_steering(t - d_steering) + n
// (planar_kinematics.h). The actuator model (h, m, k, n) is the model's
// persistent parameter block (ActuatorParamIndex), refined online by the window
// with a prior at the fitted values.
//
// Process residual of a step k -> k+1 (dt):
//   e = f(pose_k, v, w, dt) - pose_k1,
//   r = [ R(yaw_k)^T e_xy ; wrap(e_yaw) ]     (along m, across m, yaw rad)
// the position error in the body frame of pose_k, where the noise is
// independent: variances speed_noise^2 dt, lateral_noise^2 dt, yaw_rate_noise^2 dt.
#pragma once

#include <algorithm>
#include <cmath>
#include <optional>

#include <Eigen/Core>

#include "mocap/model/control_history.h"
#include "mocap/model/process_model.h"
#include "mocap/model/state_model.h"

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

struct TruckModel : PlanarModelBase<kTruckStateSize> {
  using Options = TruckModelOptions;
  static constexpr const char* kName = "truck";
  static constexpr int kParamSize = kActuatorParamSize;
  // The commands in effect after the delays. Before any has arrived (or
  // within the delays of the first) nothing is known of them: the truck is
  // then predicted at rest, by every mode alike (the actuator's offsets are
  // not applied to commands nobody sent).
  struct StepInput {
    StepInput() = default;
    StepInput(const Controls& commands) : u(commands), known(true) {}  // NOLINT: implicit
    Controls u;
    bool known = false;
  };

  static StepInput InputAt(const ControlHistory& controls, const Options& options,
                           double time_s) {
    const std::optional<Controls> delayed =
        controls.Delayed(time_s, options.throttle_delay_s(), options.steering_delay_s());
    return delayed ? StepInput(*delayed) : StepInput();
  }
  // Controls older than this before the newest state are no longer needed, s.
  static double ControlHorizonS(const Options& options) {
    return std::max(options.throttle_delay_s(), options.steering_delay_s());
  }

  static void InitialParams(const Options& options, double* actuator) {
    actuator[kActThrottleGain] = options.actuator.throttle_gain_mps_per_unit;
    actuator[kActThrottleOffset] = options.actuator.throttle_offset_mps;
    actuator[kActSteeringGain] = options.actuator.steering_gain_radps_per_unit;
    actuator[kActSteeringOffset] = options.actuator.steering_offset_radps;
  }
  static Eigen::Matrix<double, kParamSize, 1> ParamsPriorStddev(const Options& options) {
    const ActuatorPriorOptions& p = options.actuator_prior;
    return Eigen::Vector4d(p.throttle_gain_stddev, p.throttle_offset_stddev_mps,
                           p.steering_gain_stddev, p.steering_offset_stddev_radps);
  }
  // Random-walk intensities of the block (units per sqrt(s)), window only.
  static Eigen::Matrix<double, kParamSize, 1> ParamsRandomWalk(const Options& options) {
    const ActuatorPriorOptions& p = options.actuator_prior;
    return Eigen::Vector4d(p.throttle_gain_random_walk_per_sqrt_s,
                           p.throttle_offset_random_walk_mps_per_sqrt_s,
                           p.steering_gain_random_walk_per_sqrt_s,
                           p.steering_offset_random_walk_radps_per_sqrt_s);
  }
  static bool EstimateParams(const Options& options) { return options.actuator_prior.estimate; }

  template <typename T>
  static void Velocities(const T* actuator, const StepInput& input, T* v_mps, T* w_radps) {
    if (!input.known) {
      *v_mps = T(0.0);
      *w_radps = T(0.0);
      return;
    }
    *v_mps = actuator[kActThrottleGain] * T(input.u.u_throttle) + actuator[kActThrottleOffset];
    *w_radps = actuator[kActSteeringGain] * T(input.u.u_steering) + actuator[kActSteeringOffset];
  }

  template <typename T>
  static void ProcessError(const T* pose_k, const T* pose_k1, const T* actuator,
                           const StepInput& u, double dt_s, T* error) {
    T v_mps, w_radps;
    Velocities(actuator, u, &v_mps, &w_radps);
    T predicted[kTruckStateSize];
    PlanarKinematicsStep(pose_k, v_mps, w_radps, dt_s, predicted);
    BodyFrameError(pose_k[kTruckYaw], predicted[kTruckX] - pose_k1[kTruckX],
                   predicted[kTruckY] - pose_k1[kTruckY], &error[0], &error[1]);
    error[2] = WrapAngleDiff(predicted[kTruckYaw] - pose_k1[kTruckYaw]);
  }
  // Covariance of ProcessError over a step of dt_s: independent along-track,
  // lateral and yaw noises, variances noise^2 dt.
  static Eigen::Matrix3d ProcessCovariance(const Options& options, double dt_s) {
    return (Eigen::Vector3d(options.speed_noise_m_per_sqrt_s, options.lateral_noise_m_per_sqrt_s,
                            options.yaw_rate_noise_rad_per_sqrt_s)
                .array()
                .square() *
            dt_s)
        .matrix()
        .asDiagonal();
  }
  static void Predict(const double* pose, const double* actuator, const StepInput& u,
                      double dt_s, double* next) {
    double v_mps, w_radps;
    Velocities(actuator, u, &v_mps, &w_radps);
    PlanarKinematicsStep(pose, v_mps, w_radps, dt_s, next);
    next[kTruckYaw] = WrapAngleRad(next[kTruckYaw]);
  }

  static Eigen::Matrix<double, kTangentSize, 1> InitialStddev(const InitialUncertainty& u) {
    return Eigen::Vector3d(u.position_m, u.position_m, u.rotation_rad);
  }
  // The speed is the actuator model's at the commands in effect at the state.
  static void FillPose(const double* x, const double* actuator, const StepInput& u,
                       Eigen::Vector3d* position_world_m, double* yaw_rad,
                       Eigen::Quaterniond* q_world_body, Eigen::Vector3d* velocity_world_mps) {
    FillPlanarPose(x, position_world_m, yaw_rad, q_world_body);
    double v_mps, w_radps;
    Velocities(actuator, u, &v_mps, &w_radps);
    *velocity_world_mps = Eigen::Vector3d(v_mps * std::cos(x[kTruckYaw]),
                                          v_mps * std::sin(x[kTruckYaw]), 0.0);
  }
};

}  // namespace mocap
