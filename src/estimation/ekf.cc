#include "mocap/estimation/ekf.h"

#include <chrono>

#include "mocap/core/math.h"
#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/model/planar_kinematics.h"

namespace mocap {
namespace {

// Prediction steps shorter than this are skipped (times are sums of floats).
constexpr double kMinStepS = 1e-9;


}  // namespace

bool EkfOptions::IsValid(std::string* error) const {
  if (!model.IsValid(error)) return false;
  if (!Positive(marker_noise_stddev_m)) {
    *error = "ekf: marker_noise_stddev_m must be > 0, got " + std::to_string(marker_noise_stddev_m);
    return false;
  }
  if (!Positive(gate_chi2)) {
    *error = "ekf: gate_chi2 must be > 0, got " + std::to_string(gate_chi2);
    return false;
  }
  if (reinit_after_rejected_ticks < 1) {
    *error = "ekf: reinit_after_rejected_ticks must be >= 1";
    return false;
  }
  if (!Positive(lost_timeout_s) || !Positive(max_prediction_step_s)) {
    *error = "ekf: lost_timeout_s and max_prediction_step_s must be > 0";
    return false;
  }
  if (!Positive(init_position_stddev_m) || !Positive(init_yaw_stddev_rad) ||
      !Positive(init_speed_stddev_mps) || !Positive(init_yaw_rate_stddev_radps)) {
    *error = "ekf: the initial standard deviations must be > 0";
    return false;
  }
  return true;
}

std::unique_ptr<EkfEstimator> EkfEstimator::Create(const EkfOptions& options, const RigidBody& body,
                                                   std::string* error) {
  CHECK(error != nullptr);
  if (!options.IsValid(error)) return nullptr;
  if (body.num_markers() < 2) {
    *error = "ekf: the rigid body needs at least 2 markers, it has " + std::to_string(body.num_markers());
    return nullptr;
  }
  if (options.model.kind == ProcessModelKind::kTruck) {
    const TruckActuatorModel& a = options.model.truck.actuator;
    if (a.throttle_gain_mps_per_unit == 0.0 && a.throttle_offset_mps == 0.0 &&
        a.steering_gain_radps_per_unit == 0.0 && a.steering_offset_radps == 0.0) {
      *error = "ekf: the truck model needs its actuator models (h, m, k, n are all 0; fit them "
               "with FitTruckActuatorModel)";
      return nullptr;
    }
  }
  return std::unique_ptr<EkfEstimator>(new EkfEstimator(options, body));
}

EkfEstimator::EkfEstimator(const EkfOptions& options, const RigidBody& body)
    : options_(options), body_(body) {
  x_ = Eigen::VectorXd::Zero(state_size());
  P_ = Eigen::MatrixXd::Identity(state_size(), state_size());
}

int EkfEstimator::state_size() const {
  return options_.model.kind == ProcessModelKind::kTruck ? static_cast<int>(kTruckStateSize)
                                                         : static_cast<int>(kUnicycleStateSize);
}

void EkfEstimator::PredictStep(const Eigen::VectorXd& x, double time_s, double dt_s,
                               Eigen::VectorXd* next, Eigen::MatrixXd* F, Eigen::MatrixXd* Q) const {
  CHECK_EQ(x.size(), state_size());
  StateVector next_bounded;
  StateMatrix F_bounded, Q_bounded;
  PredictStep(x.data(), time_s, dt_s, &next_bounded, &F_bounded, &Q_bounded);
  *next = next_bounded;
  *F = F_bounded;
  *Q = Q_bounded;
}

void EkfEstimator::PredictStep(const double* x, double time_s, double dt_s, StateVector* next,
                               StateMatrix* F, StateMatrix* Q) const {
  const int n = state_size();
  next->resize(n);
  F->setIdentity(n, n);
  Q->setZero(n, n);
  double v = 0.0, w = 0.0;
  if (options_.model.kind == ProcessModelKind::kTruck) {
    const TruckModelOptions& truck = options_.model.truck;
    const std::optional<Controls> u =
        controls_.Delayed(time_s, truck.throttle_delay_s(), truck.steering_delay_s());
    if (u) {
      v = truck.actuator.SpeedMps(u->u_throttle);
      w = truck.actuator.YawRateRadps(u->u_steering);
    }
    PlanarKinematicsStep(x, v, w, dt_s, next->data());
  } else {
    v = x[kUniV];
    w = x[kUniW];
    UnicycleStep(x, dt_s, next->data());
  }
  const double mid = x[kTruckYaw] + 0.5 * dt_s * w;
  const double c = std::cos(mid), s = std::sin(mid);
  (*F)(kTruckX, kTruckYaw) = -v * dt_s * s;
  (*F)(kTruckY, kTruckYaw) = v * dt_s * c;
  const Eigen::Vector2d heading(c, s), lateral(-s, c);
  if (options_.model.kind == ProcessModelKind::kTruck) {
    const TruckModelOptions& truck = options_.model.truck;
    // Q = G diag(q_v^2 / dt, q_w^2 / dt) G^T with G = d next / d (v, w), plus lateral slip.
    Eigen::Matrix<double, 3, 2> G;
    G << dt_s * c, -0.5 * v * dt_s * dt_s * s,
         dt_s * s, 0.5 * v * dt_s * dt_s * c,
         0.0, dt_s;
    const Eigen::Vector2d sigma2(truck.speed_noise_m_per_sqrt_s * truck.speed_noise_m_per_sqrt_s / dt_s,
                                 truck.yaw_rate_noise_rad_per_sqrt_s *
                                     truck.yaw_rate_noise_rad_per_sqrt_s / dt_s);
    Q->noalias() = G * sigma2.asDiagonal() * G.transpose();
    Q->topLeftCorner<2, 2>() += truck.lateral_noise_m_per_sqrt_s * truck.lateral_noise_m_per_sqrt_s *
                                dt_s * lateral * lateral.transpose();
  } else {
    const UnicycleModelOptions& uni = options_.model.unicycle;
    (*F)(kUniX, kUniV) = dt_s * c;
    (*F)(kUniY, kUniV) = dt_s * s;
    (*F)(kUniX, kUniW) = -0.5 * v * dt_s * dt_s * s;
    (*F)(kUniY, kUniW) = 0.5 * v * dt_s * dt_s * c;
    (*F)(kUniYaw, kUniW) = dt_s;
    // White accelerations integrated twice along the heading and in yaw.
    const double qa = uni.linear_acceleration_noise_mps2_sqrt_s * uni.linear_acceleration_noise_mps2_sqrt_s;
    const double qw = uni.angular_acceleration_noise_radps2_sqrt_s * uni.angular_acceleration_noise_radps2_sqrt_s;
    const double dt2 = dt_s * dt_s, dt3 = dt2 * dt_s;
    Q->topLeftCorner<2, 2>() = qa * dt3 / 3.0 * heading * heading.transpose() +
                               uni.lateral_noise_m_per_sqrt_s * uni.lateral_noise_m_per_sqrt_s * dt_s *
                                   lateral * lateral.transpose();
    Q->block<2, 1>(kUniX, kUniV) = qa * dt2 / 2.0 * heading;
    Q->block<1, 2>(kUniV, kUniX) = qa * dt2 / 2.0 * heading.transpose();
    (*Q)(kUniV, kUniV) = qa * dt_s;
    (*Q)(kUniYaw, kUniYaw) = qw * dt3 / 3.0;
    (*Q)(kUniYaw, kUniW) = (*Q)(kUniW, kUniYaw) = qw * dt2 / 2.0;
    (*Q)(kUniW, kUniW) = qw * dt_s;
  }
}

void EkfEstimator::ObserveMarker(const Eigen::VectorXd& x, int marker, Eigen::Vector2d* z,
                                 Eigen::MatrixXd* H) const {
  CHECK_EQ(x.size(), state_size());
  MarkerJacobian H_bounded;
  ObserveMarker(x.data(), marker, z, &H_bounded);
  *H = H_bounded;
}

void EkfEstimator::ObserveMarker(const double* x, int marker, Eigen::Vector2d* z,
                                 MarkerJacobian* H) const {
  const Eigen::Vector2d b = body_.marker_body_m(marker).head<2>();
  const double c = std::cos(x[kTruckYaw]), s = std::sin(x[kTruckYaw]);
  *z = Eigen::Vector2d(c * b.x() - s * b.y() + x[kTruckX], s * b.x() + c * b.y() + x[kTruckY]);
  H->setZero(2, state_size());
  (*H)(0, kTruckX) = 1.0;
  (*H)(1, kTruckY) = 1.0;
  (*H)(0, kTruckYaw) = -s * b.x() - c * b.y();
  (*H)(1, kTruckYaw) = c * b.x() - s * b.y();
}

void EkfEstimator::Initialize(const Frame& frame, const PlanarPose& pose) {
  x_.setZero();
  x_(kTruckX) = pose.x_m;
  x_(kTruckY) = pose.y_m;
  x_(kTruckYaw) = pose.yaw_rad;
  P_.setZero();
  P_(kTruckX, kTruckX) = P_(kTruckY, kTruckY) =
      options_.init_position_stddev_m * options_.init_position_stddev_m;
  P_(kTruckYaw, kTruckYaw) = options_.init_yaw_stddev_rad * options_.init_yaw_stddev_rad;
  if (options_.model.kind == ProcessModelKind::kUnicycle) {
    P_(kUniV, kUniV) = options_.init_speed_stddev_mps * options_.init_speed_stddev_mps;
    P_(kUniW, kUniW) = options_.init_yaw_rate_stddev_radps * options_.init_yaw_rate_stddev_radps;
  }
  state_time_s_ = frame.time_s;
  last_fused_time_s_ = frame.time_s;
  initialized_ = true;
  lost_ = false;
  consecutive_rejected_ticks_ = 0;
}

void EkfEstimator::PredictTo(double time_s) {
  StateVector next;
  StateMatrix F, Q;
  StateMatrix P = P_;
  while (time_s - state_time_s_ > kMinStepS) {
    const double dt_s = std::min(options_.max_prediction_step_s, time_s - state_time_s_);
    PredictStep(x_.data(), state_time_s_, dt_s, &next, &F, &Q);
    x_ = next;
    x_(kTruckYaw) = WrapAngleRad(x_(kTruckYaw));
    const StateMatrix FP = F * P;
    P.noalias() = FP * F.transpose();
    P += Q;
    state_time_s_ += dt_s;
  }
  P_ = P;
  if (options_.model.kind == ProcessModelKind::kTruck) {
    const double keep = std::max(options_.model.truck.throttle_delay_s(),
                                 options_.model.truck.steering_delay_s());
    controls_.DropBefore(state_time_s_ - keep - options_.max_prediction_step_s);
  }
}

int EkfEstimator::UpdateWithFrame(const Frame& frame, std::vector<bool>* used, int* seen) {
  const int num_markers = body_.num_markers();
  used->assign(num_markers, false);
  *seen = 0;
  const double r = options_.marker_noise_stddev_m * options_.marker_noise_stddev_m;
  const Eigen::Matrix2d R = r * Eigen::Matrix2d::Identity();
  const StateMatrix P0 = P_;
  accepted_.clear();
  int rejected = 0;
  Eigen::Vector2d z_pred;
  MarkerJacobian H;
  for (int i = 0; i < num_markers; ++i) {
    if (!frame.marker_world_m[i]) continue;
    ++*seen;
    ObserveMarker(x_.data(), i, &z_pred, &H);
    const Eigen::Vector2d innovation = frame.marker_world_m[i]->head<2>() - z_pred;
    const MarkerJacobian HP = H * P0;
    const Eigen::Matrix2d S = HP * H.transpose() + R;
    const double d2 = innovation.dot(S.ldlt().solve(innovation));
    if (!(d2 <= options_.gate_chi2)) {
      ++rejected;
      continue;
    }
    accepted_.push_back(i);
  }
  if (accepted_.empty()) return rejected;
  // The batch update over all accepted markers (stacked H, block-diagonal R),
  // done as one 2-row update per marker: with every H_i and predicted z_i taken
  // at the prior state x0 and the innovation of marker i corrected by the
  // updates before it (nu_i - H_i (x - x0)), the sequence equals the batch
  // Kalman update exactly (independent measurement blocks). Joseph form.
  const StateVector x0 = x_;
  StateVector x = x0;  // yaw unwrapped until the end
  StateMatrix P = P0;
  for (int i : accepted_) {
    ObserveMarker(x0.data(), i, &z_pred, &H);
    const Eigen::Vector2d innovation =
        frame.marker_world_m[i]->head<2>() - z_pred - H * (x - x0);
    const GainMatrix PHt = P * H.transpose();
    const Eigen::Matrix2d S = H * PHt + R;
    // K = P H^T S^-1, as (S^-1 (H P))^T with S and P symmetric.
    const GainMatrix K = S.ldlt().solve(PHt.transpose()).transpose();
    x += K * innovation;
    StateMatrix I_KH = -K * H;
    I_KH.diagonal().array() += 1.0;
    const StateMatrix I_KH_P = I_KH * P;
    P.noalias() = I_KH_P * I_KH.transpose();
    P.noalias() += r * K * K.transpose();  // K R K^T with R = r I
    (*used)[i] = true;
  }
  x_ = x;
  x_(kTruckYaw) = WrapAngleRad(x_(kTruckYaw));
  P_ = 0.5 * (P + P.transpose());
  return rejected;
}

Estimate EkfEstimator::MakeEstimate(double time_s, const Frame* frame,
                                    const std::vector<bool>& used) const {
  Estimate e;
  e.time_s = time_s;
  const int num_markers = body_.num_markers();
  e.marker_world_m.assign(num_markers, Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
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
  const double yaw = x_(kTruckYaw);
  e.position_world_m = Eigen::Vector3d(x_(kTruckX), x_(kTruckY), 0.0);
  e.yaw_rad = yaw;
  e.q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  double speed = 0.0;
  if (options_.model.kind == ProcessModelKind::kUnicycle) {
    speed = x_(kUniV);
  } else {
    const TruckModelOptions& truck = options_.model.truck;
    const std::optional<Controls> u =
        controls_.Delayed(state_time_s_, truck.throttle_delay_s(), truck.steering_delay_s());
    if (u) speed = truck.actuator.SpeedMps(u->u_throttle);
  }
  e.velocity_world_mps = Eigen::Vector3d(speed * std::cos(yaw), speed * std::sin(yaw), 0.0);
  e.pose_covariance = P_.topLeftCorner<3, 3>();
  e.covariance_valid = true;
  if (options_.model.kind == ProcessModelKind::kUnicycle) {
    // The whole state, for the two-filter smoother.
    e.motion = Eigen::Vector2d(x_(kUniV), x_(kUniW));
    e.state_covariance = P_.topLeftCorner<kUnicycleStateSize, kUnicycleStateSize>();
  }
  // The paper's reconstruction (eqs. 21-24): each missing marker from every
  // marker used this tick, with its known distance and direction (heading plus
  // the fixed body angle), averaged; from the predicted pose when none was used.
  const Eigen::Matrix2d R = Rotation2d(yaw);
  const PlanarPose pose{x_(kTruckX), x_(kTruckY), yaw};
  for (int j = 0; j < num_markers; ++j) {
    if (!used.empty() && used[j]) {
      e.marker_world_m[j] = *frame->marker_world_m[j];
      e.marker_source[j] = MarkerSource::kMeasured;
      continue;
    }
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int count = 0;
    for (int i = 0; i < num_markers && !used.empty(); ++i) {
      if (!used[i]) continue;
      const Eigen::Vector2d offset_body =
          (body_.marker_body_m(j) - body_.marker_body_m(i)).head<2>();  // distance d_ij at the body angle
      sum += frame->marker_world_m[i]->head<2>() + R * offset_body;
      ++count;
    }
    if (count > 0) {
      const Eigen::Vector2d xy = sum / count;
      e.marker_world_m[j] = Eigen::Vector3d(xy.x(), xy.y(), body_.marker_body_m(j).z());
    } else {
      e.marker_world_m[j] = MarkerWorldPlanar(body_, pose, j);
    }
  }
  return e;
}

void EkfEstimator::MarkSeenAsUsed(const Frame& frame) {
  used_.assign(body_.num_markers(), false);
  for (int i = 0; i < body_.num_markers(); ++i) used_[i] = frame.marker_world_m[i].has_value();
}

Estimate EkfEstimator::Update(const std::vector<Frame>& frames, double tick_time_s) {
  const auto start = std::chrono::steady_clock::now();
  for (const Frame& frame : frames) {
    CHECK_EQ(static_cast<int>(frame.marker_world_m.size()), body_.num_markers())
        << "frame " << frame.frame_index << " does not hold the body's markers";
    if (frame.controls) controls_.Add(frame.time_s, *frame.controls);
  }
  // The frames to fuse: the newest only (the paper), or all in order.
  const size_t first_fused =
      options_.newest_frame_only && !frames.empty() ? frames.size() - 1 : 0;
  used_.clear();
  const Frame* last_frame = nullptr;
  int rejected_this_tick = 0;
  for (size_t f = first_fused; f < frames.size(); ++f) {
    const Frame* frame = &frames[f];
    last_frame = frame;
    // The pose fit is needed only to (re-)initialise: computed on demand.
    PlanarPose fitted;
    int fit_state = -1;  // -1 not tried, 0 failed, 1 fitted
    const auto can_fit = [&]() {
      if (fit_state < 0) {
        std::string fit_error;
        fit_state = frame->NumSeen() >= 2 && FitPlanarPose(body_, *frame, &fitted, &fit_error);
      }
      return fit_state == 1;
    };
    if (!initialized_ || lost_) {
      if (can_fit()) {
        Initialize(*frame, fitted);
        MarkSeenAsUsed(*frame);
        continue;
      }
      if (!initialized_) continue;
    }
    if (frame->time_s > state_time_s_) PredictTo(frame->time_s);
    int seen = 0;
    const int rejected = UpdateWithFrame(*frame, &used_, &seen);
    rejected_this_tick += rejected;
    total_rejected_ += rejected;
    const bool any_used = std::find(used_.begin(), used_.end(), true) != used_.end();
    if (any_used) {
      last_fused_time_s_ = frame->time_s;
      consecutive_rejected_ticks_ = 0;
    } else if (seen >= 2 && rejected == seen) {
      if (++consecutive_rejected_ticks_ >= options_.reinit_after_rejected_ticks && can_fit()) {
        Initialize(*frame, fitted);
        MarkSeenAsUsed(*frame);
      }
    }
  }
  double estimate_time_s = last_frame != nullptr ? last_frame->time_s : tick_time_s;
  if (initialized_ && last_frame == nullptr && tick_time_s > state_time_s_) PredictTo(tick_time_s);
  if (initialized_) estimate_time_s = std::max(estimate_time_s, state_time_s_);
  Estimate e = MakeEstimate(estimate_time_s, last_frame, used_);
  if (initialized_) {
    const bool any_used = std::find(used_.begin(), used_.end(), true) != used_.end();
    e.status = InitializedStatus(any_used, estimate_time_s - last_fused_time_s_,
                                 options_.lost_timeout_s);
    if (e.status == EstimateStatus::kLost) lost_ = true;
  }
  e.markers_rejected = rejected_this_tick;
  e.solve_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
  return e;
}

}  // namespace mocap
