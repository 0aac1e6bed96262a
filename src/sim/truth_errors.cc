#include "mocap/sim/truth_errors.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "mocap/model/planar_kinematics.h"

namespace mocap {

int TruthFrameAt(const TruckSimulation& simulation, double time_s) {
  const Recording& r = simulation.markers;
  if (r.num_frames() == 0) return -1;
  const long f = std::lround((time_s - r.time_s(0)) * r.rate_hz());
  if (f < 0 || f >= r.num_frames() || std::abs(r.time_s(f) - time_s) > 0.25 / r.rate_hz()) return -1;
  return static_cast<int>(f);
}

PoseErrorStats ComputePoseErrors(const TruckSimulation& simulation, const std::vector<Estimate>& estimates,
                                 bool only_predicted_ticks) {
  PoseErrorStats s;
  int nees_ticks = 0;
  for (const Estimate& e : estimates) {
    if (!HasPose(e.status)) continue;
    const int f = TruthFrameAt(simulation, e.time_s);
    if (f < 0) continue;
    const bool any_predicted =
        std::find(e.marker_source.begin(), e.marker_source.end(), MarkerSource::kPredicted) !=
        e.marker_source.end();
    if (only_predicted_ticks && !any_predicted) continue;
    const PlanarPose& truth = simulation.T_world_body[f];
    const Eigen::Vector3d error(e.position_world_m.x() - truth.x_m, e.position_world_m.y() - truth.y_m,
                                WrapAngleRad(e.yaw_rad - truth.yaw_rad));
    ++s.ticks;
    s.mean_error_x_m += error(0);
    s.mean_error_y_m += error(1);
    s.mean_error_yaw_rad += error(2);
    s.mean_abs_error_x_m += std::abs(error(0));
    s.mean_abs_error_y_m += std::abs(error(1));
    s.mean_abs_error_yaw_rad += std::abs(error(2));
    s.max_position_error_m = std::max(s.max_position_error_m, error.head<2>().norm());
    if (e.covariance_valid && e.pose_covariance.rows() == 3) {
      s.mean_nees += error.dot(e.pose_covariance.ldlt().solve(error));
      ++nees_ticks;
    }
    for (size_t m = 0; m < e.marker_source.size(); ++m) {
      if (e.marker_source[m] != MarkerSource::kPredicted) continue;
      const double d = (e.marker_world_m[m].head<2>() - simulation.marker_world_true_m[f][m].head<2>()).norm();
      ++s.predicted_markers;
      s.mean_predicted_marker_error_m += d;
      s.max_predicted_marker_error_m = std::max(s.max_predicted_marker_error_m, d);
    }
  }
  if (s.ticks > 0) {
    s.mean_error_x_m /= s.ticks;
    s.mean_error_y_m /= s.ticks;
    s.mean_error_yaw_rad /= s.ticks;
    s.mean_abs_error_x_m /= s.ticks;
    s.mean_abs_error_y_m /= s.ticks;
    s.mean_abs_error_yaw_rad /= s.ticks;
  }
  if (nees_ticks > 0) s.mean_nees /= nees_ticks;
  if (s.predicted_markers > 0) s.mean_predicted_marker_error_m /= s.predicted_markers;
  return s;
}

}  // namespace mocap
