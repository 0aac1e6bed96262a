// The classic planar closed-form rigid fit, kept as the tests' oracle for
// FitRigidTransform<2> and FitPlanarPose: over the weighted centroids c_a of
// `from` and c_b of `to`, yaw = atan2(sum w (a - c_a) x (b - c_b),
// sum w (a - c_a) . (b - c_b)) and t = c_b - R(yaw) c_a.
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mocap {
namespace testing_util {

struct Atan2Fit {
  double yaw_rad = 0.0;
  Eigen::Vector2d t_to_from_m = Eigen::Vector2d::Zero();
};

// `weights` empty: all 1.
inline Atan2Fit Atan2PlanarFit(const std::vector<Eigen::Vector2d>& from,
                               const std::vector<Eigen::Vector2d>& to,
                               const std::vector<double>& weights = {}) {
  double weight_sum = 0.0;
  Eigen::Vector2d c_from = Eigen::Vector2d::Zero(), c_to = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < from.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    weight_sum += w;
    c_from += w * from[i];
    c_to += w * to[i];
  }
  c_from /= weight_sum;
  c_to /= weight_sum;
  double sum_cos = 0.0, sum_sin = 0.0;
  for (size_t i = 0; i < from.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    const Eigen::Vector2d a = from[i] - c_from, b = to[i] - c_to;
    sum_cos += w * a.dot(b);
    sum_sin += w * (a.x() * b.y() - a.y() * b.x());
  }
  Atan2Fit fit;
  fit.yaw_rad = std::atan2(sum_sin, sum_cos);
  fit.t_to_from_m = c_to - Eigen::Rotation2Dd(fit.yaw_rad) * c_from;
  return fit;
}

}  // namespace testing_util
}  // namespace mocap
