// Spatial pose of a rigid body from the markers seen in one frame: the
// closed-form rigid fit (FitRigidTransform<3>), and the line alignment for
// markers on one line. Used by every spatial estimator (EKF, window) to
// initialise and re-anchor.
#pragma once

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mocap/core/recording.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

// The seen markers of a frame determine the rotation about their line only
// when their body points stand off it: the RMS distance of the points from
// their principal line must be at least this. With 1 mm marker noise and three
// markers, 5 mm of lever still gives the roll to about 0.1 rad; a box's markers
// along one edge (0.1-2 mm off their line in Vicon.c3d's `boite`) do not, and
// their fit's roll is arbitrary.
constexpr double kMinOffLineRmsForSpatialFitM = 0.005;

// Pose of the body from the seen markers of a frame (>= 3, not collinear): the
// closed-form least-squares rigid fit FitRigidTransform<3>. False with *error when fewer are seen,
// when their body points are within kMinOffLineRmsForSpatialFitM of a line
// (the rotation about it is not determined), or when the fit fails.
bool FitSpatialPose(const RigidBody& body, const Frame& frame, Eigen::Vector3d* position_world_m,
                    Eigen::Quaterniond* q_world_body, double* rms_residual_m, std::string* error);

// For seen markers that FitSpatialPose refuses because they lie on one line
// (two, or more nearly collinear; at least two): the pose nearest a predicted
// orientation that puts the layout's line of those markers onto the seen line. The
// smallest rotation turns the predicted line direction onto the seen one (the
// rotation about the line stays the prediction's), and the translation puts the
// markers' body centroid on their seen centroid. *rms_residual_m: RMS distance
// of the seen markers from their posed layout points; *line_direction_body
// (optional): the unit direction of their line in the body frame. False with
// *error when fewer than two markers are seen or their body points coincide.
bool AlignSpatialPoseToSeenLine(const RigidBody& body, const Frame& frame,
                                const Eigen::Quaterniond& predicted_q_world_body,
                                Eigen::Vector3d* position_world_m, Eigen::Quaterniond* q_world_body,
                                double* rms_residual_m, std::string* error,
                                Eigen::Vector3d* line_direction_body = nullptr);

}  // namespace mocap
