// Rigid-body layout factors on the marker layout blocks marker_body_i [kDim]
// (kDim = 2: x_m, y_m of marker i in the body frame, planar bodies; kDim = 3:
// x, y, z, spatial bodies; one block per marker). One template per factor for
// both: MarkerDistanceFactorOf<kDim>, LayoutGaugeFactorOf<kDim>.
//
// MarkerDistanceFactor: the known (measured or calibrated) distance d_ij
// between markers i and j,
//   r = ( |marker_body_i - marker_body_j| - d_ij ) / stddev_m       (1 residual)
// parameter blocks (marker_body_i [kDim], marker_body_j [kDim]). The norm is not
// differentiable where the two markers coincide; there (|.| < 1e-12 m) the
// residual is -d_ij / stddev_m with a zero Jacobian (a subgradient), so
// Evaluate stays finite. The layout is initialised from the RigidBody and is
// never coincident in practice.
//
// LayoutGaugeFactor: the observations and distances do not change when the
// body frame moves rigidly inside the marker constellation (l_i -> R l_i + t,
// the poses compensating): 3 gauge freedoms in 2D (the body point and the
// heading), 6 in 3D. The factor holds the frame to the calibrated layout l0
// (a_i = l0_i - c0, c the centroid):
//   r = [ c(l) - c0 ;  rho0 * I0^-1 sum_i a_i x (l_i - c(l)) ] / stddev_m
// (kDim + 1 residuals in 2D, where a x b is the scalar a_x b_y - a_y b_x and
// I0 = sum_i |a_i|^2; 6 in 3D, I0 = sum_i (|a_i|^2 I - a_i a_i^T) the inertia
// tensor of l0); rho0 is the rms radius of l0. For l_i = R(phi) a_i + c the
// second part is rho0 * phi to first order (rho0 sin(phi) exactly in 2D): a
// rotation residual in metres. It is zero when l has no net rotation relative
// to l0 (the Tisserand condition) and is linear in l, so it leaves the shape
// free and has no singular point. It needs l0 to hold the rotation (CanHold:
// 2 distinct markers in 2D, 3 non-collinear in 3D). Parameter blocks:
// marker_body_0 [kDim], ..., marker_body_{M-1} [kDim].
#pragma once

#include <cmath>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Dense>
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

// The gauge factor for layouts of kDim (2: planar, 3: spatial) coordinates.
template <int kDim>
class LayoutGaugeFactorOf {
 public:
  using Vector = Eigen::Matrix<double, kDim, 1>;
  static constexpr int kRotationDim = kDim == 2 ? 1 : 3;
  static constexpr int kNumResiduals = kDim + kRotationDim;

  // False when the layout cannot hold the rotation gauge: fewer than 2 markers
  // in 2D, or fewer than 3 or (nearly) collinear ones in 3D (the inertia
  // tensor is then singular: the rotation about the line is no gauge).
  static bool CanHold(const std::vector<Vector>& marker_body0_m) {
    if (marker_body0_m.size() < (kDim == 2 ? 2u : 3u)) return false;
    const Eigen::Matrix<double, kRotationDim, kRotationDim> inertia =
        Inertia(marker_body0_m, Centroid(marker_body0_m));
    if constexpr (kDim == 2) {
      return inertia(0, 0) > 0.0;
    } else {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(inertia);
      constexpr double kMinRatio = 1e-6;
      return eig.eigenvalues()(0) > kMinRatio * eig.eigenvalues()(2);
    }
  }

  LayoutGaugeFactorOf(std::vector<Vector> marker_body0_m, double stddev_m)
      : marker_body0_m_(std::move(marker_body0_m)), stddev_m_(stddev_m) {
    CHECK(CanHold(marker_body0_m_)) << "calibrated layout cannot hold the gauge (coincident or collinear)";
    centroid0_m_ = Centroid(marker_body0_m_);
    double sum_squared = 0.0;
    for (const Vector& m : marker_body0_m_) sum_squared += (m - centroid0_m_).squaredNorm();
    const double rms_radius0_m = std::sqrt(sum_squared / marker_body0_m_.size());
    rotation_gain_ = rms_radius0_m * Inertia(marker_body0_m_, centroid0_m_).inverse();
  }

  template <typename T>
  bool operator()(T const* const* marker_body_m, T* residuals) const {
    using VectorT = Eigen::Matrix<T, kDim, 1>;
    using RotationT = Eigen::Matrix<T, kRotationDim, 1>;
    const int n = static_cast<int>(marker_body0_m_.size());
    VectorT centroid = VectorT::Zero();
    for (int i = 0; i < n; ++i) centroid += Eigen::Map<const VectorT>(marker_body_m[i]);
    centroid /= T(n);
    RotationT moment = RotationT::Zero();
    for (int i = 0; i < n; ++i) {
      const VectorT a = (marker_body0_m_[i] - centroid0_m_).template cast<T>();
      moment += Cross(a, VectorT(Eigen::Map<const VectorT>(marker_body_m[i]) - centroid));
    }
    Eigen::Map<Eigen::Matrix<T, kNumResiduals, 1>> r(residuals);
    r.template head<kDim>() = (centroid - centroid0_m_.template cast<T>()) / T(stddev_m_);
    r.template tail<kRotationDim>() = rotation_gain_.template cast<T>() * moment / T(stddev_m_);
    return true;
  }

  // One parameter block of size kDim (marker in the body frame, m) per marker.
  static ceres::CostFunction* Create(const std::vector<Vector>& marker_body0_m, double stddev_m) {
    CHECK_GT(stddev_m, 0.0);
    auto* cost = new ceres::DynamicAutoDiffCostFunction<LayoutGaugeFactorOf, 4>(
        new LayoutGaugeFactorOf(marker_body0_m, stddev_m));
    for (size_t i = 0; i < marker_body0_m.size(); ++i) {
      cost->AddParameterBlock(kDim /* marker i in body frame, m */);
    }
    cost->SetNumResiduals(kNumResiduals /* centroid (m), rotation (m), whitened */);
    return cost;
  }

 private:
  // The cross product a x b: a scalar (the z component) in 2D.
  template <typename T>
  static Eigen::Matrix<T, kRotationDim, 1> Cross(const Eigen::Matrix<T, kDim, 1>& a,
                                                 const Eigen::Matrix<T, kDim, 1>& b) {
    if constexpr (kDim == 2) {
      return Eigen::Matrix<T, 1, 1>(a.x() * b.y() - a.y() * b.x());
    } else {
      return a.cross(b);
    }
  }
  static Vector Centroid(const std::vector<Vector>& points) {
    Vector sum = Vector::Zero();
    for (const Vector& p : points) sum += p;
    return sum / static_cast<double>(points.size());
  }
  // sum_i (|a_i|^2 I - a_i a_i^T), a_i = p_i - centroid; in 2D its z-z entry sum_i |a_i|^2.
  static Eigen::Matrix<double, kRotationDim, kRotationDim> Inertia(const std::vector<Vector>& points,
                                                                  const Vector& centroid) {
    Eigen::Matrix<double, kRotationDim, kRotationDim> inertia =
        Eigen::Matrix<double, kRotationDim, kRotationDim>::Zero();
    for (const Vector& p : points) {
      const Vector a = p - centroid;
      if constexpr (kDim == 2) {
        inertia(0, 0) += a.squaredNorm();
      } else {
        inertia += a.squaredNorm() * Eigen::Matrix3d::Identity() - a * a.transpose();
      }
    }
    return inertia;
  }

  const std::vector<Vector> marker_body0_m_;
  Vector centroid0_m_;
  Eigen::Matrix<double, kRotationDim, kRotationDim> rotation_gain_;  // rho0 * I0^-1, m
  const double stddev_m_;
};

}  // namespace mocap
