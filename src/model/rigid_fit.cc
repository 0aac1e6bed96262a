#include "mocap/model/rigid_fit.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/SVD>
#include <glog/logging.h>

namespace mocap {

bool FitRigidTransform(const std::vector<Eigen::Vector3d>& marker_body_m,
                       const std::vector<Eigen::Vector3d>& marker_world_m,
                       const std::vector<double>& weights, RigidFitResult* result) {
  CHECK(result != nullptr);
  const size_t n = marker_body_m.size();
  if (marker_world_m.size() != n || (!weights.empty() && weights.size() != n)) return false;
  double weight_sum = 0.0;
  int positive = 0;
  Eigen::Vector3d centroid_body = Eigen::Vector3d::Zero();
  Eigen::Vector3d centroid_world = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    CHECK(std::isfinite(w) && w >= 0.0) << "weight " << i << " is " << w;
    CHECK(marker_body_m[i].allFinite() && marker_world_m[i].allFinite()) << "point " << i;
    if (w <= 0.0) continue;
    ++positive;
    weight_sum += w;
    centroid_body += w * marker_body_m[i];
    centroid_world += w * marker_world_m[i];
  }
  if (positive < 3) return false;
  centroid_body /= weight_sum;
  centroid_world /= weight_sum;

  Eigen::Matrix3d cross = Eigen::Matrix3d::Zero();  // H = sum w (b - cb)(p - cw)^T
  double spread_body = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (w <= 0.0) continue;
    const Eigen::Vector3d b = marker_body_m[i] - centroid_body;
    cross += w * b * (marker_world_m[i] - centroid_world).transpose();
    spread_body += w * b.squaredNorm();
  }
  if (!(spread_body > 0.0)) return false;  // all body points coincide

  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, 1.0);
  result->reflection_fixed = false;
  if ((v * u.transpose()).determinant() < 0.0) {
    d.z() = -1.0;
    result->reflection_fixed = true;
  }
  const Eigen::Matrix3d rotation = v * d.asDiagonal() * u.transpose();
  result->T_world_body = Eigen::Isometry3d::Identity();
  result->T_world_body.linear() = rotation;
  result->T_world_body.translation() = centroid_world - rotation * centroid_body;
  result->singular_values = svd.singularValues();

  double sum_sq = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (w <= 0.0) continue;
    sum_sq += w * (result->T_world_body * marker_body_m[i] - marker_world_m[i]).squaredNorm();
  }
  result->rms_residual_m = std::sqrt(sum_sq / weight_sum);
  return true;
}

bool ComputeMeanLayout(const Recording& body, const MeanLayoutOptions& options,
                       MeanLayout* layout, std::string* error, int first_frame,
                       int last_frame) {
  CHECK(layout != nullptr && error != nullptr);
  const int num_markers = body.num_markers();
  std::ostringstream labels;
  for (int m = 0; m < num_markers; ++m) labels << (m ? "," : "") << body.labels()[m];
  if (num_markers < 3) {
    *error = "mean layout: the body (" + labels.str() + ") has " + std::to_string(num_markers) +
             " markers; a rigid layout needs at least 3";
    return false;
  }
  if (last_frame < 0 || last_frame >= body.num_frames()) last_frame = body.num_frames() - 1;
  first_frame = std::max(first_frame, 0);

  // The fully visible frames, each centred on its centroid.
  std::vector<std::vector<Eigen::Vector3d>> frames;
  for (int f = first_frame; f <= last_frame; ++f) {
    bool all_seen = true;
    for (int m = 0; m < num_markers && all_seen; ++m) all_seen = body.IsSeen(f, m);
    if (!all_seen) continue;
    std::vector<Eigen::Vector3d> points(num_markers);
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int m = 0; m < num_markers; ++m) centroid += body.Position(f, m);
    centroid /= num_markers;
    for (int m = 0; m < num_markers; ++m) points[m] = body.Position(f, m) - centroid;
    frames.push_back(std::move(points));
  }
  if (frames.empty()) {
    *error = "mean layout: no frame in [" + std::to_string(first_frame) + ", " +
             std::to_string(last_frame) + "] has every marker of the body (" + labels.str() +
             ") seen";
    return false;
  }

  std::vector<Eigen::Vector3d> mean = frames.front();
  const std::vector<double> no_weights;
  int iteration = 0;
  double rms = 0.0;
  for (iteration = 1; iteration <= std::max(1, options.max_iterations); ++iteration) {
    std::vector<Eigen::Vector3d> next(num_markers, Eigen::Vector3d::Zero());
    double sum_sq = 0.0;
    for (const auto& points : frames) {
      RigidFitResult fit;
      if (!FitRigidTransform(mean, points, no_weights, &fit)) {
        *error = "mean layout: the markers of the body (" + labels.str() +
                 ") coincide in a fully visible frame";
        return false;
      }
      const Eigen::Isometry3d T_body_world = fit.T_world_body.inverse();
      for (int m = 0; m < num_markers; ++m) {
        const Eigen::Vector3d in_body = T_body_world * points[m];
        next[m] += in_body;
        sum_sq += (in_body - mean[m]).squaredNorm();
      }
    }
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (auto& point : next) {
      point /= static_cast<double>(frames.size());
      centroid += point;
    }
    centroid /= num_markers;
    double max_move = 0.0;
    for (int m = 0; m < num_markers; ++m) {
      next[m] -= centroid;
      max_move = std::max(max_move, (next[m] - mean[m]).norm());
    }
    mean = std::move(next);
    rms = std::sqrt(sum_sq / (frames.size() * num_markers));
    if (max_move <= options.tolerance_m) break;
  }
  layout->marker_body_m = std::move(mean);
  layout->frames_used = static_cast<int>(frames.size());
  layout->iterations = std::min(iteration, std::max(1, options.max_iterations));
  layout->rms_residual_m = rms;
  return true;
}

}  // namespace mocap
