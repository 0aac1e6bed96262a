// The one closed-form rigid fit (FitRigidTransform<kDim>, 2D and 3D, see the
// header) and the mean layout of a body built on it.
#include "mocap/model/rigid_fit.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/SVD>
#include <glog/logging.h>

namespace mocap {

template <int kDim>
bool FitRigidTransform(const std::vector<Eigen::Matrix<double, kDim, 1>>& points_from_m,
                       const std::vector<Eigen::Matrix<double, kDim, 1>>& points_to_m,
                       const std::vector<double>& weights, RigidFit<kDim>* result) {
  using Vector = typename RigidFit<kDim>::Vector;
  using Matrix = typename RigidFit<kDim>::Matrix;
  CHECK(result != nullptr);
  *result = RigidFit<kDim>();
  const size_t n = points_from_m.size();
  if (points_to_m.size() != n || (!weights.empty() && weights.size() != n)) {
    result->failure = RigidFitFailure::kSizeMismatch;
    return false;
  }
  const auto weight = [&weights](size_t i) { return weights.empty() ? 1.0 : weights[i]; };
  double weight_sum = 0.0;
  Vector centroid_from = Vector::Zero();
  Vector centroid_to = Vector::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    CHECK(std::isfinite(w) && w >= 0.0) << "weight " << i << " is " << w;
    if (w <= 0.0) continue;
    if (!points_from_m[i].allFinite() || !points_to_m[i].allFinite()) {
      result->failure = RigidFitFailure::kNonFinitePoint;
      return false;
    }
    ++result->num_points;
    weight_sum += w;
    centroid_from += w * points_from_m[i];
    centroid_to += w * points_to_m[i];
  }
  if (result->num_points < RigidFit<kDim>::kMinPoints) {
    result->failure = RigidFitFailure::kTooFewPoints;
    return false;
  }
  centroid_from /= weight_sum;
  centroid_to /= weight_sum;

  Matrix cross = Matrix::Zero();  // H = sum w (a - c_from)(b - c_to)^T
  double spread_from_m2 = 0.0;    // sum w |a - c_from|^2
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    if (w <= 0.0) continue;
    const Vector a = points_from_m[i] - centroid_from;
    cross += w * a * (points_to_m[i] - centroid_to).transpose();
    spread_from_m2 += w * a.squaredNorm();
  }
  if (!(spread_from_m2 / weight_sum >= kMinRigidFitSpreadRmsM * kMinRigidFitSpreadRmsM)) {
    result->failure = RigidFitFailure::kCoincidentPoints;
    return false;
  }

  // The SVD and the reflection fix, for both dimensions.
  const Eigen::JacobiSVD<Matrix> svd(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Matrix& u = svd.matrixU();
  const Matrix& v = svd.matrixV();
  result->singular_values = svd.singularValues();
  Vector d = Vector::Ones();
  if ((v * u.transpose()).determinant() < 0.0) {
    d(kDim - 1) = -1.0;
    constexpr double kNegligibleSingularValue = 1e-12;  // relative to the largest
    result->reflection_fixed = result->singular_values(kDim - 1) >
                               kNegligibleSingularValue * result->singular_values(0);
  }
  result->R_to_from = v * d.asDiagonal() * u.transpose();
  result->t_to_from_m = centroid_to - result->R_to_from * centroid_from;

  double sum_sq_m2 = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    if (w <= 0.0) continue;
    sum_sq_m2 += w * (result->Apply(points_from_m[i]) - points_to_m[i]).squaredNorm();
  }
  result->rms_residual_m = std::sqrt(sum_sq_m2 / weight_sum);
  return true;
}

template bool FitRigidTransform<2>(const std::vector<Eigen::Vector2d>&,
                                   const std::vector<Eigen::Vector2d>&, const std::vector<double>&,
                                   RigidFit<2>*);
template bool FitRigidTransform<3>(const std::vector<Eigen::Vector3d>&,
                                   const std::vector<Eigen::Vector3d>&, const std::vector<double>&,
                                   RigidFit<3>*);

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
      RigidFit3d fit;
      if (!FitRigidTransform<3>(mean, points, no_weights, &fit)) {
        *error = "mean layout: the markers of the body (" + labels.str() +
                 ") coincide in a fully visible frame";
        return false;
      }
      const Eigen::Isometry3d T_body_world = fit.T_to_from().inverse();  // fit: body -> world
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
