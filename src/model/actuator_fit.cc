#include "mocap/model/actuator_fit.h"

#include <cmath>
#include <map>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/model/control_history.h"

namespace mocap {
namespace {

// Least squares y = gain * u + offset; returns false when u does not vary.
bool FitLine(const std::vector<double>& u, const std::vector<double>& y, double min_spread,
             double* gain, double* offset, double* rms) {
  const int n = static_cast<int>(u.size());
  Eigen::MatrixXd A(n, 2);
  Eigen::VectorXd b(n);
  double u_min = u[0], u_max = u[0];
  for (int i = 0; i < n; ++i) {
    A(i, 0) = u[i];
    A(i, 1) = 1.0;
    b(i) = y[i];
    u_min = std::min(u_min, u[i]);
    u_max = std::max(u_max, u[i]);
  }
  if (u_max - u_min < min_spread) {
    *gain = 0.0;
    *offset = b.mean();
    *rms = std::sqrt((b.array() - *offset).square().mean());
    return false;
  }
  const Eigen::Vector2d x = A.colPivHouseholderQr().solve(b);
  *gain = x(0);
  *offset = x(1);
  *rms = std::sqrt((A * x - b).squaredNorm() / n);
  return true;
}

}  // namespace

TickPoseTrack FitTickPoses(const Recording& recording, const RigidBody& body, double tick_rate_hz) {
  TickPoseTrack track;
  if (recording.num_frames() == 0) return track;
  const double t0 = recording.time_s(0);
  std::map<long, std::pair<int, double>> tick_frame;  // tick -> (frame, |offset| in ticks)
  for (int f = 0; f < recording.num_frames(); ++f) {
    const std::optional<Controls> controls = recording.controls(f);
    if (controls) track.controls.Add(recording.time_s(f), *controls);
    const double ticks = (recording.time_s(f) - t0) * tick_rate_hz;
    const long k = std::lround(ticks);
    const double offset = std::abs(ticks - k);
    if (offset > 0.25) continue;
    auto it = tick_frame.find(k);
    if (it == tick_frame.end() || offset < it->second.second) tick_frame[k] = {f, offset};
  }
  for (const auto& [k, frame_offset] : tick_frame) {
    PlanarPose pose;
    std::string fit_error;
    if (FitPlanarPose(body, recording.FrameAt(frame_offset.first), &pose, &fit_error)) track.poses[k] = pose;
  }
  return track;
}

bool FitTruckActuatorModel(const Recording& recording, const RigidBody& body,
                           const ActuatorFitOptions& options, ActuatorFitResult* result,
                           std::string* error) {
  CHECK(result != nullptr && error != nullptr);
  if (!recording.has_controls()) {
    *error = "actuator fit: the recording has no u_throttle,u_steering controls";
    return false;
  }
  if (recording.num_markers() != body.num_markers()) {
    *error = "actuator fit: the recording has " + std::to_string(recording.num_markers()) +
             " markers, the body " + std::to_string(body.num_markers());
    return false;
  }
  if (!(options.tick_rate_hz > 0.0) || options.throttle_delay_ticks < 0 ||
      options.steering_delay_ticks < 0) {
    *error = "actuator fit: tick_rate_hz must be > 0 and the delays >= 0";
    return false;
  }
  if (recording.num_frames() == 0) {
    *error = "actuator fit: the recording has no frames";
    return false;
  }
  const double dt_s = 1.0 / options.tick_rate_hz;
  const double t0 = recording.time_s(0);
  const TickPoseTrack track = FitTickPoses(recording, body, options.tick_rate_hz);
  const ControlHistory& history = track.controls;
  const std::map<long, PlanarPose>& poses = track.poses;
  std::vector<double> u_throttle, u_steering, speed, yaw_rate;
  const double throttle_delay_s = options.throttle_delay_ticks * dt_s;
  const double steering_delay_s = options.steering_delay_ticks * dt_s;
  for (const auto& [k, pose] : poses) {
    auto next = poses.find(k + 1);
    if (next == poses.end()) continue;
    const double t_k = t0 + k * dt_s;
    if (t_k - throttle_delay_s < history.oldest_time_s() - ControlHistory::kTimeToleranceS ||
        t_k - steering_delay_s < history.oldest_time_s() - ControlHistory::kTimeToleranceS) {
      continue;  // the command in effect is not in the recording
    }
    const PlanarPose& p1 = next->second;
    const double dyaw = std::remainder(p1.yaw_rad - pose.yaw_rad, 2.0 * 3.14159265358979323846);
    const double mid_yaw = pose.yaw_rad + 0.5 * dyaw;
    const double along = (p1.x_m - pose.x_m) * std::cos(mid_yaw) + (p1.y_m - pose.y_m) * std::sin(mid_yaw);
    const Controls u = *history.Delayed(t_k, throttle_delay_s, steering_delay_s);
    u_throttle.push_back(u.u_throttle);
    u_steering.push_back(u.u_steering);
    speed.push_back(along / dt_s);
    yaw_rate.push_back(dyaw / dt_s);
  }
  const int samples = static_cast<int>(speed.size());
  if (samples < options.min_samples) {
    *error = "actuator fit: only " + std::to_string(samples) +
             " usable tick intervals (both ends with >= 2 markers seen and the delayed command "
             "known); need " + std::to_string(options.min_samples);
    return false;
  }
  ActuatorFitResult out;
  out.samples = samples;
  out.model.throttle_delay_ticks = options.throttle_delay_ticks;
  out.model.steering_delay_ticks = options.steering_delay_ticks;
  if (!FitLine(u_throttle, speed, options.min_command_spread, &out.model.throttle_gain_mps_per_unit,
               &out.model.throttle_offset_mps, &out.speed_rms_mps)) {
    out.throttle_gain_observable = false;
  }
  if (!out.throttle_gain_observable && !options.allow_constant_command) {
    *error = "actuator fit: u_throttle varies by less than " +
             std::to_string(options.min_command_spread) +
             " over the recording; the throttle gain h is not observable (use a calibration drive)";
    return false;
  }
  if (!FitLine(u_steering, yaw_rate, options.min_command_spread,
               &out.model.steering_gain_radps_per_unit, &out.model.steering_offset_radps,
               &out.yaw_rate_rms_radps)) {
    out.steering_gain_observable = false;
  }
  if (!out.steering_gain_observable && !options.allow_constant_command) {
    *error = "actuator fit: u_steering varies by less than " +
             std::to_string(options.min_command_spread) +
             " over the recording; the steering gain k is not observable (use a calibration drive)";
    return false;
  }
  *result = out;
  return true;
}

}  // namespace mocap
