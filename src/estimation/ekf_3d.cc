#include "mocap/estimation/ekf_3d.h"

#include <algorithm>

#include "mocap/core/math.h"
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

constexpr double kMinStepS = 1e-9;


}  // namespace

bool Ekf3dOptions::IsValid(std::string* error) const {
  if (!model.IsValid(error)) return false;
  const bool positive = CheckAllPositive(
      {
          {"marker_noise_stddev_m", marker_noise_stddev_m},
          {"gate_chi2", gate_chi2},
          {"reanchor_fit_rms_m", reanchor_fit_rms_m},
          {"lost_timeout_s", lost_timeout_s},
          {"max_prediction_step_s", max_prediction_step_s},
          {"init_position_stddev_m", init_position_stddev_m},
          {"init_rotation_stddev_rad", init_rotation_stddev_rad},
          {"init_velocity_stddev_mps", init_velocity_stddev_mps},
          {"init_angular_velocity_stddev_radps", init_angular_velocity_stddev_radps},
      },
      "ekf 3d: ", error);
  if (!positive) return false;
  if (reinit_after_rejected_ticks < 1) {
    *error = "ekf 3d: reinit_after_rejected_ticks must be >= 1, got " +
             std::to_string(reinit_after_rejected_ticks);
    return false;
  }
  return true;
}

std::unique_ptr<Ekf3dEstimator> Ekf3dEstimator::Create(const Ekf3dOptions& options,
                                                       const RigidBody& body, std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (body.num_markers() < 3) {
    *error = "ekf 3d: a spatial rigid body needs at least 3 markers, it has " +
             std::to_string(body.num_markers());
    return nullptr;
  }
  return std::unique_ptr<Ekf3dEstimator>(new Ekf3dEstimator(options, body));
}

Ekf3dEstimator::Ekf3dEstimator(const Ekf3dOptions& options, const RigidBody& body)
    : options_(options), body_(body) {}

void Ekf3dEstimator::ObserveMarker(const SpatialState& state, int marker, Eigen::Vector3d* z,
                                   Eigen::Matrix<double, 3, kErrorStateSize>* H) const {
  const Eigen::Matrix3d R = state.q_world_body.toRotationMatrix();
  const Eigen::Vector3d& b = body_.marker_body_m(marker);
  *z = R * b + state.position_world_m;
  H->setZero();
  H->block<3, 3>(0, kErrPosition) = Eigen::Matrix3d::Identity();
  // R Exp(dtheta) b ~= R b + R (dtheta x b) = R b - R [b]x dtheta.
  H->block<3, 3>(0, kErrRotation) = -R * SkewSymmetric(b);
}

bool Ekf3dEstimator::TryInitialize(const Frame& frame) {
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  std::string error;
  if (!FitSpatialPose(body_, frame, &p, &q, nullptr, &error)) return false;
  x_ = SpatialState();
  x_.position_world_m = p;
  x_.q_world_body = q;
  ErrorStateVector variance;
  variance.segment<3>(kErrPosition).setConstant(options_.init_position_stddev_m *
                                                options_.init_position_stddev_m);
  variance.segment<3>(kErrRotation).setConstant(options_.init_rotation_stddev_rad *
                                                options_.init_rotation_stddev_rad);
  variance.segment<3>(kErrVelocity).setConstant(options_.init_velocity_stddev_mps *
                                                options_.init_velocity_stddev_mps);
  variance.segment<3>(kErrAngularVelocity)
      .setConstant(options_.init_angular_velocity_stddev_radps *
                   options_.init_angular_velocity_stddev_radps);
  P_ = variance.asDiagonal();
  state_time_s_ = frame.time_s;
  last_fused_time_s_ = frame.time_s;
  initialized_ = true;
  lost_ = false;
  consecutive_rejected_ticks_ = 0;
  return true;
}

bool Ekf3dEstimator::TryReanchor(const Frame& frame) {
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  double rms_m = 0.0;
  std::string error;
  if (!FitSpatialPose(body_, frame, &p, &q, &rms_m, &error) ||
      !(rms_m < options_.reanchor_fit_rms_m)) {
    return false;
  }
  x_.position_world_m = p;
  x_.q_world_body = q;
  // Pose variances to the initial ones, their correlations with the velocities dropped.
  P_.topRows<6>().setZero();
  P_.leftCols<6>().setZero();
  P_.block<3, 3>(kErrPosition, kErrPosition) = Eigen::Matrix3d::Identity() *
                                               options_.init_position_stddev_m *
                                               options_.init_position_stddev_m;
  P_.block<3, 3>(kErrRotation, kErrRotation) = Eigen::Matrix3d::Identity() *
                                               options_.init_rotation_stddev_rad *
                                               options_.init_rotation_stddev_rad;
  ++total_reanchors_;
  return true;
}

bool Ekf3dEstimator::TryReanchorFewMarkers(const Frame& frame) {
  std::vector<int> seen;
  for (int i = 0; i < body_.num_markers(); ++i) {
    if (frame.marker_world_m[i] && frame.marker_world_m[i]->allFinite()) seen.push_back(i);
  }
  if (seen.empty()) return false;
  Eigen::Quaterniond q = x_.q_world_body;
  Eigen::Vector3d p;
  Eigen::Matrix3d rotation_covariance = P_.block<3, 3>(kErrRotation, kErrRotation);
  const double init_rotation_variance = options_.init_rotation_stddev_rad * options_.init_rotation_stddev_rad;
  if (seen.size() >= 2) {
    // Two markers, or more on one line: the smallest rotation that turns the
    // predicted line onto the seen one; the rotation about the line stays the
    // prediction's, with its variance. Markers that do not fit their layout
    // points (a mislabel; for a pair, a distance off by 2 reanchor_fit_rms_m): no
    // re-anchor.
    double rms_m = 0.0;
    Eigen::Vector3d axis;
    std::string error;
    if (!AlignSpatialPoseToSeenLine(body_, frame, x_.q_world_body, &p, &q, &rms_m, &error, &axis) ||
        !(rms_m < options_.reanchor_fit_rms_m)) {
      return false;
    }
    const double about_axis = std::max(axis.dot(rotation_covariance * axis), init_rotation_variance);
    rotation_covariance = init_rotation_variance * Eigen::Matrix3d::Identity() +
                          (about_axis - init_rotation_variance) * axis * axis.transpose();
  } else {
    // One marker: the position only; the rotation stays the prediction's.
    p = *frame.marker_world_m[seen[0]] - q * body_.marker_body_m(seen[0]);
  }
  x_.position_world_m = p;
  x_.q_world_body = q;
  // The velocities led the prediction away from the markers: back to the initial
  // uncertainty, all correlations dropped.
  ErrorStateVector variance;
  variance.segment<3>(kErrPosition).setConstant(options_.init_position_stddev_m * options_.init_position_stddev_m);
  variance.segment<3>(kErrRotation).setZero();
  variance.segment<3>(kErrVelocity).setConstant(options_.init_velocity_stddev_mps * options_.init_velocity_stddev_mps);
  variance.segment<3>(kErrAngularVelocity)
      .setConstant(options_.init_angular_velocity_stddev_radps * options_.init_angular_velocity_stddev_radps);
  P_ = variance.asDiagonal();
  P_.block<3, 3>(kErrRotation, kErrRotation) = 0.5 * (rotation_covariance + rotation_covariance.transpose());
  ++total_reanchors_;
  return true;
}

void Ekf3dEstimator::PredictTo(double time_s) {
  while (time_s - state_time_s_ > kMinStepS) {
    const double dt_s = std::min(options_.max_prediction_step_s, time_s - state_time_s_);
    const ErrorStateMatrix F = ConstantVelocity3dTransition(x_, dt_s);
    x_ = ConstantVelocity3dPredict(x_, dt_s);
    P_ = F * P_ * F.transpose() + ConstantVelocity3dProcessNoise(options_.model, dt_s);
    state_time_s_ += dt_s;
  }
  P_ = 0.5 * (P_ + P_.transpose()).eval();
}

int Ekf3dEstimator::UpdateWithFrame(const Frame& frame, std::vector<bool>* used, int* seen) {
  const int num_markers = body_.num_markers();
  used->assign(num_markers, false);
  *seen = 0;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  std::vector<int> accepted;
  int rejected = 0;
  Eigen::Vector3d z_pred;
  Eigen::Matrix<double, 3, kErrorStateSize> H;
  for (int i = 0; i < num_markers; ++i) {
    const std::optional<Eigen::Vector3d>& z = frame.marker_world_m[i];
    if (!z || !z->allFinite()) continue;
    ++*seen;
    ObserveMarker(x_, i, &z_pred, &H);
    const Eigen::Vector3d innovation = *z - z_pred;
    const Eigen::Matrix3d S = H * P_ * H.transpose() + r * Eigen::Matrix3d::Identity();
    const double d2 = innovation.dot(S.ldlt().solve(innovation));
    if (!(d2 <= options_.gate_chi2)) {
      ++rejected;
      continue;
    }
    accepted.push_back(i);
  }
  if (rejected > 0 && *seen >= 3 && TryReanchor(frame)) {
    // The markers agree with each other: fuse them all at the re-anchored pose.
    rejected = 0;
    accepted.clear();
    for (int i = 0; i < num_markers; ++i) {
      if (frame.marker_world_m[i] && frame.marker_world_m[i]->allFinite()) accepted.push_back(i);
    }
  }
  if (accepted.empty()) return rejected;
  const int m = static_cast<int>(accepted.size());
  Eigen::VectorXd innovation(3 * m);
  Eigen::MatrixXd H_all(3 * m, static_cast<int>(kErrorStateSize));
  for (int a = 0; a < m; ++a) {
    ObserveMarker(x_, accepted[a], &z_pred, &H);
    innovation.segment<3>(3 * a) = *frame.marker_world_m[accepted[a]] - z_pred;
    H_all.middleRows<3>(3 * a) = H;
    (*used)[accepted[a]] = true;
  }
  const Eigen::MatrixXd R_all = r * Eigen::MatrixXd::Identity(3 * m, 3 * m);
  const Eigen::MatrixXd S = H_all * P_ * H_all.transpose() + R_all;
  const Eigen::MatrixXd K = S.ldlt().solve(H_all * P_).transpose();  // P H^T S^-1
  const ErrorStateVector delta = K * innovation;
  x_ = BoxPlus(x_, delta);
  const ErrorStateMatrix I_KH = ErrorStateMatrix::Identity() - K * H_all;
  ErrorStateMatrix P = I_KH * P_ * I_KH.transpose() + K * R_all * K.transpose();  // Joseph
  // Reset: the error is now about the corrected nominal rotation.
  ErrorStateMatrix G = ErrorStateMatrix::Identity();
  G.block<3, 3>(kErrRotation, kErrRotation) -=
      SkewSymmetric(Eigen::Vector3d(0.5 * delta.segment<3>(kErrRotation)));
  P = G * P * G.transpose();
  P_ = 0.5 * (P + P.transpose());
  return rejected;
}

Estimate Ekf3dEstimator::MakeEstimate(double time_s, const Frame* frame,
                                      const std::vector<bool>& used) const {
  Estimate e;
  e.time_s = time_s;
  const int num_markers = body_.num_markers();
  e.marker_world_m.assign(num_markers,
                          Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  e.marker_source.assign(num_markers, MarkerSource::kPredicted);
  if (!initialized_) {
    for (int i = 0; i < num_markers && frame != nullptr; ++i) {
      if (frame->marker_world_m[i]) {
        e.marker_world_m[i] = *frame->marker_world_m[i];
        e.marker_source[i] = MarkerSource::kMeasured;
      }
    }
    return e;
  }
  e.position_world_m = x_.position_world_m;
  e.q_world_body = x_.q_world_body;
  const Eigen::Matrix3d R = x_.q_world_body.toRotationMatrix();
  e.yaw_rad = std::atan2(R(1, 0), R(0, 0));
  e.velocity_world_mps = x_.velocity_world_mps;
  e.pose_covariance = P_.topLeftCorner<6, 6>();
  e.covariance_valid = true;
  e.motion.resize(6);
  e.motion << x_.velocity_world_mps, x_.angular_velocity_body_radps;
  e.state_covariance = P_;
  for (int j = 0; j < num_markers; ++j) {
    if (!used.empty() && used[j] && frame != nullptr) {
      e.marker_world_m[j] = *frame->marker_world_m[j];
      e.marker_source[j] = MarkerSource::kMeasured;
    } else {
      e.marker_world_m[j] = R * body_.marker_body_m(j) + x_.position_world_m;
    }
  }
  return e;
}

Estimate Ekf3dEstimator::Update(const std::vector<Frame>& frames, double tick_time_s) {
  const auto start = std::chrono::steady_clock::now();
  for (const Frame& frame : frames) {
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), body_.num_markers())
        << "frame " << frame.frame_index << " does not hold the body's markers";
  }
  std::vector<const Frame*> to_fuse;
  if (!frames.empty()) {
    if (options_.newest_frame_only) {
      to_fuse.push_back(&frames.back());
    } else {
      for (const Frame& frame : frames) to_fuse.push_back(&frame);
    }
  }
  std::vector<bool> used;
  const Frame* last_frame = nullptr;
  int rejected_this_tick = 0;
  auto mark_seen_used = [&](const Frame& frame) {
    used.assign(body_.num_markers(), false);
    for (int i = 0; i < body_.num_markers(); ++i) used[i] = frame.marker_world_m[i].has_value();
  };
  for (const Frame* frame : to_fuse) {
    last_frame = frame;
    if (!initialized_ || (lost_ && frame->NumSeen() >= 3)) {
      if (TryInitialize(*frame)) {
        mark_seen_used(*frame);
      } else {
        used.clear();
      }
      continue;
    }
    if (frame->time_s > state_time_s_) PredictTo(frame->time_s);
    int seen = 0;
    const int rejected = UpdateWithFrame(*frame, &used, &seen);
    rejected_this_tick += rejected;
    total_rejected_ += rejected;
    const bool any_used = std::find(used.begin(), used.end(), true) != used.end();
    if (any_used) {
      last_fused_time_s_ = frame->time_s;
      consecutive_rejected_ticks_ = 0;
    } else if (seen >= 1 && rejected == seen) {
      if (++consecutive_rejected_ticks_ < options_.reinit_after_rejected_ticks) continue;
      if (seen >= 3 && TryInitialize(*frame)) {
        mark_seen_used(*frame);
      } else if (TryReanchorFewMarkers(*frame)) {
        // One or two markers, or three or more on one line (TryInitialize refuses those).
        consecutive_rejected_ticks_ = 0;
        const int rejected_again = UpdateWithFrame(*frame, &used, &seen);
        rejected_this_tick += rejected_again - rejected;
        total_rejected_ += rejected_again - rejected;
        if (std::find(used.begin(), used.end(), true) != used.end()) last_fused_time_s_ = frame->time_s;
      }
    }
  }
  double estimate_time_s = last_frame != nullptr ? last_frame->time_s : tick_time_s;
  if (initialized_ && last_frame == nullptr && tick_time_s > state_time_s_) PredictTo(tick_time_s);
  if (initialized_) estimate_time_s = std::max(estimate_time_s, state_time_s_);
  Estimate e = MakeEstimate(estimate_time_s, last_frame, used);
  if (initialized_) {
    const bool any_used = std::find(used.begin(), used.end(), true) != used.end();
    e.status = InitializedStatus(any_used, estimate_time_s - last_fused_time_s_,
                                 options_.lost_timeout_s);
    if (e.status == EstimateStatus::kLost) lost_ = true;
  }
  e.markers_rejected = rejected_this_tick;
  e.solve_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
  return e;
}

}  // namespace mocap
