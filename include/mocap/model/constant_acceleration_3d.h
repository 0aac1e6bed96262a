// The `constant_acceleration_3d` process model of a spatial rigid body: white
// noise on the jerk, where constant_velocity_3d puts it on the acceleration.
// ConstantAcceleration3dModel (constant_acceleration_3d_model.h) gives it to
// every estimator.
//
// State: the pose and velocities of constant_velocity_3d.h, and the linear
// acceleration a (world frame, m/s^2) and angular acceleration alpha (body
// frame, rad/s^2).
//
// Continuous model: dp/dt = v, dq/dt = 1/2 q (x) [0, w], dv/dt = a,
// dw/dt = alpha, da/dt = j, dalpha/dt = j_alpha, with j (world) and j_alpha
// (body) white noises of densities q_j = linear_jerk_noise^2 and
// q_j_alpha = angular_jerk_noise^2.
//
// Discrete mean step over dt:
//   p' = p + v dt + a dt^2 / 2,   q' = q (x) Exp(w dt + alpha dt^2 / 2),
//   v' = v + a dt,  w' = w + alpha dt,  a' = a,  alpha' = alpha
// (the rotation is exact where w and alpha are parallel; otherwise it misses a
// term of order dt^3 |w x alpha| / 12, which the noise covers at
// motion-capture rates).
//
// Process noise of a step (per axis, the triply integrated white noise):
//   Q[p,v,a]         = q_j       [dt^5/20, dt^4/8, dt^3/6;
//                                  dt^4/8,  dt^3/3, dt^2/2;
//                                  dt^3/6,  dt^2/2, dt    ] (x) I3
//   Q[theta,w,alpha] = q_j_alpha (the same)
// (the rotation of the noise over one short step is neglected, as in
// constant_velocity_3d.h).
//
// Where it helps: a gap bridged by the prior alone (every marker hidden) is
// filled with the quintic that the jerk prior's posterior mean is, rather than
// the cubic of the acceleration prior (a cubic spline's shape), which
// follows a body whose acceleration changes through the gap
// (docs/formulation_batch.md, "All markers hidden: the motion prior").
#pragma once

#include <string>

#include <Eigen/Core>

namespace mocap {

struct ConstantAcceleration3dOptions {
  // Densities of the white linear (world frame) and angular (body frame)
  // jerks: over dt the acceleration variance grows by noise^2 * dt. Units
  // m/s^3 * sqrt(s) and rad/s^3 * sqrt(s). The defaults let the acceleration
  // of a moving limb or head change by about 15 m/s^2 in 0.1 s (one sigma);
  // the batch re-estimates them from the seen frames.
  double linear_jerk_noise_mps3_sqrt_s = 50.0;
  double angular_jerk_noise_radps3_sqrt_s = 100.0;

  bool IsValid(std::string* error) const;
};

// Tangent offsets (18): dp, dtheta, dv, dw, da, dalpha.
enum ConstantAcceleration3dTangentIndex : int {
  kCaPosition = 0,
  kCaRotation = 3,
  kCaVelocity = 6,
  kCaAngularVelocity = 9,
  kCaAcceleration = 12,
  kCaAngularAcceleration = 15,
  kCaTangentSize = 18,
};

// The covariance of the triply integrated white noise (integral of the
// integral, integral, rate) over dt for a density q (3 x 3, the matrix above).
Eigen::Matrix3d TriplyIntegratedWhiteNoiseCovariance(double density, double dt_s);

// Process noise Q (18 x 18) of a step of dt_s, tangent order.
Eigen::Matrix<double, kCaTangentSize, kCaTangentSize> ConstantAcceleration3dProcessNoise(
    const ConstantAcceleration3dOptions& options, double dt_s);

}  // namespace mocap
