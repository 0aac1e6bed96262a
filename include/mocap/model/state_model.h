// State models: what an estimator needs to know about a body's motion, one
// traits struct per model (in the style of COLMAP's camera models and GTSAM's
// traits<T>). The generic estimators (the window smoother, its marginalization
// prior, its covariance, the factors of cost_functions/) are written once over
// a model; adding a model means writing one more struct, nothing else.
//
// A model `M` provides (all static):
//   using Options;                      its own options (noise densities, actuator model)
//   kName                               the --model name
//   kStateSize, kTangentSize            ambient parameters of one state and its tangent size
//   kPoseTangentSize                    leading tangent entries that are the pose
//                                       (3: x, y, yaw; 6: position, rotation);
//                                       MarkerWorld depends on those only
//   kMarkerDim                          2 (planar layout and observations) or 3
//   kParamSize                          size of the model's persistent parameter block
//                                       (the truck's actuator model), 0 for none
//   kMinMarkersForFit                   seen markers a pose fit needs
//   Plus / Minus (templated)            the state manifold, one convention everywhere:
//                                       Minus(Plus(x, d), x) == d
//   kEuclideanChart                     true when their Jacobians are the identity
//   kAnalyticJacobians                  true when the model also gives the Jacobians of
//                                       MarkerWorld, ProcessError and Plus itself
//                                       (MarkerWorldWithJacobians, ProcessErrorWithJacobians,
//                                       PlusJacobianAtZero, and AmbientToTangent, a
//                                       Jacobian times PlusJacobianAtZero through that
//                                       matrix's structure, unless kEuclideanChart); the
//                                       factors then use them instead of automatic
//                                       differentiation
//   MarkerWorld (templated)             marker in world from state and layout point
//   StepInput, InputAt                  the exogenous inputs of a step (truck: the delayed
//                                       commands), from the control history
//   ProcessError (templated)            the process residual between consecutive states,
//                                       unwhitened, kTangentSize entries
//   ProcessCovariance                   its covariance for a step of dt (one definition:
//                                       the window whitens with it, ProcessSqrtInformation
//                                       below, and the filter steps with it,
//                                       tangent_linearization.h)
//   Predict                             the mean step (warm starts, predictions)
//   InitialStddev                       the prior of a first state, from InitialUncertainty
//   DefaultInitialUncertainty           the estimators' default of that prior
//   FitPose                             a state (pose from the seen markers, motion zero)
//   AlignPoseToSeenMarkers              for seen markers FitPose refuses (>= 2, one
//                                       line): the pose as far as they determine it,
//                                       the rotation directions they leave to the
//                                       prediction (KeptRotation)
//   SetPose                             copies the pose part of one state into another
//   PositionDistanceM                   distance between the positions of two states
//   FillPose                            the pose, orientation and velocity of an Estimate
#pragma once

#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"
#include "mocap/model/planar_kinematics.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

// Standard deviations of the prior of a first state (initialised from a pose
// fit, at rest). Each model maps them onto its tangent; planar models read the
// rotation as the yaw and the velocities as the speed and yaw rate.
struct InitialUncertainty {
  double position_m = 0.003;
  double rotation_rad = 0.03;
  double velocity_mps = 0.5;
  double angular_velocity_radps = 0.5;
  bool IsValid(std::string* error) const;
};

// The rotation tangent directions (body frame, orthonormal columns; at most
// kRotationSize of them) that the seen markers of AlignPoseToSeenMarkers leave
// undetermined, kept from the prediction with their variance.
template <int kRotationSize>
using KeptRotation =
    Eigen::Matrix<double, kRotationSize, Eigen::Dynamic, 0, kRotationSize, kRotationSize>;

// Square-root information of a model's process residual over dt_s: S = L^-1
// for ProcessCovariance = L L^T, so that S^T S is its inverse (the factors'
// whitening; STYLE 4).
template <class Model>
Eigen::Matrix<double, Model::kTangentSize, Model::kTangentSize> ProcessSqrtInformation(
    const typename Model::Options& options, double dt_s) {
  using Matrix = Eigen::Matrix<double, Model::kTangentSize, Model::kTangentSize>;
  const Eigen::LLT<Matrix> llt(Model::ProcessCovariance(options, dt_s));
  return llt.matrixL().solve(Matrix::Identity());
}

// The pose part shared by the planar models: state (x_m, y_m, yaw_rad, ...),
// the manifold R^2 x SO(2) x R^(N-3) with the yaw difference wrapped to
// [-pi, pi) (its Jacobians are the identity), the marker map
// R(yaw) l + (x, y) and the planar pose fit.
template <int kSize>
struct PlanarModelBase {
  static constexpr int kStateSize = kSize;
  static constexpr int kTangentSize = kSize;
  static constexpr int kPoseTangentSize = 3;
  static constexpr int kMarkerDim = 2;
  static constexpr int kMinMarkersForFit = 2;
  // Plus and Minus have identity Jacobians (StateManifold).
  static constexpr bool kEuclideanChart = true;
  // The factors differentiate the planar residuals with Jets (cheap at these sizes).
  static constexpr bool kAnalyticJacobians = false;

  template <typename T>
  static void Plus(const T* x, const T* delta, T* x_plus_delta) {
    for (int i = 0; i < kSize; ++i) x_plus_delta[i] = x[i] + delta[i];
    x_plus_delta[kTruckYaw] = WrapAngleDiff(x_plus_delta[kTruckYaw]);
  }
  template <typename T>
  static void Minus(const T* y, const T* x, T* y_minus_x) {
    for (int i = 0; i < kSize; ++i) y_minus_x[i] = y[i] - x[i];
    y_minus_x[kTruckYaw] = WrapAngleDiff(y_minus_x[kTruckYaw]);
  }

  // marker_world = R(yaw) marker_body + (x, y).
  template <typename T>
  static void MarkerWorld(const T* x, const T* marker_body_m, T* marker_world_m) {
    using std::cos;
    using std::sin;
    const T c = cos(x[kTruckYaw]);
    const T s = sin(x[kTruckYaw]);
    marker_world_m[0] = c * marker_body_m[0] - s * marker_body_m[1] + x[kTruckX];
    marker_world_m[1] = s * marker_body_m[0] + c * marker_body_m[1] + x[kTruckY];
  }

  // The estimators' default prior of a first state (InitialUncertainty's defaults).
  static InitialUncertainty DefaultInitialUncertainty() { return InitialUncertainty(); }

  static bool FitPose(const RigidBody& body, const Frame& frame, double* x, double* rms_m,
                      std::string* error) {
    PlanarPose pose;
    if (!FitPlanarPose(body, frame, &pose, error)) return false;
    for (int i = 0; i < kSize; ++i) x[i] = 0.0;
    x[kTruckX] = pose.x_m;
    x[kTruckY] = pose.y_m;
    x[kTruckYaw] = pose.yaw_rad;
    if (rms_m != nullptr) *rms_m = PlanarFitRmsM(body, frame, pose);
    return true;
  }
  // Two seen markers at distinct layout points determine a planar pose: FitPose
  // (nothing is kept from the prediction).
  static bool AlignPoseToSeenMarkers(const RigidBody& body, const Frame& frame, double* x,
                                     KeptRotation<1>* kept_rotation, double* rms_m,
                                     std::string* error) {
    double fitted[kSize];
    if (!FitPose(body, frame, fitted, rms_m, error)) return false;
    SetPose(fitted, x);
    kept_rotation->resize(1, 0);
    return true;
  }
  static void SetPose(const double* from, double* to) {
    to[kTruckX] = from[kTruckX];
    to[kTruckY] = from[kTruckY];
    to[kTruckYaw] = from[kTruckYaw];
  }
  static double PositionDistanceM(const double* a, const double* b) {
    return std::hypot(a[kTruckX] - b[kTruckX], a[kTruckY] - b[kTruckY]);
  }
  // Position, yaw and orientation (the velocity is the model's: FillPose).
  static void FillPlanarPose(const double* x, Eigen::Vector3d* position_world_m, double* yaw_rad,
                             Eigen::Quaterniond* q_world_body) {
    *position_world_m = Eigen::Vector3d(x[kTruckX], x[kTruckY], 0.0);
    *yaw_rad = WrapAngleRad(x[kTruckYaw]);
    *q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(x[kTruckYaw], Eigen::Vector3d::UnitZ()));
  }
};

}  // namespace mocap
