// What an estimator returns each tick: the pose, its covariance, every marker
// with its source, the status and the solve time. It belongs to core/ because
// the sinks (io/), the simulator's truth comparison (sim/) and the estimators
// all speak it, and none of them should depend on the estimation layer for it.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"

namespace mocap {

enum class MarkerSource { kMeasured, kPredicted };
const char* ToString(MarkerSource source);

// kTracking: at least one marker of the body was used this tick.
// kPredicted: no marker was seen this tick; the pose is the model's prediction.
// kLost: no marker has been seen for longer than the estimator's lost timeout.
// kOverrun: the solver did not finish within its budget; the pose is the prediction.
// kUninitialized: no pose yet (the body has not been seen well enough to start).
// kCalibrating: no pose yet: the body's layout is still being learned from the
// first frames (--layout_from=online, LayoutBootstrapEstimator).
enum class EstimateStatus { kUninitialized, kTracking, kPredicted, kLost, kOverrun, kCalibrating };
const char* ToString(EstimateStatus status);

// False for the statuses without a pose (kUninitialized, kCalibrating).
inline bool HasPose(EstimateStatus status) {
  return status != EstimateStatus::kUninitialized && status != EstimateStatus::kCalibrating;
}

// The status rule every estimator shares for an initialised body: kTracking when
// a marker was used this tick, kLost when none has been for longer than
// lost_timeout_s, kPredicted in between. (kOverrun is the window's own flag.)
EstimateStatus InitializedStatus(bool any_marker_used, double time_since_last_used_s,
                                 double lost_timeout_s);


struct Estimate {
  double time_s = 0.0;  // capture time of the state (the newest frame used, or the tick)
  EstimateStatus status = EstimateStatus::kUninitialized;

  // Pose of the body point P in the world frame. Planar bodies have z = 0 and
  // the orientation is the rotation about z by yaw_rad.
  Eigen::Vector3d position_world_m = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
  Eigen::Quaterniond q_world_body = Eigen::Quaterniond::Identity();
  Eigen::Vector3d velocity_world_mps = Eigen::Vector3d::Zero();

  // Covariance of the pose. Planar: 3x3 over (x_m, y_m, yaw_rad).
  // Spatial: 6x6 over (position m, rotation error rad in the body frame).
  Eigen::MatrixXd pose_covariance;
  bool covariance_valid = false;

  // The motion part of the state with the covariance of the whole state error,
  // where the estimator provides them (empty otherwise); the offline two-filter
  // smoother fuses them (two_filter_smoother.h).
  // Planar (unicycle model): motion = (speed along the heading m/s, yaw rate
  // rad/s); state_covariance 5x5 over (x, y, yaw, speed, yaw rate).
  // Spatial: motion = (velocity world m/s, angular velocity body rad/s);
  // state_covariance 12x12 over (dp world, dtheta body, dv world, dw body).
  Eigen::VectorXd motion;
  Eigen::MatrixXd state_covariance;

  // Every body marker, in the body's label order.
  std::vector<Eigen::Vector3d> marker_world_m;
  std::vector<MarkerSource> marker_source;

  double solve_us = 0.0;  // wall time of the whole tick inside the estimator
  int markers_rejected = 0;  // observations rejected by the gate this tick
  // Fixed-lag output (--lag_ticks): the number of ticks newer than this
  // state that the estimate used (the lag; fewer for the last ticks of an
  // offline input). 0: the newest state.
  int lag_ticks = 0;
  // No estimate yet at the lag (the first lag_ticks ticks of a run): carries
  // only the newest time and the markers seen; sinks skip it.
  bool pending = false;
};

// Every body marker for an estimate without a pose (!HasPose): the ones
// seen in `frame` as measured, the others NaN and predicted. frame may be null.
void SetMarkersSeenOnly(const Frame* frame, int num_markers, Estimate* estimate);

}  // namespace mocap
