// The spatial rigid body as a state model (state_model.h), the
// constant_velocity_3d kinematics of constant_velocity_3d.h.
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

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/control_history.h"
#include "mocap/model/spatial_pose_fit.h"
#include "mocap/model/state_model.h"

namespace mocap {

struct ConstantVelocity3dModel {
  using Options = ConstantVelocity3dOptions;
  static constexpr const char* kName = "constant_velocity_3d";
  static constexpr int kStateSize = 13;
  static constexpr int kTangentSize = kErrorStateSize;
  static constexpr int kPoseTangentSize = 6;
  static constexpr int kMarkerDim = 3;
  static constexpr int kMinMarkersForFit = 3;
  static constexpr int kParamSize = 0;
  static constexpr bool kEuclideanChart = false;
  // Offsets into the state block.
  enum StateIndex : int { kP = 0, kQ = 3, kV = 7, kW = 10 };
  struct StepInput {};

  template <typename T>
  static void Plus(const T* x, const T* delta, T* x_plus_delta) {
    const Eigen::Map<const Eigen::Quaternion<T>> q(x + kQ);
    const Eigen::Matrix<T, 3, 1> dtheta(delta[kErrRotation], delta[kErrRotation + 1],
                                        delta[kErrRotation + 2]);
    const Eigen::Quaternion<T> q_plus = q * QuaternionExp(dtheta);
    for (int a = 0; a < 3; ++a) {
      x_plus_delta[kP + a] = x[kP + a] + delta[kErrPosition + a];
      x_plus_delta[kV + a] = x[kV + a] + delta[kErrVelocity + a];
      x_plus_delta[kW + a] = x[kW + a] + delta[kErrAngularVelocity + a];
    }
    Eigen::Map<Eigen::Quaternion<T>> q_out(x_plus_delta + kQ);
    q_out = q_plus;
  }
  template <typename T>
  static void Minus(const T* y, const T* x, T* y_minus_x) {
    const Eigen::Map<const Eigen::Quaternion<T>> qy(y + kQ);
    const Eigen::Map<const Eigen::Quaternion<T>> qx(x + kQ);
    const Eigen::Matrix<T, 3, 1> dtheta = QuaternionLog(Eigen::Quaternion<T>(qx.conjugate() * qy));
    for (int a = 0; a < 3; ++a) {
      y_minus_x[kErrPosition + a] = y[kP + a] - x[kP + a];
      y_minus_x[kErrRotation + a] = dtheta[a];
      y_minus_x[kErrVelocity + a] = y[kV + a] - x[kV + a];
      y_minus_x[kErrAngularVelocity + a] = y[kW + a] - x[kW + a];
    }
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

  static StepInput InputAt(const ControlHistory&, const Options&, double) { return {}; }
  static double ControlHorizonS(const Options&) { return 0.0; }

  template <typename T>
  static void ProcessError(const T* x0, const T* x1, const T* /*params*/, const StepInput&,
                           double dt_s, T* error) {
    T predicted[kStateSize];
    ConstantVelocity3dStep(x0 + kP, x0 + kQ, x0 + kV, x0 + kW, dt_s, predicted + kP,
                           predicted + kQ, predicted + kV, predicted + kW);
    Minus(x1, predicted, error);
  }
  // The EKF's process noise (ConstantVelocity3dProcessNoise: one definition),
  // whitened: S = L^-1 for Q = L L^T, so that S^T S = Q^-1.
  static Eigen::Matrix<double, kTangentSize, kTangentSize> ProcessSqrtInformation(
      const Options& options, double dt_s) {
    const Eigen::LLT<ErrorStateMatrix> llt(ConstantVelocity3dProcessNoise(options, dt_s));
    return llt.matrixL().solve(ErrorStateMatrix::Identity());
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

  // The state as a SpatialState and back (the EKF's and the tests' type).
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
