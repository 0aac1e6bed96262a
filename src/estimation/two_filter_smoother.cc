#include "mocap/estimation/two_filter_smoother.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <Eigen/Cholesky>
#include <glog/logging.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/planar_kinematics.h"

namespace mocap {
namespace {

bool HasPose(const Estimate& e) { return mocap::HasPose(e.status); }

bool UsableCovariance(const Estimate& e, int size) {
  return e.covariance_valid && e.pose_covariance.rows() == size && e.pose_covariance.cols() == size &&
         e.pose_covariance.allFinite();
}

// Tangent difference b [-] a: planar (dx, dy, wrapped dyaw); spatial (dp, Log(qa^-1 qb)).
Eigen::VectorXd PoseDifference(const Estimate& a, const Estimate& b, bool spatial) {
  if (!spatial) {
    Eigen::VectorXd d(3);
    d << b.position_world_m.x() - a.position_world_m.x(), b.position_world_m.y() - a.position_world_m.y(),
        WrapAngleRad(b.yaw_rad - a.yaw_rad);
    return d;
  }
  Eigen::VectorXd d(6);
  d.head<3>() = b.position_world_m - a.position_world_m;
  d.tail<3>() = QuaternionLog(Eigen::Quaterniond(a.q_world_body.conjugate() * b.q_world_body));
  return d;
}

// a [+] d, for the pose fields of an estimate.
void ApplyPoseStep(const Eigen::VectorXd& d, bool spatial, Estimate* e) {
  if (!spatial) {
    e->position_world_m.x() += d(0);
    e->position_world_m.y() += d(1);
    e->yaw_rad = WrapAngleRad(e->yaw_rad + d(2));
    e->q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(e->yaw_rad, Eigen::Vector3d::UnitZ()));
    return;
  }
  e->position_world_m += d.head<3>();
  e->q_world_body = (e->q_world_body * QuaternionExp(Eigen::Vector3d(d.tail<3>()))).normalized();
  const Eigen::Matrix3d R = e->q_world_body.toRotationMatrix();
  e->yaw_rad = std::atan2(R(1, 0), R(0, 0));
}

bool HasFullState(const Estimate& e, int pose_size, int motion_size) {
  const int size = pose_size + motion_size;
  return e.motion.size() == motion_size && e.state_covariance.rows() == size &&
         e.state_covariance.cols() == size && e.motion.allFinite() && e.state_covariance.allFinite();
}

// Inverse of a symmetric positive definite matrix, false when it is not one.
bool SpdInverse(const Eigen::MatrixXd& a, Eigen::MatrixXd* inverse) {
  const Eigen::LLT<Eigen::MatrixXd> llt(a);
  if (llt.info() != Eigen::Success) return false;
  *inverse = llt.solve(Eigen::MatrixXd::Identity(a.rows(), a.cols()));
  return inverse->allFinite();
}

// The backward estimator's estimate in forward time: its velocities change sign,
// with the covariance between them and the pose.
Estimate InForwardTime(const Estimate& backward, int pose_size, int motion_size) {
  Estimate e = backward;
  e.velocity_world_mps = -backward.velocity_world_mps;
  if (HasFullState(backward, pose_size, motion_size)) {
    e.motion = -backward.motion;
    e.state_covariance.bottomLeftCorner(motion_size, pose_size) *= -1.0;
    e.state_covariance.topRightCorner(pose_size, motion_size) *= -1.0;
  }
  return e;
}

// Information-weighted fusion of f and b (both in forward time, both with a pose)
// on the tangent space at f, over the whole state when `full`, else the pose.
// False when a covariance cannot be inverted.
bool FuseByInformation(const Estimate& f, const Estimate& b, bool full, int size, int motion_size,
                       bool spatial, Estimate* e) {
  const Eigen::MatrixXd& covariance_f = full ? f.state_covariance : f.pose_covariance;
  const Eigen::MatrixXd& covariance_b = full ? b.state_covariance : b.pose_covariance;
  Eigen::MatrixXd info_f, info_b, covariance;
  if (!SpdInverse(covariance_f, &info_f) || !SpdInverse(covariance_b, &info_b) ||
      !SpdInverse(info_f + info_b, &covariance)) {
    return false;
  }
  Eigen::VectorXd d(covariance.rows());
  d.head(size) = PoseDifference(f, b, spatial);
  if (full) d.tail(motion_size) = b.motion - f.motion;
  const Eigen::VectorXd step = covariance * info_b * d;
  *e = f;
  ApplyPoseStep(step.head(size), spatial, e);
  e->pose_covariance = covariance.topLeftCorner(size, size);
  e->covariance_valid = true;
  if (full) {
    e->motion = f.motion + step.tail(motion_size);
    e->state_covariance = covariance;
    e->velocity_world_mps =
        spatial ? Eigen::Vector3d(e->motion.head<3>())
                : Eigen::Vector3d(e->motion(0) * std::cos(e->yaw_rad), e->motion(0) * std::sin(e->yaw_rad), 0.0);
  } else {
    e->motion.resize(0);
    e->state_covariance.resize(0, 0);
  }
  return true;
}

// Both estimates have a pose: the whole state fused where both report it, else
// the poses; with one usable covariance that side as it is; with none the midpoint.
Estimate FusePoses(const Estimate& f, const Estimate& b, int size, int motion_size, bool spatial) {
  Estimate e;
  const bool full = HasFullState(f, size, motion_size) && HasFullState(b, size, motion_size);
  const bool poses = UsableCovariance(f, size) && UsableCovariance(b, size);
  if (!(full && FuseByInformation(f, b, true, size, motion_size, spatial, &e)) &&
      !(poses && FuseByInformation(f, b, false, size, motion_size, spatial, &e))) {
    if (UsableCovariance(b, size) && !UsableCovariance(f, size)) {
      e = b;
    } else {
      e = f;
      if (!UsableCovariance(f, size)) {
        ApplyPoseStep(0.5 * PoseDifference(f, b, spatial), spatial, &e);  // the midpoint
        e.covariance_valid = false;
      }
    }
  }
  const bool lost = f.status == EstimateStatus::kLost && b.status == EstimateStatus::kLost;
  e.status = lost ? EstimateStatus::kLost : EstimateStatus::kPredicted;
  return e;
}

}  // namespace

Recording TimeReversed(const Recording& recording) {
  Recording reversed(recording.labels(), recording.rate_hz());
  reversed.first_frame_number = recording.first_frame_number;
  reversed.source_units = recording.source_units;
  reversed.planar = recording.planar;
  const int n = recording.num_frames();
  if (n == 0) return reversed;
  const double mirror_s = recording.time_s(0) + recording.time_s(n - 1);
  for (int i = 0; i < n; ++i) {
    const int f = n - 1 - i;
    const int g = reversed.AddFrame(mirror_s - recording.time_s(f));
    for (int m = 0; m < recording.num_markers(); ++m) {
      if (recording.IsSeen(f, m)) reversed.SetPosition(g, m, recording.Position(f, m));
    }
  }
  return reversed;
}

Estimate FuseForwardBackward(const Estimate& forward, const Estimate& backward, const RigidBody& body,
                             bool spatial, const Frame& frame) {
  const int m = body.num_markers();
  CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), m);
  const int size = spatial ? 6 : 3;
  const int motion_size = spatial ? 6 : 2;
  const Estimate b = InForwardTime(backward, size, motion_size);
  Estimate e;
  if (!HasPose(forward) && !HasPose(b)) {
    e = forward;
    SetMarkersSeenOnly(&frame, m, &e);
  } else if (!HasPose(forward) || !HasPose(b)) {
    e = HasPose(forward) ? forward : b;
  } else {
    e = FusePoses(forward, b, size, motion_size, spatial);
  }
  e.time_s = frame.time_s;
  e.solve_us = forward.solve_us + backward.solve_us;
  e.markers_rejected = forward.markers_rejected + backward.markers_rejected;
  if (!HasPose(e)) return e;
  // Markers: the fused pose for every marker, the frame's own for the seen ones.
  const Eigen::Matrix3d R = e.q_world_body.toRotationMatrix();
  e.marker_world_m.assign(m, Eigen::Vector3d::Zero());
  e.marker_source.assign(m, MarkerSource::kPredicted);
  bool any_measured = false;
  for (int i = 0; i < m; ++i) {
    if (spatial) {
      e.marker_world_m[i] = R * body.marker_body_m(i) + e.position_world_m;
    } else {
      e.marker_world_m[i] =
          MarkerWorldPlanar(body, PlanarPose{e.position_world_m.x(), e.position_world_m.y(), e.yaw_rad}, i);
    }
    // A seen marker that either estimator used is kept as measured (one that both
    // gated out stays predicted).
    const bool used = (HasPose(forward) && forward.marker_source[i] == MarkerSource::kMeasured) ||
                      (HasPose(backward) && backward.marker_source[i] == MarkerSource::kMeasured);
    if (frame.marker_world_m[i] && used) {
      e.marker_world_m[i] = *frame.marker_world_m[i];
      e.marker_source[i] = MarkerSource::kMeasured;
      any_measured = true;
    }
  }
  if (any_measured) e.status = EstimateStatus::kTracking;
  return e;
}

bool SmoothOffline(const Recording& body_recording, const EstimatorConfig& config, const RigidBody& body,
                   std::vector<Estimate>* estimates, std::string* error) {
  CHECK(estimates != nullptr && error != nullptr);
  estimates->clear();
  if (!config.spatial && config.model.kind == ProcessModelKind::kTruck) {
    *error = "smoothing: the truck model is driven by delayed commands and cannot run backwards in "
             "time; use --model=unicycle (or a spatial model)";
    return false;
  }
  if (body_recording.num_markers() != body.num_markers()) {
    *error = "smoothing: the recording has " + std::to_string(body_recording.num_markers()) +
             " markers, the body " + std::to_string(body.num_markers());
    return false;
  }
  EstimatorConfig every_frame = config;
  every_frame.rate_hz = 0.0;
  std::unique_ptr<Estimator> forward = CreateEstimator(every_frame, body, error);
  if (forward == nullptr) return false;
  std::unique_ptr<Estimator> backward = CreateEstimator(every_frame, body, error);
  if (backward == nullptr) return false;
  OfflineRunOptions run_options;
  run_options.rate_hz = 0.0;
  std::vector<Estimate> forward_estimates, backward_estimates;
  if (!RunOffline(body_recording, run_options, forward.get(), &forward_estimates, error)) return false;
  const Recording reversed = TimeReversed(body_recording);
  if (!RunOffline(reversed, run_options, backward.get(), &backward_estimates, error)) return false;
  const int n = body_recording.num_frames();
  CHECK_EQ(static_cast<int>(forward_estimates.size()), n);
  CHECK_EQ(static_cast<int>(backward_estimates.size()), n);
  estimates->reserve(n);
  for (int f = 0; f < n; ++f) {
    estimates->push_back(FuseForwardBackward(forward_estimates[f], backward_estimates[n - 1 - f], body,
                                             config.spatial, body_recording.FrameAt(f)));
  }
  return true;
}

}  // namespace mocap
