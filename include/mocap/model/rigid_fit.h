// Closed-form least-squares rigid fit (Kabsch / Umeyama without scale) of a
// body-frame marker layout to seen world points, and the mean layout of a body
// over its fully visible frames.
//
// Fit: find R (a proper rotation, det R = +1) and t minimising
//   sum_i w_i | R * marker_body_m[i] + t - marker_world_m[i] |^2.
// With the weighted centroids c_b, c_w and the cross-covariance
//   H = sum_i w_i (b_i - c_b)(p_i - c_w)^T = U S V^T,
// R = V diag(1, 1, d) U^T with d = sign(det(V U^T)) (the reflection fix: when the
// best orthogonal matrix is a reflection, the direction of the smallest
// singular value is flipped), and t = c_w - R c_b.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"

namespace mocap {

struct RigidFitResult {
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  // Weighted RMS of the residuals |T_world_body * marker_body_m - marker_world_m| (m).
  double rms_residual_m = 0.0;
  // Singular values of H, largest first. s[1] / s[0] near 0 means the points
  // are (nearly) collinear and the rotation about their line is poorly
  // determined (it is still a proper rotation).
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();
  // True when the unconstrained optimum was a reflection and was fixed.
  bool reflection_fixed = false;
};

// Fits T_world_body. `weights` may be empty (all 1) or one non-negative weight
// per point. Returns false when fewer than 3 points have a positive weight, when
// the inputs differ in size, or when the body points all coincide. Programmer
// errors (negative or non-finite weights, non-finite points) are CHECKed.
bool FitRigidTransform(const std::vector<Eigen::Vector3d>& marker_body_m,
                       const std::vector<Eigen::Vector3d>& marker_world_m,
                       const std::vector<double>& weights, RigidFitResult* result);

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
// visible frame, then repeat: Kabsch-align the current mean to every frame,
// bring each frame into the body frame with the inverse pose, average. Frames
// outside [first_frame, last_frame] are ignored (last_frame < 0: to the end).
// Returns false, with *error naming the body's labels, when no frame has
// every marker seen or the body has fewer than 3 markers.
bool ComputeMeanLayout(const Recording& body, const MeanLayoutOptions& options,
                       MeanLayout* layout, std::string* error, int first_frame = 0,
                       int last_frame = -1);

}  // namespace mocap
