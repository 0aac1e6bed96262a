// The one closed-form least-squares rigid fit of the library, in 2D and 3D
// (Kabsch / Umeyama without scale), and the mean layout of a body over its
// fully visible frames.
//
// Fit: find R (a proper rotation, det R = +1) and t minimising
//   sum_i w_i | R * from_i + t - to_i |^2.
// With the weighted centroids c_from, c_to and the cross-covariance
//   H = sum_i w_i (from_i - c_from)(to_i - c_to)^T = U S V^T,
// R = V diag(1, .., 1, d) U^T with d = sign(det(V U^T)) (the reflection fix: when
// the best orthogonal matrix is a reflection, the direction of the smallest
// singular value is flipped), and t = c_to - R c_from. In 2D this is the
// atan2 solution yaw = atan2(sum w (a x b), sum w (a . b)) over the centred
// points a of `from` and b of `to`.
//
// Every rigid fit of points goes through FitRigidTransform<kDim>: the planar
// pose (FitPlanarPose), the spatial pose (FitSpatialPose), the layout
// calibration (RigidBody::Calibrate), the mean layout below and the rigid
// reference fill.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"

namespace mocap {

// Why FitRigidTransform refused its input (kNone when it fitted).
enum class RigidFitFailure {
  kNone,
  kSizeMismatch,      // from, to (and non-empty weights) differ in size
  kTooFewPoints,      // fewer than kDim points with a positive weight
  kNonFinitePoint,    // a point with a positive weight has a NaN or Inf coordinate
  kCoincidentPoints,  // the points of `from` lie within kMinRigidFitSpreadRmsM of their centroid
};

// Points of `from` whose weighted RMS distance from their centroid is below
// this count as coincident: no rotation is determined.
constexpr double kMinRigidFitSpreadRmsM = 1e-6;

// The result of a fit of `from` onto `to`: to_i ~ R_to_from * from_i + t_to_from_m.
template <int kDim>
struct RigidFit {
  static_assert(kDim == 2 || kDim == 3, "rigid fits are planar or spatial");
  using Vector = Eigen::Matrix<double, kDim, 1>;
  using Matrix = Eigen::Matrix<double, kDim, kDim>;
  using Isometry = Eigen::Transform<double, kDim, Eigen::Isometry>;

  // Points needed with a positive weight: 2 fix a planar rotation, 3 a spatial one.
  static constexpr int kMinPoints = kDim;

  Matrix R_to_from = Matrix::Identity();  // proper rotation, det = +1
  Vector t_to_from_m = Vector::Zero();
  // Weighted RMS of the residuals |R_to_from * from_i + t_to_from_m - to_i| (m).
  double rms_residual_m = 0.0;
  // Singular values of H, largest first. In 3D, s[1] / s[0] near 0 means the
  // points are (nearly) collinear and the rotation about their line is poorly
  // determined (it is still a proper rotation).
  Vector singular_values = Vector::Zero();
  // True when the unconstrained optimum was a reflection (d = -1 with a
  // smallest singular value that is not negligible) and was fixed. With a
  // zero smallest singular value a rotation fits as well as any reflection,
  // so that case is not reported.
  bool reflection_fixed = false;
  int num_points = 0;  // points with a positive weight
  RigidFitFailure failure = RigidFitFailure::kNone;

  Isometry T_to_from() const {
    Isometry T = Isometry::Identity();
    T.linear() = R_to_from;
    T.translation() = t_to_from_m;
    return T;
  }
  Vector Apply(const Vector& point_from_m) const { return R_to_from * point_from_m + t_to_from_m; }
};

using RigidFit2d = RigidFit<2>;
using RigidFit3d = RigidFit<3>;

// Fits `from` onto `to` (point i of one to point i of the other). `weights`
// may be empty (all 1) or one non-negative weight per point; points with a
// zero weight are ignored (their coordinates may then be anything). Returns
// false, with result->failure saying why, when the sizes differ, when fewer
// than kDim points have a positive weight, when one of those is not finite,
// or when the points of `from` coincide. Negative or non-finite weights are
// programmer errors (CHECKed). Instantiated for kDim = 2 and 3.
template <int kDim>
bool FitRigidTransform(const std::vector<Eigen::Matrix<double, kDim, 1>>& points_from_m,
                       const std::vector<Eigen::Matrix<double, kDim, 1>>& points_to_m,
                       const std::vector<double>& weights, RigidFit<kDim>* result);

extern template bool FitRigidTransform<2>(const std::vector<Eigen::Vector2d>&,
                                          const std::vector<Eigen::Vector2d>&,
                                          const std::vector<double>&, RigidFit<2>*);
extern template bool FitRigidTransform<3>(const std::vector<Eigen::Vector3d>&,
                                          const std::vector<Eigen::Vector3d>&,
                                          const std::vector<double>&, RigidFit<3>*);

struct MeanLayoutOptions {
  int max_iterations = 50;
  // Stop when no layout point moves more than this between iterations.
  double tolerance_m = 1e-10;
};

struct MeanLayout {
  // One point per marker of the body, in the body frame: origin at the
  // centroid of the markers, axes those of the first fully visible frame
  // (world axes rotated into that frame's pose), refined by the alignment.
  std::vector<Eigen::Vector3d> marker_body_m;
  int frames_used = 0;   // fully visible frames averaged
  int iterations = 0;
  // RMS distance of the aligned frames' markers from the mean layout (m).
  double rms_residual_m = 0.0;
};

// The mean shape of the body over the frames where every marker is seen
// (iterative generalised Procrustes without scale): start from the first fully
// visible frame, then repeat: rigidly fit (FitRigidTransform<3>) the current
// mean to every frame, bring each frame into the body frame with the inverse
// pose, average. Frames outside [first_frame, last_frame] are ignored
// (last_frame < 0: to the end). Returns false, with *error naming the body's
// labels, when no frame has every marker seen or the body has fewer than 3
// markers.
bool ComputeMeanLayout(const Recording& body, const MeanLayoutOptions& options,
                       MeanLayout* layout, std::string* error, int first_frame = 0,
                       int last_frame = -1);

}  // namespace mocap
