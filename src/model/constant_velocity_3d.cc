#include "mocap/model/constant_velocity_3d.h"

#include <glog/logging.h>

#include "mocap/core/math.h"

namespace mocap {

bool ConstantVelocity3dOptions::IsValid(std::string* error) const {
  if (!Positive(linear_acceleration_noise_mps2_sqrt_s)) {
    *error = "constant_velocity_3d: linear_acceleration_noise_mps2_sqrt_s must be > 0, got " +
             std::to_string(linear_acceleration_noise_mps2_sqrt_s);
    return false;
  }
  if (!Positive(angular_acceleration_noise_radps2_sqrt_s)) {
    *error = "constant_velocity_3d: angular_acceleration_noise_radps2_sqrt_s must be > 0, got " +
             std::to_string(angular_acceleration_noise_radps2_sqrt_s);
    return false;
  }
  return true;
}

Eigen::Matrix<double, 6, 6> IntegratedRandomWalkCovariance(double density, double dt_s) {
  const Eigen::Matrix2d pair = IntegratedRandomWalk(density, dt_s);
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 6, 6> Q;
  Q << pair(0, 0) * I, pair(0, 1) * I, pair(1, 0) * I, pair(1, 1) * I;
  return Q;
}

ErrorStateMatrix ConstantVelocity3dProcessNoise(const ConstantVelocity3dOptions& options,
                                                double dt_s) {
  CHECK_GE(dt_s, 0.0);
  const double qa = options.linear_acceleration_noise_mps2_sqrt_s *
                    options.linear_acceleration_noise_mps2_sqrt_s;
  const double qw = options.angular_acceleration_noise_radps2_sqrt_s *
                    options.angular_acceleration_noise_radps2_sqrt_s;
  const Eigen::Matrix<double, 6, 6> linear = IntegratedRandomWalkCovariance(qa, dt_s);
  const Eigen::Matrix<double, 6, 6> angular = IntegratedRandomWalkCovariance(qw, dt_s);
  ErrorStateMatrix Q = ErrorStateMatrix::Zero();
  Q.block<3, 3>(kErrPosition, kErrPosition) = linear.topLeftCorner<3, 3>();
  Q.block<3, 3>(kErrPosition, kErrVelocity) = linear.topRightCorner<3, 3>();
  Q.block<3, 3>(kErrVelocity, kErrPosition) = linear.bottomLeftCorner<3, 3>();
  Q.block<3, 3>(kErrVelocity, kErrVelocity) = linear.bottomRightCorner<3, 3>();
  Q.block<3, 3>(kErrRotation, kErrRotation) = angular.topLeftCorner<3, 3>();
  Q.block<3, 3>(kErrRotation, kErrAngularVelocity) = angular.topRightCorner<3, 3>();
  Q.block<3, 3>(kErrAngularVelocity, kErrRotation) = angular.bottomLeftCorner<3, 3>();
  Q.block<3, 3>(kErrAngularVelocity, kErrAngularVelocity) = angular.bottomRightCorner<3, 3>();
  return Q;
}

}  // namespace mocap
