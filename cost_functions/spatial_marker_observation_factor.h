// Spatial marker observation factor: one marker of a 3D rigid body seen at tick k.
//
//   r = S_z [ R(q_k) marker_body_i + p_k - marker_world_i ]        (3 residuals)
//
// Frames: marker_body_i is the marker in the body frame (a constant of this
// factor: the layout held fixed, see docs/formulation_3d.md), q_k = q_world_body rotates body vectors into the
// world frame, p_k = position_world_m of the body origin, marker_world_i the
// measured marker in the world frame. Parameter blocks, in this order:
//   p_k [3] (position_world_m, x y z, m),
//   q_k [4] (q_world_body in Eigen's storage order x, y, z, w; give the block
//            ceres::EigenQuaternionManifold).
// S_z is the square-root information of the measurement (1/m, S^T S = C^-1;
// whitening.h).
//
// SpatialMarkerLayoutObservationFactor: the same residual with the marker's
// body position a parameter block (the layout refined online,
// WindowSmoother3dOptions::refine_layout). Parameter blocks, in this order:
//   p_k [3], q_k [4] (as above), marker_body_i [3] (x, y, z in the body frame, m). The robust loss (its scale a marker error divided by the
// measurement stddev) is given to Problem::AddResidualBlock, not applied here.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mocap {

class SpatialMarkerObservationFactor {
 public:
  SpatialMarkerObservationFactor(const Eigen::Vector3d& marker_world_m,
                                 const Eigen::Vector3d& marker_body_m,
                                 const Eigen::Matrix3d& sqrt_information)
      : marker_world_m_(marker_world_m),
        marker_body_m_(marker_body_m),
        sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const position_world_m, const T* const q_world_body,
                  T* residuals_ptr) const {
    Residual(position_world_m, q_world_body, marker_body_m_.cast<T>().eval(), marker_world_m_,
             sqrt_information_, residuals_ptr);
    return true;
  }

  // S_z (R(q) marker_body + p - marker_world), shared with the layout variant.
  template <typename T>
  static void Residual(const T* const position_world_m, const T* const q_world_body,
                       const Eigen::Matrix<T, 3, 1>& marker_body_m,
                       const Eigen::Vector3d& marker_world_m, const Eigen::Matrix3d& sqrt_information,
                       T* residuals_ptr) {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(position_world_m);
    const Eigen::Map<const Eigen::Quaternion<T>> q(q_world_body);
    const Eigen::Matrix<T, 3, 1> predicted = q * marker_body_m + p;
    Eigen::Map<Eigen::Matrix<T, 3, 1>> residuals(residuals_ptr);
    residuals = sqrt_information.cast<T>() * (predicted - marker_world_m.cast<T>());
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& marker_world_m,
                                     const Eigen::Vector3d& marker_body_m,
                                     const Eigen::Matrix3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<SpatialMarkerObservationFactor,
                                           3 /* marker error in world (x, y, z), whitened */,
                                           3 /* position_world_m (m) */,
                                           4 /* q_world_body (x, y, z, w) */>(
        new SpatialMarkerObservationFactor(marker_world_m, marker_body_m, sqrt_information));
  }

 private:
  const Eigen::Vector3d marker_world_m_;
  const Eigen::Vector3d marker_body_m_;
  const Eigen::Matrix3d sqrt_information_;
};

class SpatialMarkerLayoutObservationFactor {
 public:
  SpatialMarkerLayoutObservationFactor(const Eigen::Vector3d& marker_world_m,
                                       const Eigen::Matrix3d& sqrt_information)
      : marker_world_m_(marker_world_m), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const position_world_m, const T* const q_world_body,
                  const T* const marker_body_m, T* residuals_ptr) const {
    SpatialMarkerObservationFactor::Residual(position_world_m, q_world_body,
                                             Eigen::Map<const Eigen::Matrix<T, 3, 1>>(marker_body_m).eval(),
                                             marker_world_m_, sqrt_information_, residuals_ptr);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& marker_world_m,
                                     const Eigen::Matrix3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<SpatialMarkerLayoutObservationFactor,
                                           3 /* marker error in world (x, y, z), whitened */,
                                           3 /* position_world_m (m) */,
                                           4 /* q_world_body (x, y, z, w) */,
                                           3 /* marker_body_i (x, y, z m) */>(
        new SpatialMarkerLayoutObservationFactor(marker_world_m, sqrt_information));
  }

 private:
  const Eigen::Vector3d marker_world_m_;
  const Eigen::Matrix3d sqrt_information_;
};

}  // namespace mocap
