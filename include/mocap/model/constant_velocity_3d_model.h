// The spatial rigid body as a state model (state_model.h), the
// constant_velocity_3d kinematics of constant_velocity_3d.h. The manifold, the
// marker map and the pose fits are SpatialModelBase's (spatial_model_base.h).
//
// State, one block of 13 parameters:
//   [0, 3)   p  position_world_m
//   [3, 7)   q  q_world_body, Eigen storage order (x, y, z, w)
//   [7, 10)  v  velocity_world_mps
//   [10, 13) w  angular_velocity_body_radps
// Tangent, 12 (ErrorStateIndex, the EKF's error state): dp (world, m),
// dtheta (body frame, rad), dv (world, m/s), dw (body, rad/s), with
//   Plus(x, d):  p + dp,  q (x) Exp(dtheta),  v + dv,  w + dw
//   Minus(y, x): y.p - x.p,  Log(x.q^-1 (x) y.q),  y.v - x.v,  y.w - x.w
// (the right, body-frame perturbation; Log takes the shorter rotation). The
// same convention serves the EKF, the window, its prior and its covariance, so
// the window's covariance is in the Estimate's convention as it is.
//
// Process residual of a step k -> k+1 (dt), in tangent order:
//   e_p = p1 - p0 - v0 dt,   e_theta = Log((q0 (x) Exp(w0 dt))^-1 (x) q1),
//   e_v = v1 - v0,           e_w = w1 - w0
// with the covariance of white accelerations: (e_p, e_v) ~ q_a [dt^3/3, dt^2/2;
// dt^2/2, dt] (x) I3, and (e_theta, e_w) likewise with q_alpha.
#pragma once

#include <cmath>
#include <string>

#include <ceres/jet.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/control_history.h"
#include "mocap/model/spatial_model_base.h"
#include "mocap/model/state_model.h"

namespace mocap {

struct ConstantVelocity3dModel : SpatialModelBase<13> {
  using Options = ConstantVelocity3dOptions;
  static constexpr const char* kName = "constant_velocity_3d";
  static_assert(kTangentSize == kErrorStateSize, "the tangent is the EKF's error state");
  // The factors of the spatial window call the Jacobians below: automatic
  // differentiation of the 26-parameter process residual dominated the tick.
  static constexpr bool kAnalyticJacobians = true;
  // Offset of the angular velocity in the state block (kP, kQ, kV: the base's).
  static constexpr int kW = 10;

  template <typename T>
  static void ProcessError(const T* x0, const T* x1, const T* /*params*/, const StepInput&,
                           double dt_s, T* error) {
    T predicted[kStateSize];
    ConstantVelocity3dStep(x0 + kP, x0 + kQ, x0 + kV, x0 + kW, dt_s, predicted + kP,
                           predicted + kQ, predicted + kV, predicted + kW);
    Minus(x1, predicted, error);
  }
  // Covariance of ProcessError over a step of dt_s: ConstantVelocity3dProcessNoise.
  static ErrorStateMatrix ProcessCovariance(const Options& options, double dt_s) {
    return ConstantVelocity3dProcessNoise(options, dt_s);
  }
  static void Predict(const double* x, const double* /*params*/, const StepInput&, double dt_s,
                      double* next) {
    double out[kStateSize];
    ConstantVelocity3dStep(x + kP, x + kQ, x + kV, x + kW, dt_s, out + kP, out + kQ, out + kV,
                           out + kW);
    Eigen::Map<Eigen::Quaterniond>(out + kQ).normalize();
    std::copy(out, out + kStateSize, next);
  }

  static Eigen::Matrix<double, kTangentSize, 1> InitialStddev(const InitialUncertainty& u) {
    Eigen::Matrix<double, kTangentSize, 1> stddev;
    stddev.segment<3>(kErrPosition).setConstant(u.position_m);
    stddev.segment<3>(kErrRotation).setConstant(u.rotation_rad);
    stddev.segment<3>(kErrVelocity).setConstant(u.velocity_mps);
    stddev.segment<3>(kErrAngularVelocity).setConstant(u.angular_velocity_radps);
    return stddev;
  }

  // ---- Jacobians (kAnalyticJacobians), with respect to the ambient parameters,
  // row-major. Each equals the derivative of the templated function above
  // (the factor tests check them against automatic and numeric differences).

  // MarkerWorld and its Jacobians: J_x (3 x 13), J_l (3 x 3). With q = (v, w),
  // R(q) l = l + 2 w (v x l) + 2 v x (v x l) (Eigen's quaternion rotation), so
  //   d/dw = 2 v x l,  d/dv = -2 w [l]x + 2 ((v.l) I + v l^T - 2 l v^T),
  //   d/dl = I + 2 w [v]x + 2 [v]x [v]x  (= R(q) for a unit q),  d/dp = I.
  static void MarkerWorldWithJacobians(const double* x, const double* marker_body_m,
                                       double* marker_world_m, double* jacobian_x,
                                       double* jacobian_l) {
    const Eigen::Map<const Eigen::Vector3d> p(x + kP);
    const Eigen::Map<const Eigen::Vector3d> v(x + kQ);
    const double w = x[kQ + 3];
    const Eigen::Map<const Eigen::Vector3d> l(marker_body_m);
    const Eigen::Vector3d v_cross_l = v.cross(l);
    Eigen::Map<Eigen::Vector3d> world(marker_world_m);
    world = l + 2.0 * w * v_cross_l + 2.0 * v.cross(v_cross_l) + p;
    if (jacobian_x != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, kStateSize, Eigen::RowMajor>> j(jacobian_x);
      j.setZero();
      j.block<3, 3>(0, kP).setIdentity();
      j.block<3, 3>(0, kQ) = -2.0 * w * SkewSymmetric(Eigen::Vector3d(l)) +
                             2.0 * (v.dot(l) * Eigen::Matrix3d::Identity() + v * l.transpose() -
                                    2.0 * l * v.transpose());
      j.block<3, 1>(0, kQ + 3) = 2.0 * v_cross_l;
    }
    if (jacobian_l != nullptr) {
      const Eigen::Matrix3d v_hat = SkewSymmetric(Eigen::Vector3d(v));
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> j(jacobian_l);
      j = Eigen::Matrix3d::Identity() + 2.0 * w * v_hat + 2.0 * v_hat * v_hat;
    }
  }

  // ProcessError and its Jacobians J0, J1 (12 x 13 each). e_p, e_v, e_w are
  // linear in the states (constant Jacobians -I, -dt I, I). e_theta = Log(r),
  // r = E* (x) q0* (x) q1 with E = Exp(w0 dt) and * the conjugate (the
  // inverse of a unit quaternion; the templated residual uses the conjugate
  // too), through the chain
  //   d e_theta / d q1 = G Left(E* (x) q0*),
  //   d e_theta / d q0 = G Left(E*) Right(q1) C,
  //   d e_theta / d w0 = G Right(q0* (x) q1) C dExp(w0 dt) dt,
  // with C = diag(-1, -1, -1, 1) (the conjugate) and G = d Log / d r
  // (QuaternionLogJacobian), all in Eigen's (x, y, z, w) order.
  static void ProcessErrorWithJacobians(const double* x0, const double* x1, const StepInput&,
                                        double dt_s, double* error, double* jacobian_0,
                                        double* jacobian_1) {
    const Eigen::Map<const Eigen::Quaterniond> q0(x0 + kQ), q1(x1 + kQ);
    const Eigen::Map<const Eigen::Vector3d> w0(x0 + kW);
    const Eigen::Vector3d rotation_vector = w0 * dt_s;
    const Eigen::Quaterniond step = QuaternionExp(rotation_vector);
    const Eigen::Quaterniond predicted = q0 * step;
    const Eigen::Quaterniond r = predicted.conjugate() * q1;
    const Eigen::Vector3d e_theta = QuaternionLog(r);
    for (int a = 0; a < 3; ++a) {
      error[kErrPosition + a] = x1[kP + a] - x0[kP + a] - x0[kV + a] * dt_s;
      error[kErrRotation + a] = e_theta[a];
      error[kErrVelocity + a] = x1[kV + a] - x0[kV + a];
      error[kErrAngularVelocity + a] = x1[kW + a] - x0[kW + a];
    }
    if (jacobian_0 == nullptr && jacobian_1 == nullptr) return;
    const Eigen::Matrix<double, 3, 4> G = QuaternionLogJacobian(r, e_theta);
    const Eigen::Vector4d conjugate(-1.0, -1.0, -1.0, 1.0);
    using Jacobian = Eigen::Map<Eigen::Matrix<double, kTangentSize, kStateSize, Eigen::RowMajor>>;
    if (jacobian_0 != nullptr) {
      Jacobian j(jacobian_0);
      j.setZero();
      j.block<3, 3>(kErrPosition, kP) = -Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrPosition, kV) = -dt_s * Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrVelocity, kV) = -Eigen::Matrix3d::Identity();
      j.block<3, 3>(kErrAngularVelocity, kW) = -Eigen::Matrix3d::Identity();
      const Eigen::Matrix4d left_step_right_q1 =
          QuaternionLeftMatrix(step.conjugate()) * QuaternionRightMatrix(Eigen::Quaterniond(q1));
      j.block<3, 4>(kErrRotation, kQ) =
          (G * left_step_right_q1) * conjugate.asDiagonal();
      const Eigen::Matrix4d right_relative =
          QuaternionRightMatrix(Eigen::Quaterniond(q0.conjugate() * q1));
      j.block<3, 3>(kErrRotation, kW) =
          (G * right_relative) * conjugate.asDiagonal() * QuaternionExpJacobian(rotation_vector) * dt_s;
    }
    if (jacobian_1 != nullptr) {
      Jacobian j(jacobian_1);
      j.setZero();
      j.block<3, 3>(kErrPosition, kP).setIdentity();
      j.block<3, 3>(kErrVelocity, kV).setIdentity();
      j.block<3, 3>(kErrAngularVelocity, kW).setIdentity();
      j.block<3, 4>(kErrRotation, kQ) = G * QuaternionLeftMatrix(predicted.conjugate());
    }
  }

  // Quaternion products as matrices on Eigen's coefficients (x, y, z, w):
  // p (x) q = Left(p) q = Right(q) p.
  static Eigen::Matrix4d QuaternionLeftMatrix(const Eigen::Quaterniond& p) {
    const Eigen::Vector3d v = p.vec();
    Eigen::Matrix4d m;
    m.topLeftCorner<3, 3>() = p.w() * Eigen::Matrix3d::Identity() + SkewSymmetric(v);
    m.topRightCorner<3, 1>() = v;
    m.bottomLeftCorner<1, 3>() = -v.transpose();
    m(3, 3) = p.w();
    return m;
  }
  static Eigen::Matrix4d QuaternionRightMatrix(const Eigen::Quaterniond& q) {
    const Eigen::Vector3d v = q.vec();
    Eigen::Matrix4d m;
    m.topLeftCorner<3, 3>() = q.w() * Eigen::Matrix3d::Identity() - SkewSymmetric(v);
    m.topRightCorner<3, 1>() = v;
    m.bottomLeftCorner<1, 3>() = -v.transpose();
    m(3, 3) = q.w();
    return m;
  }

  // d Exp(phi) / d phi (4 x 3) for Exp(phi) = (s(t) phi, cos(t / 2)), t = |phi|,
  // s = sin(t / 2) / t:  d vec = s I + c phi phi^T with c = s'(t) / t =
  // (t / 2 cos(t / 2) - sin(t / 2)) / t^3,  d w = -(s / 2) phi^T. Below
  // t = 1e-3 the series s = 1/2 - t^2 / 48, c = -1/24 + t^2 / 960.
  static Eigen::Matrix<double, 4, 3> QuaternionExpJacobian(const Eigen::Vector3d& phi) {
    const double t2 = phi.squaredNorm();
    double s, c;
    if (t2 < 1e-6) {
      s = 0.5 - t2 / 48.0;
      c = -1.0 / 24.0 + t2 / 960.0;
    } else {
      const double t = std::sqrt(t2);
      s = std::sin(0.5 * t) / t;
      c = (0.5 * t * std::cos(0.5 * t) - std::sin(0.5 * t)) / (t2 * t);
    }
    Eigen::Matrix<double, 4, 3> j;
    j.topRows<3>() = s * Eigen::Matrix3d::Identity() + c * phi * phi.transpose();
    j.bottomRows<1>() = -0.5 * s * phi.transpose();
    return j;
  }

  // d Log(r) / d r (3 x 4) at r with e = Log(r). Log is invariant to the
  // scale and sign of r, so its gradient is orthogonal to r and follows from
  // the right perturbation r (x) Exp(d), whose coefficients move by
  // Pi(r) d = (w I + [v]x ; -v^T) d / 2 while Log moves by Jr^-1(e) d:
  //   G = Jr^-1(e) 4 Pi(r)^T / |r|^2 = Jr^-1(e) 2 [w I - [v]x, -v] / |r|^2,
  //   Jr^-1(e) = I + [e]x / 2 + b [e]x^2,  b = 1 / t^2 - cot(t / 2) / (2 t)
  // (t = |e|; series 1/12 + t^2 / 720 + t^4 / 30240 below t = 1e-3).
  static Eigen::Matrix<double, 3, 4> QuaternionLogJacobian(const Eigen::Quaterniond& r,
                                                          const Eigen::Vector3d& e) {
    const double t2 = e.squaredNorm();
    double b;
    if (t2 < 1e-6) {
      b = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0;
    } else {
      const double t = std::sqrt(t2);
      b = 1.0 / t2 - std::cos(0.5 * t) / (std::sin(0.5 * t) * 2.0 * t);
    }
    const Eigen::Matrix3d e_hat = SkewSymmetric(e);
    const Eigen::Matrix3d jr_inverse = Eigen::Matrix3d::Identity() + 0.5 * e_hat + b * e_hat * e_hat;
    return jr_inverse * RightPerturbationJacobian(r).transpose() * (4.0 / r.squaredNorm());
  }

  // Pi(q) = d (q (x) Exp(d)) / d d at d = 0 (4 x 3), Exp(d) ~ (d / 2, 1):
  //   d vec / d d = (w I + [vec]x) / 2,   d w / d d = -vec^T / 2.
  static Eigen::Matrix<double, 4, 3> RightPerturbationJacobian(const Eigen::Quaterniond& q) {
    const Eigen::Vector3d v = q.vec();
    Eigen::Matrix<double, 4, 3> j;
    j.topRows<3>() = 0.5 * (q.w() * Eigen::Matrix3d::Identity() + SkewSymmetric(v));
    j.bottomRows<1>() = -0.5 * v.transpose();
    return j;
  }

  // d Plus(x, delta) / d delta at delta = 0 (13 x 12): identity blocks for p,
  // v, w; for q (x) Exp(dtheta) the quaternion rows RightPerturbationJacobian(q).
  static void PlusJacobianAtZero(const double* x, double* jacobian) {
    Eigen::Map<Eigen::Matrix<double, kStateSize, kTangentSize, Eigen::RowMajor>> j(jacobian);
    j.setZero();
    j.block<3, 3>(kP, kErrPosition).setIdentity();
    j.block<3, 3>(kV, kErrVelocity).setIdentity();
    j.block<3, 3>(kW, kErrAngularVelocity).setIdentity();
    j.block<4, 3>(kQ, kErrRotation) =
        RightPerturbationJacobian(Eigen::Quaterniond(Eigen::Map<const Eigen::Quaterniond>(x + kQ)));
  }
  // J * PlusJacobianAtZero(x) for a Jacobian J (rows x kStateSize) with
  // respect to the ambient state, through that matrix's structure: the
  // position and velocity columns copied, the quaternion's four times
  // RightPerturbationJacobian(q), the only product.
  template <class Derived>
  static Eigen::Matrix<double, Derived::RowsAtCompileTime, kTangentSize> AmbientToTangent(
      const double* x, const Eigen::MatrixBase<Derived>& J) {
    static_assert(Derived::ColsAtCompileTime == kStateSize, "a Jacobian over the ambient state");
    Eigen::Matrix<double, Derived::RowsAtCompileTime, kTangentSize> tangent(J.rows(), kTangentSize);
    tangent.template middleCols<3>(kErrPosition) = J.template middleCols<3>(kP);
    tangent.template middleCols<3>(kErrRotation).noalias() =
        J.template middleCols<4>(kQ).lazyProduct(RightPerturbationJacobian(
            Eigen::Quaterniond(Eigen::Map<const Eigen::Quaterniond>(x + kQ))));
    tangent.template middleCols<3>(kErrVelocity) = J.template middleCols<3>(kV);
    tangent.template middleCols<3>(kErrAngularVelocity) = J.template middleCols<3>(kW);
    return tangent;
  }

  // The state as a SpatialState (the simulator's type) and back.
  static Eigen::Matrix<double, kStateSize, 1> FromSpatialState(const SpatialState& s) {
    Eigen::Matrix<double, kStateSize, 1> x;
    x << s.position_world_m, s.q_world_body.normalized().coeffs(), s.velocity_world_mps,
        s.angular_velocity_body_radps;
    return x;
  }
  static SpatialState ToSpatialState(const double* x) {
    SpatialState s;
    s.position_world_m = Eigen::Map<const Eigen::Vector3d>(x + kP);
    s.q_world_body = Eigen::Map<const Eigen::Quaterniond>(x + kQ).normalized();
    s.velocity_world_mps = Eigen::Map<const Eigen::Vector3d>(x + kV);
    s.angular_velocity_body_radps = Eigen::Map<const Eigen::Vector3d>(x + kW);
    return s;
  }
};

}  // namespace mocap
