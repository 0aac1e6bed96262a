#include "mocap/model/constant_acceleration_3d.h"

#include <glog/logging.h>

#include "mocap/core/math.h"

namespace mocap {

bool ConstantAcceleration3dOptions::IsValid(std::string* error) const {
  if (!Positive(linear_jerk_noise_mps3_sqrt_s)) {
    *error = "constant_acceleration_3d: linear_jerk_noise_mps3_sqrt_s must be > 0, got " +
             std::to_string(linear_jerk_noise_mps3_sqrt_s);
    return false;
  }
  if (!Positive(angular_jerk_noise_radps3_sqrt_s)) {
    *error = "constant_acceleration_3d: angular_jerk_noise_radps3_sqrt_s must be > 0, got " +
             std::to_string(angular_jerk_noise_radps3_sqrt_s);
    return false;
  }
  return true;
}

Eigen::Matrix3d TriplyIntegratedWhiteNoiseCovariance(double density, double dt_s) {
  const double dt2 = dt_s * dt_s;
  const double dt3 = dt2 * dt_s;
  Eigen::Matrix3d covariance;
  covariance << dt3 * dt2 / 20.0, dt2 * dt2 / 8.0, dt3 / 6.0,  //
      dt2 * dt2 / 8.0, dt3 / 3.0, dt2 / 2.0,                   //
      dt3 / 6.0, dt2 / 2.0, dt_s;
  return density * covariance;
}

Eigen::Matrix<double, kCaTangentSize, kCaTangentSize> ConstantAcceleration3dProcessNoise(
    const ConstantAcceleration3dOptions& options, double dt_s) {
  CHECK_GE(dt_s, 0.0);
  const double q_linear = options.linear_jerk_noise_mps3_sqrt_s * options.linear_jerk_noise_mps3_sqrt_s;
  const double q_angular =
      options.angular_jerk_noise_radps3_sqrt_s * options.angular_jerk_noise_radps3_sqrt_s;
  const Eigen::Matrix3d linear = TriplyIntegratedWhiteNoiseCovariance(q_linear, dt_s);
  const Eigen::Matrix3d angular = TriplyIntegratedWhiteNoiseCovariance(q_angular, dt_s);
  const int linear_blocks[3] = {kCaPosition, kCaVelocity, kCaAcceleration};
  const int angular_blocks[3] = {kCaRotation, kCaAngularVelocity, kCaAngularAcceleration};
  Eigen::Matrix<double, kCaTangentSize, kCaTangentSize> Q;
  Q.setZero();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      Q.block<3, 3>(linear_blocks[r], linear_blocks[c]) = linear(r, c) * Eigen::Matrix3d::Identity();
      Q.block<3, 3>(angular_blocks[r], angular_blocks[c]) =
          angular(r, c) * Eigen::Matrix3d::Identity();
    }
  }
  return Q;
}

}  // namespace mocap
