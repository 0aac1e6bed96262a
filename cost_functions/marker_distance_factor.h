// Rigid-body layout factors on the marker layout blocks marker_body_i [2] (the
// distance factor also in 3D: MarkerDistanceFactorOf<3>, blocks [3])
// (x_m, y_m of marker i in the body frame; one block per marker).
//
// MarkerDistanceFactor: the known (measured or calibrated) distance d_ij
// between markers i and j,
//   r = ( |marker_body_i - marker_body_j| - d_ij ) / stddev_m       (1 residual)
// parameter blocks (marker_body_i [2], marker_body_j [2]). The norm is not
// differentiable where the two markers coincide; there (|.| < 1e-12 m) the
// residual is -d_ij / stddev_m with a zero Jacobian (a subgradient), so
// Evaluate stays finite. The layout is initialised from the RigidBody and is
// never coincident in practice.
//
// LayoutGaugeFactor: the observations and distances are invariant to moving
// the body frame rigidly inside the marker constellation (3 gauge freedoms:
// the body point P and the heading). This factor holds the frame to the
// calibrated layout marker_body0_i:
//   r = [ c(l) - c(l0) ; rho0 * theta(l0 -> l) ] / stddev_m          (3 residuals)
// with c the centroid of the layout, rho0 the rms radius of l0 about c(l0)
// (so the rotation residual is in metres) and theta = atan2(sum (l0_i - c0) x
// (l_i - c), sum (l0_i - c0) . (l_i - c)) the best-fit rotation from l0 to l.
// Parameter blocks: marker_body_0 [2], ..., marker_body_{M-1} [2].
#pragma once

#include <cmath>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <Eigen/Core>
#include <glog/logging.h>

#include "cost_functions/whitening.h"

namespace mocap {

// The distance factor for layouts of kDim (2: planar, 3: spatial) coordinates.
template <int kDim>
class MarkerDistanceFactorOf {
 public:
  static constexpr double kCoincidentM = 1e-12;

  MarkerDistanceFactorOf(double distance_m, double stddev_m)
      : distance_m_(distance_m), stddev_m_(stddev_m) {}

  template <typename T>
  bool operator()(const T* const marker_body_i, const T* const marker_body_j,
                  T* residual) const {
    using std::sqrt;
    const Eigen::Map<const Eigen::Matrix<T, kDim, 1>> li(marker_body_i);
    const Eigen::Map<const Eigen::Matrix<T, kDim, 1>> lj(marker_body_j);
    const T squared = (li - lj).squaredNorm();
    if (ScalarPart(squared) < kCoincidentM * kCoincidentM) {
      residual[0] = T(-distance_m_ / stddev_m_);  // zero Jacobian: a subgradient
      return true;
    }
    residual[0] = (sqrt(squared) - T(distance_m_)) / T(stddev_m_);
    return true;
  }

  static ceres::CostFunction* Create(double distance_m, double stddev_m) {
    CHECK_GT(stddev_m, 0.0);
    return new ceres::AutoDiffCostFunction<MarkerDistanceFactorOf,
                                           1 /* distance error, whitened */,
                                           kDim /* marker i in body frame, m */,
                                           kDim /* marker j in body frame, m */>(
        new MarkerDistanceFactorOf(distance_m, stddev_m));
  }

 private:
  const double distance_m_;
  const double stddev_m_;
};

using MarkerDistanceFactor = MarkerDistanceFactorOf<2>;         // planar: marker_body_i [2]
using SpatialMarkerDistanceFactor = MarkerDistanceFactorOf<3>;  // spatial: marker_body_i [3]

class LayoutGaugeFactor {
 public:
  LayoutGaugeFactor(std::vector<Eigen::Vector2d> marker_body0_m, double stddev_m)
      : marker_body0_m_(std::move(marker_body0_m)), stddev_m_(stddev_m) {
    CHECK_GE(marker_body0_m_.size(), 2u);
    centroid0_m_.setZero();
    for (const Eigen::Vector2d& m : marker_body0_m_) centroid0_m_ += m;
    centroid0_m_ /= static_cast<double>(marker_body0_m_.size());
    double sum_squared = 0.0;
    for (const Eigen::Vector2d& m : marker_body0_m_) sum_squared += (m - centroid0_m_).squaredNorm();
    rms_radius0_m_ = std::sqrt(sum_squared / marker_body0_m_.size());
    CHECK_GT(rms_radius0_m_, 0.0) << "calibrated layout has coincident markers";
  }

  template <typename T>
  bool operator()(T const* const* marker_body_m, T* residuals) const {
    using std::atan2;
    const int n = static_cast<int>(marker_body0_m_.size());
    T cx(0.0), cy(0.0);
    for (int i = 0; i < n; ++i) {
      cx += marker_body_m[i][0];
      cy += marker_body_m[i][1];
    }
    cx /= T(n);
    cy /= T(n);
    T cross(0.0), dot(0.0);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d a = marker_body0_m_[i] - centroid0_m_;
      const T bx = marker_body_m[i][0] - cx;
      const T by = marker_body_m[i][1] - cy;
      cross += T(a.x()) * by - T(a.y()) * bx;
      dot += T(a.x()) * bx + T(a.y()) * by;
    }
    residuals[0] = (cx - T(centroid0_m_.x())) / T(stddev_m_);
    residuals[1] = (cy - T(centroid0_m_.y())) / T(stddev_m_);
    residuals[2] = T(rms_radius0_m_) * atan2(cross, dot) / T(stddev_m_);
    return true;
  }

  // One parameter block of size 2 (marker in the body frame, m) per marker.
  static ceres::CostFunction* Create(const std::vector<Eigen::Vector2d>& marker_body0_m,
                                     double stddev_m) {
    CHECK_GT(stddev_m, 0.0);
    auto* cost = new ceres::DynamicAutoDiffCostFunction<LayoutGaugeFactor, 4>(
        new LayoutGaugeFactor(marker_body0_m, stddev_m));
    for (size_t i = 0; i < marker_body0_m.size(); ++i) {
      cost->AddParameterBlock(2 /* marker i in body frame (x m, y m) */);
    }
    cost->SetNumResiduals(3 /* centroid (x m, y m), rotation (m), whitened */);
    return cost;
  }

 private:
  const std::vector<Eigen::Vector2d> marker_body0_m_;
  Eigen::Vector2d centroid0_m_;
  double rms_radius0_m_ = 0.0;
  const double stddev_m_;
};

}  // namespace mocap
