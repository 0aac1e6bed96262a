// The pose part shared by the spatial state models (state_model.h):
// ConstantVelocity3dModel (constant_velocity_3d_model.h) and
// ConstantAcceleration3dModel (constant_acceleration_3d_model.h). The planar
// models share PlanarModelBase (state_model.h) the same way.
//
// State, kSize parameters: position_world_m p [0, 3), q_world_body q [3, 7)
// (Eigen storage x, y, z, w), then kSize - 7 Euclidean entries that begin with
// velocity_world_mps v [7, 10) (each model names the rest).
// Tangent, kSize - 1: dp (world, m), dtheta (body frame, rad), then the
// Euclidean entries in state order (state index i >= 7 is tangent index i - 1):
//   Plus(x, d):  p + dp,  q (x) Exp(dtheta),  rest + drest
//   Minus(y, x): y.p - x.p,  Log(x.q^-1 (x) y.q),  y.rest - x.rest
// (the right, body-frame perturbation; Log takes the shorter rotation). The
// same convention serves the EKF, the window, its prior and its covariance.
// Markers: marker_world = R(q) marker_body + p.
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

template <int kSize>
struct SpatialModelBase {
  static_assert(kSize >= 10, "a spatial state holds at least the pose and the velocity");
  static constexpr int kStateSize = kSize;
  static constexpr int kTangentSize = kSize - 1;
  static constexpr int kPoseTangentSize = 6;
  static constexpr int kMarkerDim = 3;
  static constexpr int kMinMarkersForFit = 3;
  static constexpr int kParamSize = 0;
  static constexpr bool kEuclideanChart = false;
  // Offsets into the state block: position, orientation, velocity.
  static constexpr int kP = 0;
  static constexpr int kQ = 3;
  static constexpr int kV = 7;
  // Tangent offsets of dp and dtheta; the Euclidean rest starts at kV - 1.
  static constexpr int kTangentPosition = 0;
  static constexpr int kTangentRotation = 3;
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
