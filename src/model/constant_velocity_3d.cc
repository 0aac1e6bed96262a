#include "mocap/model/constant_velocity_3d.h"

#include <glog/logging.h>

namespace mocap {
namespace {
bool PositiveFinite(double value) { return std::isfinite(value) && value > 0.0; }
}  // namespace

bool ConstantVelocity3dOptions::IsValid(std::string* error) const {
  if (!PositiveFinite(linear_acceleration_noise_mps2_sqrt_s)) {
    *error = "constant_velocity_3d: linear_acceleration_noise_mps2_sqrt_s must be > 0, got " +
             std::to_string(linear_acceleration_noise_mps2_sqrt_s);
    return false;
  }
  if (!PositiveFinite(angular_acceleration_noise_radps2_sqrt_s)) {
    *error = "constant_velocity_3d: angular_acceleration_noise_radps2_sqrt_s must be > 0, got " +
             std::to_string(angular_acceleration_noise_radps2_sqrt_s);
    return false;
  }
  return true;
}

SpatialState ConstantVelocity3dPredict(const SpatialState& state, double dt_s) {
  SpatialState next;
  ConstantVelocity3dStep(state.position_world_m.data(), state.q_world_body.coeffs().data(),
                         state.velocity_world_mps.data(), state.angular_velocity_body_radps.data(),
                         dt_s, next.position_world_m.data(), next.q_world_body.coeffs().data(),
                         next.velocity_world_mps.data(), next.angular_velocity_body_radps.data());
  next.q_world_body.normalize();
  return next;
}

Eigen::Matrix3d RightJacobianSo3(const Eigen::Vector3d& phi_rad) {
  const double angle = phi_rad.norm();
  const Eigen::Matrix3d K = SkewSymmetric(phi_rad);
  if (angle < 1e-6) return Eigen::Matrix3d::Identity() - 0.5 * K + K * K / 6.0;
  const double a2 = angle * angle;
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(angle)) / a2 * K +
         (angle - std::sin(angle)) / (a2 * angle) * K * K;
}

ErrorStateMatrix ConstantVelocity3dTransition(const SpatialState& state, double dt_s) {
  ErrorStateMatrix F = ErrorStateMatrix::Identity();
  const Eigen::Vector3d phi = state.angular_velocity_body_radps * dt_s;
  F.block<3, 3>(kErrPosition, kErrVelocity) = dt_s * Eigen::Matrix3d::Identity();
  F.block<3, 3>(kErrRotation, kErrRotation) = QuaternionExp(phi).toRotationMatrix().transpose();
  F.block<3, 3>(kErrRotation, kErrAngularVelocity) = dt_s * RightJacobianSo3(phi);
  return F;
}

Eigen::Matrix<double, 6, 6> IntegratedRandomWalkCovariance(double density, double dt_s) {
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const double dt2 = dt_s * dt_s, dt3 = dt2 * dt_s;
  Eigen::Matrix<double, 6, 6> Q;
  Q << density * dt3 / 3.0 * I, density * dt2 / 2.0 * I, density * dt2 / 2.0 * I,
      density * dt_s * I;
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

SpatialState BoxPlus(const SpatialState& state, const ErrorStateVector& delta) {
  SpatialState out;
  out.position_world_m = state.position_world_m + delta.segment<3>(kErrPosition);
  const Eigen::Vector3d dtheta = delta.segment<3>(kErrRotation);
  out.q_world_body = (state.q_world_body * QuaternionExp(dtheta)).normalized();
  out.velocity_world_mps = state.velocity_world_mps + delta.segment<3>(kErrVelocity);
  out.angular_velocity_body_radps =
      state.angular_velocity_body_radps + delta.segment<3>(kErrAngularVelocity);
  return out;
}

ErrorStateVector BoxMinus(const SpatialState& b, const SpatialState& a) {
  ErrorStateVector delta;
  delta.segment<3>(kErrPosition) = b.position_world_m - a.position_world_m;
  delta.segment<3>(kErrRotation) = QuaternionLog(Eigen::Quaterniond(a.q_world_body.conjugate() * b.q_world_body));
  delta.segment<3>(kErrVelocity) = b.velocity_world_mps - a.velocity_world_mps;
  delta.segment<3>(kErrAngularVelocity) =
      b.angular_velocity_body_radps - a.angular_velocity_body_radps;
  return delta;
}

}  // namespace mocap
