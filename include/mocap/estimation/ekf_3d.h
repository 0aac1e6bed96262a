// Error-state extended Kalman filter on a spatial rigid body (--mode=ekf
// --model=constant_velocity_3d).
//
// - Nominal state: SpatialState (position, q_world_body, velocity, body angular
//   velocity); error state (12): dp, dtheta (body frame), dv, dw
//   (constant_velocity_3d.h). Covariance P over the error state.
// - Prediction: the constant_velocity_3d model in steps of at most
//   max_prediction_step_s: x = f(x), P = F P F^T + Q.
// - Observation: the world positions of the seen markers, predicted
//   z_i = R(q) marker_body_i + p, with H_i = [I, -R [marker_body_i]x, 0, 0].
//   Each marker is gated alone by its squared Mahalanobis distance against
//   gate_chi2 (3 dof); the accepted ones are fused together (Joseph form), the
//   correction injected (q = q Exp(dtheta)) and P transported by the reset
//   Jacobian G = diag(I, I - [dtheta/2]x, I, I).
// - Observability: with two markers fused the rotation about the line through
//   them gets no information and its variance grows with the angular process
//   noise; with one marker only the position is corrected. Missing (or
//   rejected) markers are predicted from the pose.
// - Status: uninitialized until a frame with >= 3 markers seen that are not on
//   one line (initialised by FitSpatialPose); tracking when a marker was fused;
//   predicted when none; lost after lost_timeout_s without (the prediction
//   continues and the next such frame re-initialises). After
//   reinit_after_rejected_ticks consecutive ticks in which >= 3 markers were
//   seen and all were rejected, the filter re-initialises from them. When only
//   some fail the gate but all the seen markers fit the layout
//   (reanchor_fit_rms_m), the pose is re-anchored at their rigid fit (counted in
//   total_reanchors()). With one or two markers seen, or three or more on one
//   line, and all rejected for reinit_after_rejected_ticks frames, the pose is
//   moved onto them as far as they determine it (TryReanchorFewMarkers).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/estimation/estimator.h"
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/rigid_body.h"
#include "mocap/model/spatial_pose_fit.h"  // FitSpatialPose, AlignSpatialPoseToSeenLine

namespace mocap {

struct Ekf3dOptions {
  ConstantVelocity3dOptions model;
  // Marker position noise, standard deviation per axis, m.
  double marker_noise_stddev_m = 0.001;
  // Gate: squared Mahalanobis distance of one marker's innovation (3 dof);
  // 16.27 is the 0.999 quantile of chi-square(3).
  double gate_chi2 = 16.27;
  int reinit_after_rejected_ticks = 3;
  // Re-anchoring: when >= 3 markers are seen, some fail the gate, and the rigid
  // fit of all of them has an RMS residual below this, the markers agree with
  // each other but not with the state (the pose drifted in a gap, typically
  // about an unobserved axis): the pose is reset to the fit (its covariance to
  // the initial one, velocities kept) and all of them are fused, m.
  double reanchor_fit_rms_m = 0.003;
  // No marker fused for longer than this: status lost.
  double lost_timeout_s = 5.0;
  // Longest single prediction step, s.
  double max_prediction_step_s = 0.02;
  // Use only the newest frame of each tick; false fuses them all in order.
  bool newest_frame_only = false;
  // Initial standard deviations (initialisation from the rigid fit).
  double init_position_stddev_m = 0.002;
  double init_rotation_stddev_rad = 0.02;
  double init_velocity_stddev_mps = 1.0;
  double init_angular_velocity_stddev_radps = 3.0;

  bool IsValid(std::string* error) const;
};

class Ekf3dEstimator : public Estimator {
 public:
  // Checks the options and that the body has >= 3 markers; nullptr with *error.
  static std::unique_ptr<Ekf3dEstimator> Create(const Ekf3dOptions& options, const RigidBody& body,
                                                std::string* error);

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override;
  std::string name() const override { return "ekf"; }

  // Predicted world position of `marker` and its Jacobian (3 x 12) with respect
  // to the error state, at `state`.
  void ObserveMarker(const SpatialState& state, int marker, Eigen::Vector3d* z,
                     Eigen::Matrix<double, 3, kErrorStateSize>* H) const;

  const SpatialState& state() const { return x_; }
  const ErrorStateMatrix& covariance() const { return P_; }
  bool initialized() const { return initialized_; }
  int total_markers_rejected() const { return total_rejected_; }
  int total_reanchors() const { return total_reanchors_; }

 private:
  Ekf3dEstimator(const Ekf3dOptions& options, const RigidBody& body);
  // Needs >= 3 seen markers; false when the fit fails.
  bool TryInitialize(const Frame& frame);
  // Resets the pose (p, q) to the rigid fit of the frame's seen markers when it
  // fits better than reanchor_fit_rms_m; keeps the velocities. False otherwise.
  bool TryReanchor(const Frame& frame);
  // One or two markers seen, or three or more on one line, and rejected for
  // reinit_after_rejected_ticks frames: the pose is moved onto them (two or more:
  // AlignSpatialPoseToSeenLine, the rotation about the line kept with its
  // variance; one: the position only) and the velocities' uncertainty reset to
  // the initial one. False when the seen markers do not fit their layout points
  // within reanchor_fit_rms_m RMS (two: their distance within 2
  // reanchor_fit_rms_m of the layout's).
  bool TryReanchorFewMarkers(const Frame& frame);
  void PredictTo(double time_s);
  // Fuses the frame's gated markers; fills used[i], *seen; returns the rejected count.
  int UpdateWithFrame(const Frame& frame, std::vector<bool>* used, int* seen);
  Estimate MakeEstimate(double time_s, const Frame* frame, const std::vector<bool>& used) const;

  Ekf3dOptions options_;
  RigidBody body_;
  bool initialized_ = false;
  SpatialState x_;
  ErrorStateMatrix P_ = ErrorStateMatrix::Identity();
  double state_time_s_ = 0.0;
  double last_fused_time_s_ = 0.0;
  int consecutive_rejected_ticks_ = 0;
  int total_rejected_ = 0;
  int total_reanchors_ = 0;
  bool lost_ = false;
};

}  // namespace mocap
