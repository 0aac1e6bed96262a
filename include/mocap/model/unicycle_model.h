// The control-free planar model as a state model (state_model.h): state
// (x_m, y_m, yaw_rad, v_mps, w_radps), speed and yaw rate held over a step and
// perturbed by random-walk accelerations (planar_kinematics.h, UnicycleStep).
//
// Process residual of a step k -> k+1 (dt):
//   e = g(state_k, dt) - state_k1,
//   r = [ R(yaw_k)^T e_xy ; wrap(e_yaw) ; e_v ; e_w ]
// with the covariance of the integrated random walks (ProcessCovariance): an
// acceleration noise of density q^2 gives the along-track error and the speed
// (and the heading error and the yaw rate) q^2 [dt^3/3, dt^2/2; dt^2/2, dt];
// the lateral slip is a white noise.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "mocap/core/math.h"
#include "mocap/model/control_history.h"
#include "mocap/model/process_model.h"
#include "mocap/model/state_model.h"
#include "mocap/model/truck_model.h"  // BodyFrameError

namespace mocap {

struct UnicycleModel : PlanarModelBase<kUnicycleStateSize> {
  using Options = UnicycleModelOptions;
  static constexpr const char* kName = "unicycle";
  static constexpr int kParamSize = 0;
  struct StepInput {};

  static StepInput InputAt(const ControlHistory&, const Options&, double) { return {}; }
  static double ControlHorizonS(const Options&) { return 0.0; }

  template <typename T>
  static void ProcessError(const T* state_k, const T* state_k1, const T* /*params*/,
                           const StepInput&, double dt_s, T* error) {
    T predicted[kUnicycleStateSize];
    UnicycleStep(state_k, dt_s, predicted);
    BodyFrameError(state_k[kUniYaw], predicted[kUniX] - state_k1[kUniX],
                   predicted[kUniY] - state_k1[kUniY], &error[0], &error[1]);
    error[kUniYaw] = WrapAngleDiff(predicted[kUniYaw] - state_k1[kUniYaw]);
    error[kUniV] = predicted[kUniV] - state_k1[kUniV];
    error[kUniW] = predicted[kUniW] - state_k1[kUniW];
  }
  // Covariance of ProcessError over a step of dt_s (along, across, yaw, v, w):
  // the white accelerations integrated twice along the heading and in yaw
  // (IntegratedRandomWalk), the lateral slip a white noise.
  static Eigen::Matrix<double, 5, 5> ProcessCovariance(const Options& options, double dt_s) {
    const double qa = options.linear_acceleration_noise_mps2_sqrt_s *
                      options.linear_acceleration_noise_mps2_sqrt_s;
    const double qw = options.angular_acceleration_noise_radps2_sqrt_s *
                      options.angular_acceleration_noise_radps2_sqrt_s;
    const Eigen::Matrix2d along = IntegratedRandomWalk(qa, dt_s);
    const Eigen::Matrix2d yaw = IntegratedRandomWalk(qw, dt_s);
    Eigen::Matrix<double, 5, 5> covariance = Eigen::Matrix<double, 5, 5>::Zero();
    const int along_pair[2] = {0, kUniV};
    const int yaw_pair[2] = {kUniYaw, kUniW};
    for (int r = 0; r < 2; ++r) {
      for (int c = 0; c < 2; ++c) {
        covariance(along_pair[r], along_pair[c]) = along(r, c);
        covariance(yaw_pair[r], yaw_pair[c]) = yaw(r, c);
      }
    }
    covariance(1, 1) = options.lateral_noise_m_per_sqrt_s * options.lateral_noise_m_per_sqrt_s * dt_s;
    return covariance;
  }
  static void Predict(const double* state, const double* /*params*/, const StepInput&,
                      double dt_s, double* next) {
    UnicycleStep(state, dt_s, next);
    next[kUniYaw] = WrapAngleRad(next[kUniYaw]);
  }

  static Eigen::Matrix<double, kTangentSize, 1> InitialStddev(const InitialUncertainty& u) {
    Eigen::Matrix<double, kTangentSize, 1> stddev;
    stddev << u.position_m, u.position_m, u.rotation_rad, u.velocity_mps, u.angular_velocity_radps;
    return stddev;
  }
  static void FillPose(const double* x, const double* /*params*/, const StepInput&,
                       Eigen::Vector3d* position_world_m, double* yaw_rad,
                       Eigen::Quaterniond* q_world_body, Eigen::Vector3d* velocity_world_mps) {
    FillPlanarPose(x, position_world_m, yaw_rad, q_world_body);
    *velocity_world_mps = Eigen::Vector3d(x[kUniV] * std::cos(x[kUniYaw]),
                                          x[kUniV] * std::sin(x[kUniYaw]), 0.0);
  }
};

}  // namespace mocap
