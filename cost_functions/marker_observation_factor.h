// Marker observation factor of any state model (mocap/model/state_model.h):
// the seen world position z of marker i against the model's marker map,
//
//   r = S ( Model::MarkerWorld(x, l_i) - z )            (kMarkerDim residuals)
//
// planar models: MarkerWorld = R(yaw) l_i + (x, y), z the seen (x, y);
// spatial models: R(q_world_body) l_i + p, z the seen (x, y, z).
// S is the square-root information of the marker noise (I / sigma for the
// isotropic noise of the options). A robust loss is attached by the caller.
//
// Parameter blocks, in this order: x [kStateSize] the state of the tick,
// l_i [kMarkerDim] marker i in the body frame, m (refined online, or held
// constant at the calibration).
//
// Jacobians: automatic differentiation of the templated MarkerWorld, or the
// model's MarkerWorldWithJacobians where it has them (kAnalyticJacobians).
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>
#include <Eigen/Core>

namespace mocap {

template <class Model>
class MarkerObservationFactor {
 public:
  static constexpr int kDim = Model::kMarkerDim;
  using Vector = Eigen::Matrix<double, kDim, 1>;
  using SqrtInformation = Eigen::Matrix<double, kDim, kDim>;

  MarkerObservationFactor(const Vector& marker_world_m, const SqrtInformation& sqrt_information)
      : marker_world_m_(marker_world_m), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const x, const T* const marker_body_m, T* residuals) const {
    Eigen::Matrix<T, kDim, 1> predicted;
    Model::MarkerWorld(x, marker_body_m, predicted.data());
    Eigen::Map<Eigen::Matrix<T, kDim, 1>> residual_vector(residuals);
    residual_vector =
        sqrt_information_.template cast<T>() * (predicted - marker_world_m_.template cast<T>());
    return true;
  }

  // The model's own Jacobians where it has them (kAnalyticJacobians), else
  // automatic differentiation of the functor.
  static ceres::CostFunction* Create(const Vector& marker_world_m,
                                     const SqrtInformation& sqrt_information);

  // Always automatic differentiation (the reference of the analytic Jacobians in the tests).
  static ceres::CostFunction* CreateAutoDiff(const Vector& marker_world_m,
                                             const SqrtInformation& sqrt_information) {
    return new ceres::AutoDiffCostFunction<MarkerObservationFactor,
                                           kDim /* marker error in world, m, whitened */,
                                           Model::kStateSize /* state of the tick */,
                                           kDim /* marker in body frame, m */>(
        new MarkerObservationFactor(marker_world_m, sqrt_information));
  }

 private:
  const Vector marker_world_m_;
  const SqrtInformation sqrt_information_;
};

// The same residual with the model's Jacobians (MarkerWorldWithJacobians).
template <class Model>
class AnalyticMarkerObservationFactor
    : public ceres::SizedCostFunction<Model::kMarkerDim /* marker error in world, m, whitened */,
                                      Model::kStateSize /* state of the tick */,
                                      Model::kMarkerDim /* marker in body frame, m */> {
 public:
  static constexpr int kDim = Model::kMarkerDim;
  static constexpr int kS = Model::kStateSize;
  using Vector = Eigen::Matrix<double, kDim, 1>;
  using SqrtInformation = Eigen::Matrix<double, kDim, kDim>;

  AnalyticMarkerObservationFactor(const Vector& marker_world_m,
                                  const SqrtInformation& sqrt_information)
      : marker_world_m_(marker_world_m), sqrt_information_(sqrt_information) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    Vector predicted;
    Eigen::Matrix<double, kDim, kS, Eigen::RowMajor> j_x;
    Eigen::Matrix<double, kDim, kDim, Eigen::RowMajor> j_l;
    const bool want_x = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want_l = jacobians != nullptr && jacobians[1] != nullptr;
    Model::MarkerWorldWithJacobians(parameters[0], parameters[1], predicted.data(),
                                    want_x ? j_x.data() : nullptr, want_l ? j_l.data() : nullptr);
    Eigen::Map<Vector> residual_vector(residuals);
    residual_vector.noalias() = sqrt_information_ * (predicted - marker_world_m_);
    if (want_x) {
      Eigen::Map<Eigen::Matrix<double, kDim, kS, Eigen::RowMajor>> jacobian(jacobians[0]);
      jacobian.noalias() = sqrt_information_ * j_x;
    }
    if (want_l) {
      Eigen::Map<Eigen::Matrix<double, kDim, kDim, Eigen::RowMajor>> jacobian(jacobians[1]);
      jacobian.noalias() = sqrt_information_ * j_l;
    }
    return true;
  }

 private:
  const Vector marker_world_m_;
  const SqrtInformation sqrt_information_;
};

template <class Model>
ceres::CostFunction* MarkerObservationFactor<Model>::Create(
    const Vector& marker_world_m, const SqrtInformation& sqrt_information) {
  if constexpr (Model::kAnalyticJacobians) {
    return new AnalyticMarkerObservationFactor<Model>(marker_world_m, sqrt_information);
  } else {
    return CreateAutoDiff(marker_world_m, sqrt_information);
  }
}

}  // namespace mocap
