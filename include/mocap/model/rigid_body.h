// A rigid marker cluster: marker labels and their layout in the body frame.
//
// Body frame conventions (planar bodies, the paper's truck):
// - the origin is the body point P. The default (every factory below) is the
//   layout centroid; WithOriginAt() moves it to the paper's P = a M1 + b M2 + c M3
//   (affine weights, a + b + c = 1; --origin_weights, ParseOriginWeights). On the
//   default simulated truck the marker centroid lies above the rear axle, so the
//   centroid is also the point whose velocity is along the heading, as the
//   paper's kinematics assume; where it does not (the truck simulator's
//   marker_centroid_x_m, _y_m), the truck model is wrong at that point by the
//   lever arm, unless the weights put P over the axle.
// - the x axis is the heading (direction of travel) when the layout came from
//   Calibrate() with align_x_with_motion, or from the simulator; FromDistances()
//   puts marker 0 -> marker 1 along +x and marker 2 on the +y side.
// - planar layouts keep each marker's height in z (0 for planar data).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "mocap/core/recording.h"

namespace mocap {

// T_world_body in the plane: body point P at (x_m, y_m), body x axis at yaw_rad.
struct PlanarPose {
  double x_m = 0.0;
  double y_m = 0.0;
  double yaw_rad = 0.0;
};

struct RigidBodyCalibrationOptions {
  // Planar layout from x, y (heights kept as the median z); false: full 3D layout.
  bool planar = true;
  // Frames with every marker seen that are needed for the complete-frame path.
  // With fewer, the layout is calibrated from the partially seen frames when
  // allow_partial_frames (else it is an error).
  int min_complete_frames = 10;
  // At most this many complete (or, on the partial path, usable) frames are
  // used (evenly subsampled).
  int max_complete_frames = 3000;
  // Partial path: frames with at least 3 (3D) or 2 (planar) markers seen.
  bool allow_partial_frames = true;
  // Usable partial frames needed (and kept after the outlier rejection).
  int min_partial_frames = 10;
  // Alternating refinement of the partial path (pose of each frame from its seen
  // markers, then each marker as the mean of R^T (p - t) over its frames): at
  // most this many iterations, stopping when no marker moves more than
  // partial_tolerance_m.
  int partial_refinement_iterations = 100;
  double partial_tolerance_m = 1e-8;
  // Generalized Procrustes refinement iterations after the median-distance MDS start.
  int refinement_iterations = 5;
  // Frames whose RMS fit residual exceeds this after the first pass are dropped
  // from the refinement (mislabelled or reflected markers).
  double outlier_residual_m = 0.01;
  // Planar only: rotate the layout so that +x is the mean direction of travel of
  // the body point (needs motion; left unrotated when the body barely moves).
  bool align_x_with_motion = true;
  // Body displacement over which a direction-of-travel sample is taken.
  double min_travel_for_heading_m = 0.02;
};

class RigidBody {
 public:
  RigidBody() = default;

  // A layout given in the body frame (kept as given: no re-centring).
  static bool FromLayout(std::vector<std::string> labels, std::vector<Eigen::Vector3d> marker_body_m,
                         RigidBody* body, std::string* error);
  // Planar layout from the inter-marker distances (n x n symmetric, zero diagonal),
  // for example the paper's measured distances: classical multidimensional scaling,
  // origin at the centroid, marker 0 -> marker 1 along +x, marker 2 at y > 0.
  static bool FromDistances(std::vector<std::string> labels, const Eigen::MatrixXd& distance_m,
                            RigidBody* body, std::string* error);
  // From the frames of a body recording (only this body's markers, in the body's
  // label order) where all markers are seen: median inter-marker distances, MDS,
  // the reflection chosen by the data, then Procrustes refinement without the
  // outlier frames. Origin at the centroid. A 3D layout (planar = false) needs
  // at least 3 markers. Each pose fit is FitRigidTransform<2 or 3>.
  // When fewer than min_complete_frames frames have every marker seen (and
  // allow_partial_frames), the frames where at least 3 (3D) or 2 (planar)
  // markers are seen are used instead: median distances over the frames where
  // both markers of a pair are seen, an MDS start (or, when some pair is never
  // seen together, a start built by chaining frames that share enough markers),
  // then alternating refinement with the same outlier rejection. It fails with
  // an error naming the markers when a marker is never seen in such a frame, or
  // when the frames do not fix the layout (two groups of markers that no frame
  // links by >= 3 (3D) or >= 2 (planar) shared markers, e.g. a pair never seen
  // together whose relative position nothing else fixes).
  static bool Calibrate(const Recording& body_recording, const RigidBodyCalibrationOptions& options,
                        RigidBody* body, std::string* error);

  int num_markers() const { return static_cast<int>(labels_.size()); }
  const std::vector<std::string>& labels() const { return labels_; }
  const Eigen::Vector3d& marker_body_m(int i) const { return marker_body_m_[i]; }
  const std::vector<Eigen::Vector3d>& markers_body_m() const { return marker_body_m_; }
  // The layout as a model's marker blocks hold it: the first kDim coordinates
  // of each marker in the body frame (kDim 2: planar bodies, x and y), m.
  template <int kDim>
  std::vector<Eigen::Matrix<double, kDim, 1>> LayoutHead() const {
    std::vector<Eigen::Matrix<double, kDim, 1>> layout;
    layout.reserve(marker_body_m_.size());
    for (const Eigen::Vector3d& m : marker_body_m_) layout.push_back(m.template head<kDim>());
    return layout;
  }
  double distance_m(int i, int j) const { return (marker_body_m_[i] - marker_body_m_[j]).norm(); }
  // Planar direction of marker j seen from marker i in the body frame (the
  // paper's fixed body angle), rad.
  double BodyAngleRad(int i, int j) const;
  Eigen::Vector3d Centroid() const;

  // The same body with its origin at sum_i weights[i] * marker_i (weights sum to 1:
  // the paper's P = a M1 + b M2 + c M3). planar: the origin moves in the
  // layout's x-y plane only and the markers keep their heights (a planar body's
  // point is on the ground plane under them); spatial (planar = false): the
  // origin is P itself. False when the sizes differ or the sum is not 1.
  bool WithOriginAt(const Eigen::VectorXd& weights, bool planar, RigidBody* moved,
                    std::string* error) const;
  // The planar form at the centroid (a 3D layout from Calibrate is centred already).
  RigidBody WithOriginAtCentroid() const;
  // The same body with its layout rotated by yaw_rad about z (marker_body' = Rz marker_body).
  RigidBody RotatedAboutZ(double yaw_rad) const;

 private:
  std::vector<std::string> labels_;
  std::vector<Eigen::Vector3d> marker_body_m_;
};

// The body point weights "a,b,c" (--origin_weights: P = a M1 + b M2 + c M3), one
// finite number per marker, summing to 1 within 1e-6 (decimal rounding; they are
// then scaled to sum to exactly 1, as WithOriginAt needs); empty text: the centroid
// (1/n each). False with *error naming the item otherwise.
bool ParseOriginWeights(const std::string& text, int num_markers, Eigen::VectorXd* weights,
                        std::string* error);

// Closed-form least-squares planar fit (FitRigidTransform<2>, proper rotation)
// of the body's x, y to the markers seen in `frame` (frame.marker_world_m in
// the body's label order; a non-finite position counts as not seen). Needs at
// least 2 seen markers whose layout points do not coincide; false with *error
// otherwise.
bool FitPlanarPose(const RigidBody& body, const Frame& frame, PlanarPose* T_world_body,
                   std::string* error);
// RMS of the planar residuals of the seen markers for a pose, m.
double PlanarFitRmsM(const RigidBody& body, const Frame& frame, const PlanarPose& T_world_body);

// Marker `marker` in the world for a planar pose: (R(yaw) b_xy + P, b_z).
Eigen::Vector3d MarkerWorldPlanar(const RigidBody& body, const PlanarPose& T_world_body, int marker);

}  // namespace mocap
