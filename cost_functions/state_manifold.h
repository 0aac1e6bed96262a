// The manifold of one state of a model (mocap/model/state_model.h) as a
// ceres::Manifold: Plus and Minus are the model's, so the solver, the
// marginalization prior and the covariance share one tangent convention.
//
// Jacobians: a model whose chart is Euclidean (kEuclideanChart: the planar
// states, whose only non-Euclidean entry is an angle wrapped by a constant
// multiple of 2 pi) has identity Plus and Minus Jacobians; the others are
// differentiated with Jets at delta = 0 (PlusJacobian, unless the model gives it:
// kAnalyticJacobians; TangentLinearization::PlusJacobian) and y = x (MinusJacobian).
#pragma once

#include <algorithm>

#include <ceres/jet.h>
#include <ceres/manifold.h>
#include <Eigen/Core>

#include "mocap/model/tangent_linearization.h"

namespace mocap {

template <class Model>
class StateManifold : public ceres::Manifold {
 public:
  static constexpr int kAmbient = Model::kStateSize;
  static constexpr int kTangent = Model::kTangentSize;

  int AmbientSize() const override { return kAmbient; }
  int TangentSize() const override { return kTangent; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    Model::Plus(x, delta, x_plus_delta);
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    Model::Minus(y, x, y_minus_x);
    return true;
  }
  // Row-major kAmbient x kTangent.
  bool PlusJacobian(const double* x, double* jacobian) const override {
    TangentLinearization<Model>::PlusJacobian(x, jacobian);
    return true;
  }
  // Row-major kTangent x kAmbient: d Minus(y, x) / dy at y = x.
  bool MinusJacobian(const double* x, double* jacobian) const override {
    if constexpr (Model::kEuclideanChart) {
      SetIdentity(jacobian);
      return true;
    } else {
      MinusJacobianAt(x, x, jacobian);
      return true;
    }
  }

  // d Minus(y, x0) / dy (row-major kTangent x kAmbient) at any y, and the value.
  static void MinusJacobianAt(const double* y, const double* x0, double* jacobian,
                              double* y_minus_x0 = nullptr) {
    using Jet = ceres::Jet<double, kAmbient>;
    Jet y_jet[kAmbient], x0_jet[kAmbient], out[kTangent];
    for (int i = 0; i < kAmbient; ++i) {
      y_jet[i] = Jet(y[i], i);
      x0_jet[i] = Jet(x0[i]);
    }
    Model::Minus(y_jet, x0_jet, out);
    for (int r = 0; r < kTangent; ++r) {
      if (y_minus_x0 != nullptr) y_minus_x0[r] = out[r].a;
      for (int c = 0; c < kAmbient; ++c) jacobian[r * kAmbient + c] = out[r].v[c];
    }
  }

 private:
  static void SetIdentity(double* matrix) {
    static_assert(kAmbient == kTangent, "a Euclidean chart has equal sizes");
    std::fill(matrix, matrix + kAmbient * kTangent, 0.0);
    for (int i = 0; i < kAmbient; ++i) matrix[i * kTangent + i] = 1.0;
  }
};

}  // namespace mocap
