// Layout factors of the 3D window on the marker layout blocks marker_body_i [3]
// (x, y, z of marker i in the body frame, m; one block per marker). Used when
// WindowSmoother3dOptions::refine_layout is on (docs/formulation_3d.md).
//
// SpatialMarkerDistanceFactor (marker_distance_factor.h, the planar factor in 3D):
//   r = ( |marker_body_i - marker_body_j| - d_ij ) / stddev_m        (1 residual)
// parameter blocks (marker_body_i [3], marker_body_j [3]).
//
// SpatialLayoutGaugeFactor: observations and distances do not change when the
// body frame moves rigidly inside the constellation (l_i -> R l_i + t, the
// poses compensating): 6 gauge freedoms. The factor holds the frame to the
// calibrated layout l0 (a_i = l0_i - c0, c the centroid):
//   r = [ c(l) - c0 ;  rho0 * I0^-1 sum_i a_i x (l_i - c(l)) ] / stddev_m   (6 residuals)
// I0 = sum_i (|a_i|^2 I - a_i a_i^T) is the inertia tensor of l0, rho0 its rms
// radius. For l_i = Exp(phi) a_i + c the second part is rho0 * phi to first
// order (a rotation residual in metres); it is zero when l has no net rotation
// relative to l0 (the Tisserand condition) and is linear in l, so it leaves the
// shape free and has no singular point. It needs a non-collinear l0 (I0
// invertible). Parameter blocks: marker_body_0 [3], ..., marker_body_{M-1} [3].
#pragma once

#include <cmath>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Dense>
#include <glog/logging.h>

#include "cost_functions/marker_distance_factor.h"  // SpatialMarkerDistanceFactor
#include "cost_functions/whitening.h"

namespace mocap {

class SpatialLayoutGaugeFactor {
 public:
  // False when the layout is (nearly) collinear: its inertia tensor is then
  // singular and the rotation about the line is no gauge the layout can fix.
  static bool CanHold(const std::vector<Eigen::Vector3d>& marker_body0_m) {
    if (marker_body0_m.size() < 3) return false;
    const Eigen::Matrix3d inertia = Inertia(marker_body0_m, Centroid(marker_body0_m));
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(inertia);
    constexpr double kMinRatio = 1e-6;
    return eig.eigenvalues()(0) > kMinRatio * eig.eigenvalues()(2);
  }

  SpatialLayoutGaugeFactor(std::vector<Eigen::Vector3d> marker_body0_m, double stddev_m)
      : marker_body0_m_(std::move(marker_body0_m)), stddev_m_(stddev_m) {
    CHECK(CanHold(marker_body0_m_)) << "calibrated layout is collinear";
    centroid0_m_ = Centroid(marker_body0_m_);
    double sum_squared = 0.0;
    for (const Eigen::Vector3d& m : marker_body0_m_) sum_squared += (m - centroid0_m_).squaredNorm();
    const double rms_radius0_m = std::sqrt(sum_squared / marker_body0_m_.size());
    rotation_gain_ = rms_radius0_m * Inertia(marker_body0_m_, centroid0_m_).inverse();
  }

  template <typename T>
  bool operator()(T const* const* marker_body_m, T* residuals) const {
    using Vector3T = Eigen::Matrix<T, 3, 1>;
    const int n = static_cast<int>(marker_body0_m_.size());
    Vector3T centroid = Vector3T::Zero();
    for (int i = 0; i < n; ++i) centroid += Eigen::Map<const Vector3T>(marker_body_m[i]);
    centroid /= T(n);
    Vector3T moment = Vector3T::Zero();
    for (int i = 0; i < n; ++i) {
      const Vector3T a = (marker_body0_m_[i] - centroid0_m_).cast<T>();
      moment += a.cross(Eigen::Map<const Vector3T>(marker_body_m[i]) - centroid);
    }
    Eigen::Map<Eigen::Matrix<T, 6, 1>> r(residuals);
    r.template head<3>() = (centroid - centroid0_m_.cast<T>()) / T(stddev_m_);
    r.template tail<3>() = rotation_gain_.cast<T>() * moment / T(stddev_m_);
    return true;
  }

  // One parameter block of size 3 (marker in the body frame, m) per marker.
  static ceres::CostFunction* Create(const std::vector<Eigen::Vector3d>& marker_body0_m,
                                     double stddev_m) {
    CHECK_GT(stddev_m, 0.0);
    auto* cost = new ceres::DynamicAutoDiffCostFunction<SpatialLayoutGaugeFactor, 4>(
        new SpatialLayoutGaugeFactor(marker_body0_m, stddev_m));
    for (size_t i = 0; i < marker_body0_m.size(); ++i) {
      cost->AddParameterBlock(3 /* marker i in body frame (x, y, z m) */);
    }
    cost->SetNumResiduals(6 /* centroid (x, y, z m), rotation (3, m), whitened */);
    return cost;
  }

 private:
  static Eigen::Vector3d Centroid(const std::vector<Eigen::Vector3d>& points) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : points) sum += p;
    return sum / static_cast<double>(points.size());
  }
  static Eigen::Matrix3d Inertia(const std::vector<Eigen::Vector3d>& points,
                                 const Eigen::Vector3d& centroid) {
    Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& p : points) {
      const Eigen::Vector3d a = p - centroid;
      inertia += a.squaredNorm() * Eigen::Matrix3d::Identity() - a * a.transpose();
    }
    return inertia;
  }

  const std::vector<Eigen::Vector3d> marker_body0_m_;
  Eigen::Vector3d centroid0_m_;
  Eigen::Matrix3d rotation_gain_;  // rho0 * I0^-1, m
  const double stddev_m_;
};

}  // namespace mocap
