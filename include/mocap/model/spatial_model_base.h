// The pose part shared by the spatial state models (state_model.h):
// ConstantVelocity3dModel (constant_velocity_3d_model.h) and
// ConstantAcceleration3dModel (constant_acceleration_3d_model.h). The planar
// models share PlanarModelBase (state_model.h) the same way.
//
// State, kSize parameters: position_world_m p [0, 3), q_world_body q [3, 7)
// (Eigen storage x, y, z, w), then kSize - 7 Euclidean entries that begin with
// the twist, velocity_world_mps v [7, 10) and angular_velocity_body_radps
// w [10, 13) (each model names the rest).
// Tangent, kSize - 1: dp (world, m), dtheta (body frame, rad), then the
// Euclidean entries in state order (state index i >= 7 is tangent index i - 1):
//   Plus(x, d):  p + dp,  q (x) Exp(dtheta),  rest + drest
//   Minus(y, x): y.p - x.p,  Log(x.q^-1 (x) y.q),  y.rest - x.rest
// (the right, body-frame perturbation; Log takes the shorter rotation). The
// same convention serves the EKF, the window, its prior and its covariance.
// Markers: marker_world = R(q) marker_body + p.
//
// A model derives as `struct M : SpatialModelBase<M, kSize>` and supplies its
// mean step, `template <typename T> static void Step(const T* x, double dt_s,
// T* out)`; the process residual Minus(x1, Step(x0)) and the EKF's Predict are
// the base's, written once for every spatial model.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"
#include "mocap/model/constant_velocity_3d.h"  // QuaternionExp, QuaternionLog
#include "mocap/model/control_history.h"
#include "mocap/model/rigid_body.h"
#include "mocap/model/spatial_pose_fit.h"
#include "mocap/model/state_model.h"

namespace mocap {

template <class Model, int kSize>
struct SpatialModelBase {
  static_assert(kSize >= 13, "a spatial state holds at least the pose and the twist");
  static constexpr int kStateSize = kSize;
  static constexpr int kTangentSize = kSize - 1;
  static constexpr int kPoseTangentSize = 6;
  static constexpr int kMarkerDim = 3;
  static constexpr int kMinMarkersForFit = 3;
  static constexpr int kParamSize = 0;
  static constexpr bool kEuclideanChart = false;
  // Offsets into the state block: position, orientation, velocity, angular
  // velocity.
  static constexpr int kP = 0;
  static constexpr int kQ = 3;
  static constexpr int kV = 7;
  static constexpr int kW = 10;
  // Tangent offsets of dp and dtheta; the Euclidean rest starts at kV - 1.
  static constexpr int kTangentPosition = 0;
  static constexpr int kTangentRotation = 3;
  static constexpr int kRestSize = kSize - kV;  // the Euclidean entries
  struct StepInput {};

  template <typename T>
  static void Plus(const T* x, const T* delta, T* x_plus_delta) {
    const Eigen::Map<const Eigen::Quaternion<T>> q(x + kQ);
    const Eigen::Matrix<T, 3, 1> dtheta(delta[kTangentRotation], delta[kTangentRotation + 1],
                                        delta[kTangentRotation + 2]);
    const Eigen::Quaternion<T> q_plus = q * QuaternionExp(dtheta);
    for (int a = 0; a < 3; ++a) x_plus_delta[kP + a] = x[kP + a] + delta[kTangentPosition + a];
    for (int i = kV; i < kSize; ++i) x_plus_delta[i] = x[i] + delta[i - 1];
    Eigen::Map<Eigen::Quaternion<T>> q_out(x_plus_delta + kQ);
    q_out = q_plus;
  }
  template <typename T>
  static void Minus(const T* y, const T* x, T* y_minus_x) {
    const Eigen::Map<const Eigen::Quaternion<T>> qy(y + kQ);
    const Eigen::Map<const Eigen::Quaternion<T>> qx(x + kQ);
    const Eigen::Matrix<T, 3, 1> dtheta = QuaternionLog(Eigen::Quaternion<T>(qx.conjugate() * qy));
    for (int a = 0; a < 3; ++a) {
      y_minus_x[kTangentPosition + a] = y[kP + a] - x[kP + a];
      y_minus_x[kTangentRotation + a] = dtheta[a];
    }
    for (int i = kV; i < kSize; ++i) y_minus_x[i - 1] = y[i] - x[i];
  }

  // The process residual of a step k -> k+1 (dt_s), in tangent order:
  // Minus(x1, Model::Step(x0)).
  template <typename T>
  static void ProcessError(const T* x0, const T* x1, const T* /*params*/, const StepInput&,
                           double dt_s, T* error) {
    T predicted[kSize];
    Model::Step(x0, dt_s, predicted);
    Minus(x1, predicted, error);
  }
  // The mean step with a unit quaternion (the EKF's prediction; next may alias x).
  static void Predict(const double* x, const double* /*params*/, const StepInput&, double dt_s,
                      double* next) {
    double out[kSize];
    Model::Step(x, dt_s, out);
    Eigen::Map<Eigen::Quaterniond>(out + kQ).normalize();
    std::copy(out, out + kSize, next);
  }

  // The first 12 entries of a model's InitialStddev (the pose and the twist,
  // in tangent order: dp, dtheta, dv, dw).
  static Eigen::Matrix<double, 12, 1> PoseAndTwistInitialStddev(const InitialUncertainty& u) {
    Eigen::Matrix<double, 12, 1> stddev;
    stddev.segment<3>(kTangentPosition).setConstant(u.position_m);
    stddev.segment<3>(kTangentRotation).setConstant(u.rotation_rad);
    stddev.segment<3>(kV - 1).setConstant(u.velocity_mps);
    stddev.segment<3>(kW - 1).setConstant(u.angular_velocity_radps);
    return stddev;
  }

  // marker_world = R(q) marker_body + p.
  template <typename T>
  static void MarkerWorld(const T* x, const T* marker_body_m, T* marker_world_m) {
    const Eigen::Map<const Eigen::Quaternion<T>> q(x + kQ);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(x + kP);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> l(marker_body_m);
    Eigen::Map<Eigen::Matrix<T, 3, 1>> out(marker_world_m);
    out = q * l + p;
  }

  // No exogenous inputs (the options are the model's own).
  template <class ModelOptions>
  static StepInput InputAt(const ControlHistory&, const ModelOptions&, double) {
    return {};
  }
  template <class ModelOptions>
  static double ControlHorizonS(const ModelOptions&) {
    return 0.0;
  }

  // The estimators' default prior of a first state: a rigid fit of >= 3
  // markers gives the pose to about 2 mm and 0.02 rad; a body at rest or in
  // motion (a head, a limb) turns at up to a few rad/s.
  static InitialUncertainty DefaultInitialUncertainty() {
    InitialUncertainty u;
    u.position_m = 0.002;
    u.rotation_rad = 0.02;
    u.velocity_mps = 1.0;
    u.angular_velocity_radps = 3.0;
    return u;
  }

  // A state with the pose of the rigid fit of the seen markers, at rest.
  static bool FitPose(const RigidBody& body, const Frame& frame, double* x, double* rms_m,
                      std::string* error) {
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
    if (!FitSpatialPose(body, frame, &p, &q, rms_m, error)) return false;
    std::fill(x, x + kStateSize, 0.0);
    Eigen::Map<Eigen::Vector3d> p_out(x + kP);
    p_out = p;
    Eigen::Map<Eigen::Quaterniond> q_out(x + kQ);
    q_out = q.normalized();
    return true;
  }
  // Two or more seen markers on one line (FitPose refuses them): the pose
  // nearest the predicted one in x that puts the line of their layout points
  // onto the seen line (AlignSpatialPoseToSeenLine); the rotation about the
  // line, kept from x, is *kept_rotation (its unit direction, body frame).
  static bool AlignPoseToSeenMarkers(const RigidBody& body, const Frame& frame, double* x,
                                     KeptRotation<3>* kept_rotation, double* rms_m,
                                     std::string* error) {
    Eigen::Vector3d p, axis;
    Eigen::Quaterniond q;
    if (!AlignSpatialPoseToSeenLine(body, frame, Eigen::Map<const Eigen::Quaterniond>(x + kQ), &p,
                                    &q, rms_m, error, &axis)) {
      return false;
    }
    Eigen::Map<Eigen::Vector3d>(x + kP) = p;
    Eigen::Map<Eigen::Quaterniond>(x + kQ) = q.normalized();
    *kept_rotation = axis;
    return true;
  }
  // ---- Jacobians, with respect to the ambient parameters, row-major, for the
  // models with kAnalyticJacobians (each equals the derivative of the
  // templated function; the factor tests check them against automatic and
  // numeric differences).

  // MarkerWorld and its Jacobians: J_x (3 x kStateSize), J_l (3 x 3). With q = (v, w),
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
      j.template block<3, 3>(0, kP).setIdentity();
      j.template block<3, 3>(0, kQ) = -2.0 * w * SkewSymmetric(Eigen::Vector3d(l)) +
                             2.0 * (v.dot(l) * Eigen::Matrix3d::Identity() + v * l.transpose() -
                                    2.0 * l * v.transpose());
      j.template block<3, 1>(0, kQ + 3) = 2.0 * v_cross_l;
    }
    if (jacobian_l != nullptr) {
      const Eigen::Matrix3d v_hat = SkewSymmetric(Eigen::Vector3d(v));
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> j(jacobian_l);
      j = Eigen::Matrix3d::Identity() + 2.0 * w * v_hat + 2.0 * v_hat * v_hat;
    }
  }

  // The rotation part of a spatial model's process residual,
  // e_theta = Log(r), r = E* (x) q0* (x) q1 with E = Exp(phi) the step's
  // rotation (phi its rotation vector, body frame) and * the conjugate (the
  // inverse of a unit quaternion; the templated residuals use the conjugate
  // too), with its Jacobians through the chain
  //   d e_theta / d q1 = G Left(E* (x) q0*),
  //   d e_theta / d q0 = G Left(E*) Right(q1) C,
  //   d e_theta / d phi = G Right(q0* (x) q1) C dExp(phi),
  // C = diag(-1, -1, -1, 1) (the conjugate) and G = d Log / d r
  // (QuaternionLogJacobian), all in Eigen's (x, y, z, w) order. Each model
  // chains d phi / d(its rates) onto d_rotation_vector. Only what is asked is
  // computed: d_q0 and d_rotation_vector with jacobian_0 (the first state's),
  // d_q1 with jacobian_1.
  struct RotationError {
    Eigen::Vector3d e_theta;
    Eigen::Matrix<double, 3, 4> d_q0, d_q1;
    Eigen::Matrix3d d_rotation_vector;
  };
  static RotationError RotationErrorWithJacobians(const double* x0, const double* x1,
                                                  const Eigen::Vector3d& rotation_vector,
                                                  bool jacobian_0, bool jacobian_1) {
    const Eigen::Map<const Eigen::Quaterniond> q0(x0 + kQ), q1(x1 + kQ);
    const Eigen::Quaterniond step = QuaternionExp(rotation_vector);
    const Eigen::Quaterniond predicted = q0 * step;
    const Eigen::Quaterniond r = predicted.conjugate() * q1;
    RotationError out;
    out.e_theta = QuaternionLog(r);
    if (!jacobian_0 && !jacobian_1) return out;
    const Eigen::Matrix<double, 3, 4> G = QuaternionLogJacobian(r, out.e_theta);
    if (jacobian_0) {
      const Eigen::Vector4d conjugate(-1.0, -1.0, -1.0, 1.0);
      const Eigen::Matrix4d left_step_right_q1 =
          QuaternionLeftMatrix(step.conjugate()) * QuaternionRightMatrix(Eigen::Quaterniond(q1));
      out.d_q0 = (G * left_step_right_q1) * conjugate.asDiagonal();
      const Eigen::Matrix4d right_relative = QuaternionRightMatrix(Eigen::Quaterniond(q0.conjugate() * q1));
      out.d_rotation_vector =
          (G * right_relative) * conjugate.asDiagonal() * QuaternionExpJacobian(rotation_vector);
    }
    if (jacobian_1) out.d_q1 = G * QuaternionLeftMatrix(predicted.conjugate());
    return out;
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

  // d Plus(x, delta) / d delta at delta = 0 (kStateSize x kTangentSize):
  // identity blocks for p and the Euclidean rest; for q (x) Exp(dtheta) the
  // quaternion rows RightPerturbationJacobian(q).
  static void PlusJacobianAtZero(const double* x, double* jacobian) {
    Eigen::Map<Eigen::Matrix<double, kStateSize, kTangentSize, Eigen::RowMajor>> j(jacobian);
    j.setZero();
    j.template block<3, 3>(kP, kTangentPosition).setIdentity();
    j.template block<kRestSize, kRestSize>(kV, kV - 1).setIdentity();
    j.template block<4, 3>(kQ, kTangentRotation) =
        RightPerturbationJacobian(Eigen::Quaterniond(Eigen::Map<const Eigen::Quaterniond>(x + kQ)));
  }
  // J * PlusJacobianAtZero(x) for a Jacobian J (rows x kStateSize) with
  // respect to the ambient state, through that matrix's structure: the
  // position and Euclidean columns copied, the quaternion's four times
  // RightPerturbationJacobian(q), the only product.
  template <class Derived>
  static Eigen::Matrix<double, Derived::RowsAtCompileTime, kTangentSize> AmbientToTangent(
      const double* x, const Eigen::MatrixBase<Derived>& J) {
    static_assert(Derived::ColsAtCompileTime == kStateSize, "a Jacobian over the ambient state");
    Eigen::Matrix<double, Derived::RowsAtCompileTime, kTangentSize> tangent(J.rows(), kTangentSize);
    tangent.template middleCols<3>(kTangentPosition) = J.template middleCols<3>(kP);
    tangent.template middleCols<3>(kTangentRotation).noalias() =
        J.template middleCols<4>(kQ).lazyProduct(RightPerturbationJacobian(
            Eigen::Quaterniond(Eigen::Map<const Eigen::Quaterniond>(x + kQ))));
    tangent.template middleCols<kRestSize>(kV - 1) = J.template middleCols<kRestSize>(kV);
    return tangent;
  }

  static void SetPose(const double* from, double* to) { std::copy(from, from + kV, to); }
  static double PositionDistanceM(const double* a, const double* b) {
    return (Eigen::Map<const Eigen::Vector3d>(a + kP) - Eigen::Map<const Eigen::Vector3d>(b + kP))
        .norm();
  }
  static void FillPose(const double* x, const double* /*params*/, const StepInput&,
                       Eigen::Vector3d* position_world_m, double* yaw_rad,
                       Eigen::Quaterniond* q_world_body, Eigen::Vector3d* velocity_world_mps) {
    *position_world_m = Eigen::Map<const Eigen::Vector3d>(x + kP);
    *q_world_body = Eigen::Map<const Eigen::Quaterniond>(x + kQ).normalized();
    const Eigen::Matrix3d R = q_world_body->toRotationMatrix();
    *yaw_rad = std::atan2(R(1, 0), R(0, 0));
    *velocity_world_mps = Eigen::Map<const Eigen::Vector3d>(x + kV);
  }
};

}  // namespace mocap
