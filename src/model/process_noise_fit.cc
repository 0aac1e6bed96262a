#include "mocap/model/process_noise_fit.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <Eigen/Dense>
#include <glog/logging.h>

#include "mocap/model/actuator_fit.h"  // FitTickPoses
#include "mocap/model/control_history.h"
#include "mocap/model/planar_kinematics.h"
#include "mocap/model/tangent_linearization.h"
#include "mocap/model/truck_model.h"

namespace mocap {
namespace {

using Linearization = TangentLinearization<TruckModel>;
using Matrix3 = Eigen::Matrix3d;

// One dead-reckoning: the error at its end and the unit-intensity covariances.
struct Sample {
  Eigen::Vector3d error;
  Matrix3 unit[3];  // speed, lateral, yaw rate
  // The fit noise of both ends: the start's carried to the end by the
  // dead-reckoning's F (F R F^T; a yaw error at the start grows into a
  // lateral one), plus the end's own R.
  Matrix3 fit_noise = Matrix3::Zero();
  int horizon = 0;
};

double NegativeLogLikelihood(const std::vector<Sample>& samples, const Eigen::Vector3d& q2) {
  double sum = 0.0;
  for (const Sample& s : samples) {
    const Matrix3 P = q2[0] * s.unit[0] + q2[1] * s.unit[1] + q2[2] * s.unit[2] + s.fit_noise;
    const Eigen::LDLT<Matrix3> ldlt(P);
    sum += ldlt.vectorD().array().log().sum() + s.error.dot(ldlt.solve(s.error));
  }
  return sum;
}

}  // namespace

bool ProcessNoiseFitOptions::IsValid(std::string* error) const {
  if (!(tick_rate_hz > 0.0) || !(start_spacing_s > 0.0) || !(marker_noise_stddev_m > 0.0)) {
    *error = "process-noise fit: tick_rate_hz, start_spacing_s and marker_noise_stddev_m must be > 0";
    return false;
  }
  if (horizons_s.empty()) {
    *error = "process-noise fit: no horizon";
    return false;
  }
  for (double h : horizons_s) {
    if (!(h * tick_rate_hz >= 0.5)) {
      *error = "process-noise fit: every horizon must be at least one tick, got " +
               std::to_string(h) + " s";
      return false;
    }
  }
  return true;
}

bool FitTruckProcessNoise(const Recording& recording, const RigidBody& body,
                          const TruckModelOptions& model, const ProcessNoiseFitOptions& options,
                          ProcessNoiseFitResult* result, std::string* error) {
  CHECK(result != nullptr && error != nullptr);
  if (!options.IsValid(error)) return false;
  if (!recording.has_controls() || recording.num_frames() == 0) {
    *error = "process-noise fit: the recording has no frames or no controls";
    return false;
  }
  if (recording.num_markers() != body.num_markers()) {
    *error = "process-noise fit: the recording and the body have different markers";
    return false;
  }
  const double dt_s = 1.0 / options.tick_rate_hz;
  const double t0 = recording.time_s(0);
  const TickPoseTrack track = FitTickPoses(recording, body, options.tick_rate_hz);
  const ControlHistory& history = track.controls;
  const std::map<long, PlanarPose>& poses = track.poses;
  // R: one pose fit's noise (position sigma / sqrt(M), yaw sigma over the
  // layout's spread about its centroid), at the start (carried by F) and the end.
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (int m = 0; m < body.num_markers(); ++m) centroid += body.marker_body_m(m).head<2>();
  centroid /= body.num_markers();
  double spread2 = 0.0;
  for (int m = 0; m < body.num_markers(); ++m) {
    spread2 += (body.marker_body_m(m).head<2>() - centroid).squaredNorm();
  }
  const double sigma2 = options.marker_noise_stddev_m * options.marker_noise_stddev_m;
  const Matrix3 R =
      Eigen::Vector3d(sigma2 / body.num_markers(), sigma2 / body.num_markers(), sigma2 / spread2).asDiagonal();

  std::vector<int> horizon_ticks;
  for (double h : options.horizons_s) horizon_ticks.push_back(static_cast<int>(std::lround(h * options.tick_rate_hz)));
  const int longest = *std::max_element(horizon_ticks.begin(), horizon_ticks.end());
  const long spacing = std::max(1L, std::lround(options.start_spacing_s * options.tick_rate_hz));
  TruckModelOptions unit[3] = {model, model, model};
  for (TruckModelOptions& u : unit) {
    u.speed_noise_m_per_sqrt_s = u.lateral_noise_m_per_sqrt_s = u.yaw_rate_noise_rad_per_sqrt_s = 0.0;
  }
  unit[0].speed_noise_m_per_sqrt_s = 1.0;
  unit[1].lateral_noise_m_per_sqrt_s = 1.0;
  unit[2].yaw_rate_noise_rad_per_sqrt_s = 1.0;
  double actuator[kActuatorParamSize];
  TruckModel::InitialParams(model, actuator);
  std::vector<Sample> samples;
  for (const auto& [k0, start] : poses) {
    if (k0 % spacing != 0) continue;
    const double start_time_s = t0 + k0 * dt_s;
    if (start_time_s - TruckModel::ControlHorizonS(model) < history.oldest_time_s()) continue;
    double x[3] = {start.x_m, start.y_m, start.yaw_rad};
    Matrix3 P[3] = {Matrix3::Zero(), Matrix3::Zero(), Matrix3::Zero()};
    Matrix3 start_noise = R;
    for (int n = 1; n <= longest; ++n) {
      const TruckModel::StepInput input = TruckModel::InputAt(history, model, t0 + (k0 + n - 1) * dt_s);
      double next[3];
      Linearization::TangentMatrix F, Q[3];
      for (int c = 0; c < 3; ++c) Linearization::Step(x, actuator, input, unit[c], dt_s, next, &F, &Q[c]);
      for (int c = 0; c < 3; ++c) P[c] = F * P[c] * F.transpose() + Q[c];
      start_noise = F * start_noise * F.transpose();
      std::copy(next, next + 3, x);
      const auto h = std::find(horizon_ticks.begin(), horizon_ticks.end(), n);
      if (h == horizon_ticks.end()) continue;
      const auto end = poses.find(k0 + n);
      if (end == poses.end()) continue;
      Sample s;
      s.error = Eigen::Vector3d(x[0] - end->second.x_m, x[1] - end->second.y_m,
                                WrapAngleRad(x[2] - end->second.yaw_rad));
      for (int c = 0; c < 3; ++c) s.unit[c] = P[c];
      s.fit_noise = start_noise + R;
      s.horizon = static_cast<int>(h - horizon_ticks.begin());
      samples.push_back(s);
    }
  }
  if (static_cast<int>(samples.size()) < options.min_samples) {
    *error = "process-noise fit: only " + std::to_string(samples.size()) +
             " dead-reckoning samples (need " + std::to_string(options.min_samples) + ")";
    return false;
  }
  // Coordinate descent on log q^2 with shrinking steps (the likelihood is
  // smooth and unimodal in each coordinate for this problem size).
  const Eigen::Vector3d model_q(model.speed_noise_m_per_sqrt_s, model.lateral_noise_m_per_sqrt_s,
                                model.yaw_rate_noise_rad_per_sqrt_s);
  Eigen::Vector3d log_q2 = model_q.cwiseMax(1e-6).array().square().log();
  auto cost = [&](const Eigen::Vector3d& l) {
    return NegativeLogLikelihood(samples, l.array().exp().matrix());
  };
  double best = cost(log_q2);
  for (double step = 2.0; options.fit && step > 1e-3; step *= 0.5) {
    bool improved = true;
    while (improved) {
      improved = false;
      for (int c = 0; c < 3; ++c) {
        for (double sign : {1.0, -1.0}) {
          Eigen::Vector3d trial = log_q2;
          trial[c] += sign * step;
          if (trial[c] < std::log(1e-12)) continue;
          const double value = cost(trial);
          if (value < best) {
            best = value;
            log_q2 = trial;
            improved = true;
          }
        }
      }
    }
  }
  const Eigen::Vector3d q2 =
      options.fit ? Eigen::Vector3d(log_q2.array().exp()) : Eigen::Vector3d(model_q.array().square());
  *result = ProcessNoiseFitResult();
  result->speed_noise_m_per_sqrt_s = std::sqrt(q2[0]);
  result->lateral_noise_m_per_sqrt_s = std::sqrt(q2[1]);
  result->yaw_rate_noise_rad_per_sqrt_s = std::sqrt(q2[2]);
  result->samples = static_cast<int>(samples.size());
  result->horizon_samples.assign(horizon_ticks.size(), 0);
  result->horizon_mean_nees.assign(horizon_ticks.size(), 0.0);
  for (const Sample& s : samples) {
    const Matrix3 P = q2[0] * s.unit[0] + q2[1] * s.unit[1] + q2[2] * s.unit[2] + s.fit_noise;
    result->horizon_mean_nees[s.horizon] += s.error.dot(P.ldlt().solve(s.error));
    ++result->horizon_samples[s.horizon];
  }
  for (size_t h = 0; h < horizon_ticks.size(); ++h) {
    if (result->horizon_samples[h] > 0) result->horizon_mean_nees[h] /= result->horizon_samples[h];
  }
  return true;
}

}  // namespace mocap
