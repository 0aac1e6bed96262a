// Small numeric helpers shared by every layer: one definition each.
#pragma once

#include <cmath>
#include <initializer_list>
#include <string>
#include <utility>

#include <Eigen/Core>

namespace mocap {

constexpr double kPi = 3.14159265358979323846;

// True for a finite value above zero (option checks: standard deviations, budgets).
inline bool Positive(double value) { return std::isfinite(value) && value > 0.0; }

// Checks that every named value is Positive; false with *error =
// "<prefix><name> must be > 0, got <value>" for the first that is not (option
// checks: one loop for every options struct).
inline bool CheckAllPositive(std::initializer_list<std::pair<const char*, double>> named_values,
                             const char* prefix, std::string* error) {
  for (const auto& [name, value] : named_values) {
    if (!Positive(value)) {
      *error = std::string(prefix) + name + " must be > 0, got " + std::to_string(value);
      return false;
    }
  }
  return true;
}

// The planar rotation by yaw_rad (counter-clockwise about z).
inline Eigen::Matrix2d Rotation2d(double yaw_rad) {
  const double c = std::cos(yaw_rad);
  const double s = std::sin(yaw_rad);
  Eigen::Matrix2d rotation;
  rotation << c, -s, s, c;
  return rotation;
}

// Covariance of (integral, rate) over dt_s of a rate driven by a white noise of
// the given density (variance per second): density [dt^3/3, dt^2/2; dt^2/2, dt]
// (white-noise accelerations: the position and velocity error of a step).
inline Eigen::Matrix2d IntegratedRandomWalk(double density, double dt_s) {
  const double dt2_s2 = dt_s * dt_s;
  Eigen::Matrix2d covariance;
  covariance << density * dt2_s2 * dt_s / 3.0, density * dt2_s2 / 2.0, density * dt2_s2 / 2.0,
      density * dt_s;
  return covariance;
}

// Scalar part of a double or a ceres::Jet (for branch decisions inside
// templated residuals that must not change derivatives).
inline double ScalarPart(double value) { return value; }
template <typename JetT>
double ScalarPart(const JetT& jet) {
  return ScalarPart(jet.a);
}

// Wraps an angle difference to [-pi, pi) by subtracting a constant multiple of
// 2 pi: the derivative stays exactly 1 (no atan2 on Jets).
template <typename T>
T WrapAngleDiff(const T& angle_rad) {
  const double turns = std::floor((ScalarPart(angle_rad) + kPi) / (2.0 * kPi));
  return angle_rad - T(2.0 * kPi * turns);
}

}  // namespace mocap
