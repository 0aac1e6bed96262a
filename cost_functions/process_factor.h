// Process factor of any state model (mocap/model/state_model.h) between the
// window states of consecutive ticks k and k+1, dt_s = t_k+1 - t_k apart:
//
//   r = S Model::ProcessError(x_k, x_k+1, params; u, dt)      (kTangentSize residuals)
//
// where ProcessError is the model's process residual (truck_model.h,
// unicycle_model.h, constant_velocity_3d_model.h, constant_acceleration_3d_model.h
// state it with its frames), u
// the step's exogenous input (the truck's delayed commands) and S the
// square-root information of the step's process noise
// (ProcessSqrtInformation<Model> of state_model.h, from the model's
// ProcessCovariance; built once per factor: it depends on dt).
//
// Parameter blocks, in this order: x_k [kStateSize], x_k+1 [kStateSize], and,
// for a model with a persistent parameter block (kParamSize > 0, the truck's
// actuator model h, m, k, n), params [kParamSize].
//
// Jacobians: automatic differentiation of the templated ProcessError, or the
// model's ProcessErrorWithJacobians where it has them (kAnalyticJacobians: the
// spatial models, whose 26- and 38-parameter residuals made Jets the cost of a
// tick).
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>
#include <Eigen/Core>

namespace mocap {

template <class Model>
class ProcessFactor {
 public:
  static constexpr int kResiduals = Model::kTangentSize;
  using SqrtInformation = Eigen::Matrix<double, kResiduals, kResiduals>;
  using StepInput = typename Model::StepInput;

  ProcessFactor(const StepInput& input, double dt_s, const SqrtInformation& sqrt_information)
      : input_(input), dt_s_(dt_s), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const x_k, const T* const x_k1, T* residuals) const {
    return Residuals(x_k, x_k1, static_cast<const T*>(nullptr), residuals);
  }
  template <typename T>
  bool operator()(const T* const x_k, const T* const x_k1, const T* const params,
                  T* residuals) const {
    return Residuals(x_k, x_k1, params, residuals);
  }

  // The model's own Jacobians where it has them (kAnalyticJacobians), else
  // automatic differentiation of the functor.
  static ceres::CostFunction* Create(const StepInput& input, double dt_s,
                                     const SqrtInformation& sqrt_information);

  // Always automatic differentiation (the reference of the analytic Jacobians in the tests).
  static ceres::CostFunction* CreateAutoDiff(const StepInput& input, double dt_s,
                                             const SqrtInformation& sqrt_information) {
    auto* functor = new ProcessFactor(input, dt_s, sqrt_information);
    if constexpr (Model::kParamSize == 0) {
      return new ceres::AutoDiffCostFunction<ProcessFactor, kResiduals /* process error, whitened */,
                                             Model::kStateSize /* x_k */,
                                             Model::kStateSize /* x_k+1 */>(functor);
    } else {
      return new ceres::AutoDiffCostFunction<ProcessFactor, kResiduals /* process error, whitened */,
                                             Model::kStateSize /* x_k */,
                                             Model::kStateSize /* x_k+1 */,
                                             Model::kParamSize /* model parameters */>(functor);
    }
  }

 private:
  template <typename T>
  bool Residuals(const T* x_k, const T* x_k1, const T* params, T* residuals) const {
    Eigen::Matrix<T, kResiduals, 1> error;
    Model::ProcessError(x_k, x_k1, params, input_, dt_s_, error.data());
    Eigen::Map<Eigen::Matrix<T, kResiduals, 1>> residual_vector(residuals);
    residual_vector = sqrt_information_.template cast<T>() * error;
    return true;
  }

  const StepInput input_;
  const double dt_s_;
  const SqrtInformation sqrt_information_;
};

// The same residual with the model's Jacobians (ProcessErrorWithJacobians):
// J_b = S dError/dx_b. For models without parameters.
template <class Model>
class AnalyticProcessFactor
    : public ceres::SizedCostFunction<Model::kTangentSize /* process error, whitened */,
                                      Model::kStateSize /* x_k */, Model::kStateSize /* x_k+1 */> {
 public:
  static_assert(Model::kParamSize == 0, "analytic process Jacobians without model parameters");
  static constexpr int kT = Model::kTangentSize;
  static constexpr int kS = Model::kStateSize;
  using SqrtInformation = Eigen::Matrix<double, kT, kT>;

  AnalyticProcessFactor(const typename Model::StepInput& input, double dt_s,
                        const SqrtInformation& sqrt_information)
      : input_(input), dt_s_(dt_s), sqrt_information_(sqrt_information) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    Eigen::Matrix<double, kT, 1> error;
    Eigen::Matrix<double, kT, kS, Eigen::RowMajor> j0, j1;
    const bool want0 = jacobians != nullptr && jacobians[0] != nullptr;
    const bool want1 = jacobians != nullptr && jacobians[1] != nullptr;
    Model::ProcessErrorWithJacobians(parameters[0], parameters[1], input_, dt_s_, error.data(),
                                     want0 ? j0.data() : nullptr, want1 ? j1.data() : nullptr);
    Eigen::Map<Eigen::Matrix<double, kT, 1>> residual_vector(residuals);
    residual_vector.noalias() = sqrt_information_ * error;
    using Jacobian = Eigen::Map<Eigen::Matrix<double, kT, kS, Eigen::RowMajor>>;
    // Coefficient-based products: at 12 x 12 x 13 Eigen's blocked GEMM, which
    // it takes above 20 summed dimensions, spent more on packing than on
    // arithmetic (a tenth of the cv3d window tick was this factor).
    if (want0) {
      Jacobian jacobian(jacobians[0]);
      jacobian.noalias() = sqrt_information_.lazyProduct(j0);
    }
    if (want1) {
      Jacobian jacobian(jacobians[1]);
      jacobian.noalias() = sqrt_information_.lazyProduct(j1);
    }
    return true;
  }

 private:
  const typename Model::StepInput input_;
  const double dt_s_;
  const SqrtInformation sqrt_information_;
};

template <class Model>
ceres::CostFunction* ProcessFactor<Model>::Create(const StepInput& input, double dt_s,
                                                  const SqrtInformation& sqrt_information) {
  if constexpr (Model::kAnalyticJacobians) {
    return new AnalyticProcessFactor<Model>(input, dt_s, sqrt_information);
  } else {
    return CreateAutoDiff(input, dt_s, sqrt_information);
  }
}

// r = S (params - params_prior): keeps a model's persistent parameters (the
// truck's online-refined actuator model) near their fitted values (the paper's
// fixed model is the limit S -> infinity). One block params [kSize].
template <int kSize>
class ParameterPriorFactor {
 public:
  using Vector = Eigen::Matrix<double, kSize, 1>;
  using SqrtInformation = Eigen::Matrix<double, kSize, kSize>;
  ParameterPriorFactor(const Vector& prior, const SqrtInformation& sqrt_information)
      : prior_(prior), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const params, T* residuals) const {
    const Eigen::Map<const Eigen::Matrix<T, kSize, 1>> value(params);
    Eigen::Map<Eigen::Matrix<T, kSize, 1>> residual_vector(residuals);
    residual_vector =
        sqrt_information_.template cast<T>() * (value - prior_.template cast<T>());
    return true;
  }
  static ceres::CostFunction* Create(const Vector& prior, const SqrtInformation& sqrt_information) {
    return new ceres::AutoDiffCostFunction<ParameterPriorFactor, kSize /* error, whitened */,
                                           kSize /* params */>(
        new ParameterPriorFactor(prior, sqrt_information));
  }

 private:
  const Vector prior_;
  const SqrtInformation sqrt_information_;
};

}  // namespace mocap
