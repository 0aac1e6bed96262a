// A state model's maps linearised on its tangent (state_model.h): what a
// filter needs of a model, derived once from the model's own residuals so that
// the filter and the window cannot disagree about the model.
//
// With x [+] d the model's Plus and y [-] x its Minus:
// - Marker map: z(x [+] d) ~= z(x) + H d, H = d MarkerWorld(x [+] d, l) / d d
//   at d = 0 (kMarkerDim x kTangentSize).
// - Process: the window's process residual r(x_k, x_k+1) = ProcessError(...),
//   zero at x_k+1 = Predict(x_k) and with covariance Sigma
//   (Model::ProcessCovariance), linearised at x_k and at that prediction:
//     r(x_k [+] a, x_k+1 [+] b) ~= A a + B b   (A, B: kTangentSize square).
//   The filter's step follows from r = noise: b = -B^-1 A a - B^-1 noise, so
//     F = -B^-1 A,   Q = B^-1 Sigma B^-T
//   in the tangent at the prediction: one process-noise definition, the
//   window's factor and the filter's step. With the model's parameter block
//   p (kParamSize) as an error too (p + c; the EKF's estimate_model_params):
//   r ~= A a + B b + C c, so the step's transition of c is F_p = -B^-1 C.
// - Reset: after a correction x+ = x [+] d, an error e about x maps to the
//   error about x+ as (x [+] (d + e)) [-] x+ ~= G e,
//   G = d ((x [+] (d + e)) [-] (x [+] d)) / d e at e = 0 (the identity for the
//   planar models' Euclidean chart; about I - [dtheta / 2]x in 3D).
// Jacobians: the model's analytic ones where it has them (kAnalyticJacobians),
// else Jets through the templated functions.
#pragma once

#include <ceres/jet.h>
#include <Eigen/Core>
#include <Eigen/LU>

namespace mocap {

template <class Model>
struct TangentLinearization {
  static constexpr int kS = Model::kStateSize;
  static constexpr int kT = Model::kTangentSize;
  static constexpr int kD = Model::kMarkerDim;
  using TangentVector = Eigen::Matrix<double, kT, 1>;
  using TangentMatrix = Eigen::Matrix<double, kT, kT>;
  using MarkerVector = Eigen::Matrix<double, kD, 1>;
  using MarkerJacobian = Eigen::Matrix<double, kD, kT>;
  static constexpr int kP = Model::kParamSize;
  using ParamJacobian = Eigen::Matrix<double, kT, (kP > 0 ? kP : 1)>;

  // z = MarkerWorld(x, marker_body_m) and H (see above).
  static void Marker(const double* x, const double* marker_body_m, MarkerVector* z,
                     MarkerJacobian* H) {
    if constexpr (Model::kAnalyticJacobians) {
      Eigen::Matrix<double, kD, kS, Eigen::RowMajor> J_x;
      Model::MarkerWorldWithJacobians(x, marker_body_m, z->data(), J_x.data(), nullptr);
      *H = ToTangent(x, J_x);
    } else {
      using Jet = ceres::Jet<double, kT>;
      Jet delta[kT], x_plus[kS], l[kD], world[kD];
      for (int i = 0; i < kT; ++i) delta[i] = Jet(0.0, i);
      Jet x_jet[kS];
      for (int i = 0; i < kS; ++i) x_jet[i] = Jet(x[i]);
      for (int i = 0; i < kD; ++i) l[i] = Jet(marker_body_m[i]);
      Model::Plus(x_jet, delta, x_plus);
      Model::MarkerWorld(x_plus, l, world);
      for (int r = 0; r < kD; ++r) {
        (*z)(r) = world[r].a;
        H->row(r) = world[r].v.transpose();
      }
    }
  }

  // One filter step of dt_s from x: *next = Model::Predict, F and Q (see
  // above); F_params (models with parameters; may be null): F_p.
  static void Step(const double* x, const double* params, const typename Model::StepInput& input,
                   const typename Model::Options& options, double dt_s, double* next,
                   TangentMatrix* F, TangentMatrix* Q, ParamJacobian* F_params = nullptr) {
    Model::Predict(x, params, input, dt_s, next);
    TangentMatrix A, B;
    ParamJacobian C = ParamJacobian::Zero();
    ProcessJacobians(x, next, params, input, dt_s, &A, &B, F_params != nullptr ? &C : nullptr);
    const Eigen::PartialPivLU<TangentMatrix> B_lu(B);
    const TangentMatrix B_inverse = B_lu.inverse();
    *F = -B_inverse * A;
    if (F_params != nullptr) *F_params = -B_inverse * C;
    *Q = B_inverse * Model::ProcessCovariance(options, dt_s) * B_inverse.transpose();
    *Q = 0.5 * (*Q + Q->transpose());
  }

  // A and B of the process residual at (x_k, x_k1) (see above); C (models
  // with parameters; may be null): its Jacobian in the parameters.
  static void ProcessJacobians(const double* x_k, const double* x_k1, const double* params,
                               const typename Model::StepInput& input, double dt_s,
                               TangentMatrix* A, TangentMatrix* B, ParamJacobian* C = nullptr) {
    if constexpr (Model::kAnalyticJacobians) {
      static_assert(Model::kParamSize == 0, "analytic process Jacobians without parameters");
      (void)C;
      Eigen::Matrix<double, kT, 1> error;
      Eigen::Matrix<double, kT, kS, Eigen::RowMajor> J0, J1;
      Model::ProcessErrorWithJacobians(x_k, x_k1, input, dt_s, error.data(), J0.data(),
                                       J1.data());
      *A = ToTangent(x_k, J0);
      *B = ToTangent(x_k1, J1);
    } else if (C != nullptr) {
      ProcessJacobiansThroughJets<true>(x_k, x_k1, params, input, dt_s, A, B, C);
    } else {
      ProcessJacobiansThroughJets<false>(x_k, x_k1, params, input, dt_s, A, B, nullptr);
    }
  }

  // ProcessJacobians through Jets: derivatives a, then b, then (kWithParams)
  // c, so that the steps without C pay for 2 kT derivatives only.
  template <bool kWithParams>
  static void ProcessJacobiansThroughJets(const double* x_k, const double* x_k1,
                                          const double* params,
                                          const typename Model::StepInput& input, double dt_s,
                                          TangentMatrix* A, TangentMatrix* B, ParamJacobian* C) {
    {
      constexpr int kC = kWithParams ? kP : 0;
      using Jet = ceres::Jet<double, 2 * kT + kC>;
      Jet a[kT], b[kT], x0[kS], x1[kS], x0_plus[kS], x1_plus[kS], error[kT];
      for (int i = 0; i < kT; ++i) {
        a[i] = Jet(0.0, i);
        b[i] = Jet(0.0, kT + i);
      }
      for (int i = 0; i < kS; ++i) {
        x0[i] = Jet(x_k[i]);
        x1[i] = Jet(x_k1[i]);
      }
      Model::Plus(x0, a, x0_plus);
      Model::Plus(x1, b, x1_plus);
      Jet params_jet[Model::kParamSize > 0 ? Model::kParamSize : 1];
      for (int i = 0; i < kP; ++i) {
        params_jet[i] = kWithParams ? Jet(params[i], 2 * kT + i) : Jet(params[i]);
      }
      Model::ProcessError(x0_plus, x1_plus, Model::kParamSize > 0 ? params_jet : nullptr, input,
                          dt_s, error);
      for (int r = 0; r < kT; ++r) {
        A->row(r) = error[r].v.template head<kT>().transpose();
        B->row(r) = error[r].v.template segment<kT>(kT).transpose();
        if constexpr (kC > 0) C->row(r) = error[r].v.template tail<kC>().transpose();
      }
    }
  }

  // G of a correction `delta` applied at x (see above).
  static TangentMatrix ResetJacobian(const double* x, const TangentVector& delta) {
    if constexpr (Model::kEuclideanChart) {
      return TangentMatrix::Identity();
    } else {
      using Jet = ceres::Jet<double, kT>;
      Jet x_jet[kS], d_plus_e[kT], d_jet[kT], through_e[kS], corrected[kS], error[kT];
      for (int i = 0; i < kS; ++i) x_jet[i] = Jet(x[i]);
      for (int i = 0; i < kT; ++i) {
        d_plus_e[i] = Jet(delta(i), i);
        d_jet[i] = Jet(delta(i));
      }
      Model::Plus(x_jet, d_plus_e, through_e);
      Model::Plus(x_jet, d_jet, corrected);
      Model::Minus(through_e, corrected, error);
      TangentMatrix G;
      for (int r = 0; r < kT; ++r) G.row(r) = error[r].v.transpose();
      return G;
    }
  }

  // J * dPlus(x, d)/dd at d = 0 for a Jacobian J (rows x kS) with respect to
  // the ambient state x: the Jacobian in the tangent. J itself for a
  // Euclidean chart; the model's AmbientToTangent where it has analytic
  // Jacobians (state_model.h); else the plus Jacobian through Jets.
  template <class Derived>
  static Eigen::Matrix<double, Derived::RowsAtCompileTime, kT> ToTangent(
      const double* x, const Eigen::MatrixBase<Derived>& J) {
    if constexpr (Model::kEuclideanChart) {
      return J;
    } else if constexpr (Model::kAnalyticJacobians) {
      return Model::AmbientToTangent(x, J);
    } else {
      Eigen::Matrix<double, kS, kT, Eigen::RowMajor> plus;
      PlusJacobian(x, plus.data());
      return J * plus;
    }
  }

  // dPlus(x, d)/dd at d = 0 (kS x kT, row-major): the identity for a
  // Euclidean chart, the model's PlusJacobianAtZero where it has analytic
  // Jacobians, else through Jets (StateManifold's, for Ceres).
  static void PlusJacobian(const double* x, double* jacobian) {
    Eigen::Map<Eigen::Matrix<double, kS, kT, Eigen::RowMajor>> out(jacobian);
    if constexpr (Model::kEuclideanChart) {
      out.setIdentity();
    } else if constexpr (Model::kAnalyticJacobians) {
      Model::PlusJacobianAtZero(x, jacobian);
    } else {
      using Jet = ceres::Jet<double, kT>;
      Jet x_jet[kS], delta[kT], x_plus[kS];
      for (int i = 0; i < kS; ++i) x_jet[i] = Jet(x[i]);
      for (int i = 0; i < kT; ++i) delta[i] = Jet(0.0, i);
      Model::Plus(x_jet, delta, x_plus);
      for (int r = 0; r < kS; ++r) out.row(r) = x_plus[r].v.transpose();
    }
  }
};

}  // namespace mocap
