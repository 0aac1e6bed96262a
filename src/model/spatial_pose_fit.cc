#include "mocap/model/spatial_pose_fit.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <Eigen/Dense>

#include "mocap/model/rigid_fit.h"

namespace mocap {
namespace {

// The layout points and seen positions of the markers seen in a frame.
void SeenMarkerPoints(const RigidBody& body, const Frame& frame,
                      std::vector<Eigen::Vector3d>* body_points,
                      std::vector<Eigen::Vector3d>* world_points) {
  for (int i = 0; i < body.num_markers() && i < static_cast<int>(frame.marker_world_m.size());
       ++i) {
    const std::optional<Eigen::Vector3d>& seen = frame.marker_world_m[i];
    if (!seen || !seen->allFinite()) continue;
    body_points->push_back(body.marker_body_m(i));
    world_points->push_back(*seen);
  }
}

// Centroid and scatter (mean outer product about the centroid) of points.
struct PointScatter {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
};

PointScatter ScatterOf(const std::vector<Eigen::Vector3d>& points) {
  PointScatter s;
  for (const Eigen::Vector3d& p : points) s.centroid += p;
  s.centroid /= static_cast<double>(points.size());
  for (const Eigen::Vector3d& p : points) {
    s.scatter += (p - s.centroid) * (p - s.centroid).transpose();
  }
  s.scatter /= static_cast<double>(points.size());
  return s;
}

std::string FramePrefix(const Frame& frame) {
  return "frame " + std::to_string(frame.frame_index) + ": ";
}

}  // namespace

bool FitSpatialPose(const RigidBody& body, const Frame& frame, Eigen::Vector3d* position_world_m,
                    Eigen::Quaterniond* q_world_body, double* rms_residual_m, std::string* error) {
  std::vector<Eigen::Vector3d> body_points, world_points;
  SeenMarkerPoints(body, frame, &body_points, &world_points);
  if (body_points.size() < 3) {
    *error = FramePrefix(frame) + std::to_string(body_points.size()) +
             " markers seen, a spatial pose needs 3";
    return false;
  }
  // RMS distance of the body points from their principal line: the square
  // root of the two smaller eigenvalues' sum of their scatter matrix.
  const Eigen::Vector3d eigenvalues =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(ScatterOf(body_points).scatter,
                                                     Eigen::EigenvaluesOnly)
          .eigenvalues();  // increasing
  const double off_line_rms_m = std::sqrt(std::max(0.0, eigenvalues(0) + eigenvalues(1)));
  if (!(off_line_rms_m >= kMinOffLineRmsForSpatialFitM)) {
    char detail[160];
    std::snprintf(detail, sizeof(detail),
                  "the %zu markers seen are nearly collinear (%.1f mm RMS from their line, "
                  "%.0f mm needed): the rotation about their line is not determined",
                  body_points.size(), 1e3 * off_line_rms_m, 1e3 * kMinOffLineRmsForSpatialFitM);
    *error = FramePrefix(frame) + detail;
    return false;
  }
  RigidFit3d fit;  // body -> world
  if (!FitRigidTransform<3>(body_points, world_points, {}, &fit)) {
    *error = FramePrefix(frame) + "the rigid fit failed";
    return false;
  }
  *position_world_m = fit.t_to_from_m;
  *q_world_body = Eigen::Quaterniond(fit.R_to_from).normalized();
  if (rms_residual_m != nullptr) *rms_residual_m = fit.rms_residual_m;
  return true;
}

bool AlignSpatialPoseToSeenLine(const RigidBody& body, const Frame& frame,
                                const Eigen::Quaterniond& predicted_q_world_body,
                                Eigen::Vector3d* position_world_m, Eigen::Quaterniond* q_world_body,
                                double* rms_residual_m, std::string* error,
                                Eigen::Vector3d* line_direction_body) {
  std::vector<Eigen::Vector3d> body_points, world_points;
  SeenMarkerPoints(body, frame, &body_points, &world_points);
  if (body_points.size() < 2) {
    *error = FramePrefix(frame) + std::to_string(body_points.size()) +
             " markers seen, a line needs 2";
    return false;
  }
  const PointScatter body_scatter = ScatterOf(body_points);
  const PointScatter world_scatter = ScatterOf(world_points);
  // The principal directions of the two point sets (largest scatter).
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> body_eigen(body_scatter.scatter);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> world_eigen(world_scatter.scatter);
  if (!(body_eigen.eigenvalues()(2) > 1e-12)) {
    *error = FramePrefix(frame) + "the seen markers' layout points coincide";
    return false;
  }
  const Eigen::Vector3d& body_centroid = body_scatter.centroid;
  const Eigen::Vector3d& world_centroid = world_scatter.centroid;
  const Eigen::Vector3d body_direction = body_eigen.eigenvectors().col(2);
  if (line_direction_body != nullptr) *line_direction_body = body_direction;
  Eigen::Vector3d world_direction = world_eigen.eigenvectors().col(2);
  // The same order of the markers along both lines.
  double order = 0.0;
  for (size_t k = 0; k < body_points.size(); ++k) {
    order += (body_points[k] - body_centroid).dot(body_direction) *
             (world_points[k] - world_centroid).dot(world_direction);
  }
  if (order < 0.0) world_direction = -world_direction;
  const Eigen::Quaterniond turn =
      Eigen::Quaterniond::FromTwoVectors(predicted_q_world_body * body_direction, world_direction);
  *q_world_body = (turn * predicted_q_world_body).normalized();
  *position_world_m = world_centroid - *q_world_body * body_centroid;
  if (rms_residual_m != nullptr) {
    double sum_sq = 0.0;
    for (size_t k = 0; k < body_points.size(); ++k) {
      const Eigen::Vector3d posed = *position_world_m + *q_world_body * body_points[k];
      sum_sq += (posed - world_points[k]).squaredNorm();
    }
    *rms_residual_m = std::sqrt(sum_sq / static_cast<double>(body_points.size()));
  }
  return true;
}

}  // namespace mocap
