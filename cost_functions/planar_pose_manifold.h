// The manifold of a planar state whose element 2 is a heading angle (yaw_rad):
// R^2 x SO(2) (x R^k for extra Euclidean elements such as the unicycle's v, w).
//
//   Plus(x, delta)  = x + delta, with the yaw wrapped to [-pi, pi)
//   Minus(y, x)     = y - x,     with the yaw difference wrapped to [-pi, pi)
// Both Jacobians are the identity (the yaw chart is the angle itself), so a
// Jacobian with respect to the ambient coordinates is also the tangent one.
// Used by the window's state blocks, the gradient checks and the
// marginalization prior's "x [-] x0".
#pragma once

#include <algorithm>

#include <ceres/manifold.h>

#include "cost_functions/whitening.h"

namespace mocap {

class PlanarStateManifold : public ceres::Manifold {
 public:
  static constexpr int kYawIndex = 2;
  // size: 3 for (x_m, y_m, yaw_rad), 5 for the unicycle (x, y, yaw, v_mps, w_radps).
  explicit PlanarStateManifold(int size) : size_(size) { CHECK_GT(size_, kYawIndex); }

  int AmbientSize() const override { return size_; }
  int TangentSize() const override { return size_; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    for (int i = 0; i < size_; ++i) x_plus_delta[i] = x[i] + delta[i];
    x_plus_delta[kYawIndex] = WrapAngleDiff(x_plus_delta[kYawIndex]);
    return true;
  }
  bool PlusJacobian(const double* x, double* jacobian) const override {
    SetIdentity(jacobian);
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    for (int i = 0; i < size_; ++i) y_minus_x[i] = y[i] - x[i];
    y_minus_x[kYawIndex] = WrapAngleDiff(y_minus_x[kYawIndex]);
    return true;
  }
  bool MinusJacobian(const double* x, double* jacobian) const override {
    SetIdentity(jacobian);
    return true;
  }

 private:
  void SetIdentity(double* matrix) const {
    std::fill(matrix, matrix + size_ * size_, 0.0);
    for (int i = 0; i < size_; ++i) matrix[i * size_ + i] = 1.0;
  }

  int size_;
};

}  // namespace mocap
