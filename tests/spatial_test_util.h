// Helpers of the spatial factor tests: the states of ConstantVelocity3dModel
// built from Eigen types, rotations at the singular points, and rotation
// vectors computed with Eigen::AngleAxisd (independently of the QuaternionExp
// and QuaternionLog under test).
#pragma once

#include <functional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/math.h"
#include "mocap/model/constant_velocity_3d_model.h"

namespace mocap {
namespace testing_util {

using Cv3dState = Eigen::Matrix<double, ConstantVelocity3dModel::kStateSize, 1>;
using Cv3dTangent = Eigen::Matrix<double, ConstantVelocity3dModel::kTangentSize, 1>;

// Exp by Eigen::AngleAxisd: rotation vector (rad) -> unit quaternion.
inline Eigen::Quaterniond ExpByAngleAxis(const Eigen::Vector3d& rotation_vector_rad) {
  const double angle_rad = rotation_vector_rad.norm();
  if (angle_rad == 0.0) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle_rad, rotation_vector_rad / angle_rad));
}

// Log by Eigen::AngleAxisd: the shorter rotation (angle in [0, pi]).
inline Eigen::Vector3d LogByAngleAxis(const Eigen::Quaterniond& q) {
  const Eigen::AngleAxisd angle_axis(q);
  return angle_axis.angle() * angle_axis.axis();
}

// The 13-parameter state (p, q(x, y, z, w), v, w) of ConstantVelocity3dModel.
inline Cv3dState MakeCv3dState(const Eigen::Vector3d& position_world_m,
                               const Eigen::Quaterniond& q_world_body,
                               const Eigen::Vector3d& velocity_world_mps,
                               const Eigen::Vector3d& angular_velocity_body_radps) {
  Cv3dState x;
  x.segment<3>(ConstantVelocity3dModel::kP) = position_world_m;
  x.segment<4>(ConstantVelocity3dModel::kQ) = q_world_body.coeffs();
  x.segment<3>(ConstantVelocity3dModel::kV) = velocity_world_mps;
  x.segment<3>(ConstantVelocity3dModel::kW) = angular_velocity_body_radps;
  return x;
}

inline Eigen::Quaterniond QuaternionOf(const Cv3dState& x) {
  const Eigen::Vector4d c = x.segment<4>(ConstantVelocity3dModel::kQ);
  return Eigen::Quaterniond(c[3], c[0], c[1], c[2]);
}

// Rotations at the singular points: identity, tiny, generic, near pi (about
// an axis and about a diagonal), and a quaternion stored with w < 0 (the same
// rotation as -q).
inline std::vector<Eigen::Quaterniond> TestRotations() {
  Eigen::Quaterniond negative = ExpByAngleAxis(Eigen::Vector3d(0.2, 0.1, -0.5));
  negative.coeffs() = -negative.coeffs();
  return {Eigen::Quaterniond::Identity(),
          ExpByAngleAxis(Eigen::Vector3d(1e-9, -1e-9, 2e-9)),
          ExpByAngleAxis(Eigen::Vector3d(0.4, -0.9, 0.3)),
          ExpByAngleAxis(Eigen::Vector3d(0.0, kPi - 1e-6, 0.0)),
          ExpByAngleAxis(Eigen::Vector3d(1.0, 1.0, 0.0).normalized() * (kPi - 1e-3)),
          negative};
}

// Central-difference Jacobian (row-major rows x cols) of f: R^cols -> R^rows at x.
inline Eigen::MatrixXd NumericJacobian(
    const std::function<void(const double* in, double* out)>& f, const Eigen::VectorXd& x,
    int rows, double step = 1e-6) {
  Eigen::MatrixXd jacobian(rows, x.size());
  Eigen::VectorXd plus(rows), minus(rows);
  for (int c = 0; c < x.size(); ++c) {
    Eigen::VectorXd xp = x, xm = x;
    xp[c] += step;
    xm[c] -= step;
    f(xp.data(), plus.data());
    f(xm.data(), minus.data());
    jacobian.col(c) = (plus - minus) / (2.0 * step);
  }
  return jacobian;
}

}  // namespace testing_util
}  // namespace mocap
