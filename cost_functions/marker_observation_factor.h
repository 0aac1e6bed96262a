// Marker observation factor: one marker of the body seen at tick k.
//
//   r = S_z [ R(yaw_k) marker_body_i + p_k - marker_world_i ]     (2 residuals)
//
// Frames: marker_body_i is the marker in the body frame (origin the body
// point P, x axis the heading), p_k = (x_k, y_k) and yaw_k place the body in
// the world frame, marker_world_i is the measured marker in the world frame
// (its x and y; planar bodies ignore z). Parameter blocks, in this order:
//   pose_k         [3] (x_m, y_m, yaw_rad), or the unicycle state [5]
//                  (x_m, y_m, yaw_rad, v_mps, w_radps) of which v and w are unused,
//   marker_body_i  [2] (x_m, y_m) in the body frame (the layout block of marker i).
// S_z is the square-root information of the measurement (metres^-1). The
// robust loss (Huber or Cauchy, its scale in metres divided by the
// measurement stddev) is given to Problem::AddResidualBlock, not applied here.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <glog/logging.h>

namespace mocap {

class MarkerObservationFactor {
 public:
  MarkerObservationFactor(const Eigen::Vector2d& marker_world_m,
                          const Eigen::Matrix2d& sqrt_information)
      : marker_world_m_(marker_world_m), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const pose, const T* const marker_body_m, T* residuals_ptr) const {
    using std::cos;
    using std::sin;
    const T c = cos(pose[2]);
    const T s = sin(pose[2]);
    Eigen::Matrix<T, 2, 1> error;
    error[0] = c * marker_body_m[0] - s * marker_body_m[1] + pose[0] - T(marker_world_m_[0]);
    error[1] = s * marker_body_m[0] + c * marker_body_m[1] + pose[1] - T(marker_world_m_[1]);
    Eigen::Map<Eigen::Matrix<T, 2, 1>> residuals(residuals_ptr);
    residuals = sqrt_information_.template cast<T>() * error;
    return true;
  }

  // state_size: 3 (truck pose) or 5 (unicycle state); the block sizes must
  // match those of the problem's state blocks.
  static ceres::CostFunction* Create(const Eigen::Vector2d& marker_world_m,
                                     const Eigen::Matrix2d& sqrt_information,
                                     int state_size = 3) {
    CHECK(state_size == 3 || state_size == 5) << "state size " << state_size;
    if (state_size == 5) {
      return new ceres::AutoDiffCostFunction<MarkerObservationFactor,
                                             2 /* marker error in world (x, y), whitened */,
                                             5 /* state (x m, y m, yaw rad, v m/s, w rad/s) */,
                                             2 /* marker in body frame (x m, y m) */>(
          new MarkerObservationFactor(marker_world_m, sqrt_information));
    }
    return new ceres::AutoDiffCostFunction<MarkerObservationFactor,
                                           2 /* marker error in world (x, y), whitened */,
                                           3 /* pose (x m, y m, yaw rad) */,
                                           2 /* marker in body frame (x m, y m) */>(
        new MarkerObservationFactor(marker_world_m, sqrt_information));
  }

 private:
  const Eigen::Vector2d marker_world_m_;
  const Eigen::Matrix2d sqrt_information_;
};

}  // namespace mocap
