// LinearizedFactor: a cost function that forwards to another and keeps a
// copy of the residuals and Jacobians of its last evaluation with Jacobians.
//
// The window smoother wraps every factor in one (window_smoother.cc). Ceres
// evaluates the Jacobians of every residual block at the start of a solve and
// again at every accepted point, and the solution it returns is the last
// accepted point, so after a usable solve the copies are the linearisation at
// the solution: the newest-state covariance and the next tick's
// marginalization reuse them instead of evaluating every factor again. (After
// a failed solve the smoother restores the warm start and re-evaluates the
// factors into the copies on use, Relinearize.) The Jacobians are kept with respect to
// the ambient parameters, as Ceres asks for them; the window's linear system
// maps the state blocks to their tangent. Asked again at the parameters of
// its copies (the same bits), the factor answers from them (see Evaluate).
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include <ceres/cost_function.h>

namespace mocap {

class LinearizedFactor : public ceres::CostFunction {
 public:
  explicit LinearizedFactor(ceres::CostFunction* factor) : factor_(factor) {
    set_num_residuals(factor_->num_residuals());
    *mutable_parameter_block_sizes() = factor_->parameter_block_sizes();
    int total = num_residuals();
    int parameters = 0;
    for (int32_t size : parameter_block_sizes()) {
      jacobian_offsets_.push_back(total);
      total += num_residuals() * size;
      point_offsets_.push_back(parameters);
      parameters += size;
    }
    values_.assign(total, 0.0);
    point_.assign(parameters, 0.0);
    kept_jacobians_.assign(jacobian_offsets_.size(), false);
    jacobian_ptrs_.resize(jacobian_offsets_.size());
    for (size_t b = 0; b < jacobian_offsets_.size(); ++b) {
      jacobian_ptrs_[b] = values_.data() + jacobian_offsets_[b];
    }
  }

  // At the point of the copies (the same bits), with every Jacobian asked for
  // among those kept, the copies are the answer: the factor is a pure function
  // of its parameters, so evaluating it again would give the same bits. That
  // is the common case at the start of a solve, where every state but the
  // newest is where the last solve left it.
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    if (AtKeptPoint(parameters, jacobians)) {
      std::copy(values_.begin(), values_.begin() + num_residuals(), residuals);
      if (jacobians == nullptr) return true;
      for (size_t b = 0; b < jacobian_offsets_.size(); ++b) {
        if (jacobians[b] == nullptr) continue;
        const int size = num_residuals() * parameter_block_sizes()[b];
        std::copy(values_.begin() + jacobian_offsets_[b],
                  values_.begin() + jacobian_offsets_[b] + size, jacobians[b]);
      }
      return true;
    }
    if (!factor_->Evaluate(parameters, residuals, jacobians)) return false;
    if (jacobians == nullptr) return true;
    const int num_residuals = this->num_residuals();
    std::copy(residuals, residuals + num_residuals, values_.begin());
    for (size_t b = 0; b < jacobian_offsets_.size(); ++b) {
      kept_jacobians_[b] = jacobians[b] != nullptr;
      if (jacobians[b] == nullptr) continue;  // a constant block
      const int size = num_residuals * parameter_block_sizes()[b];
      std::copy(jacobians[b], jacobians[b] + size, values_.begin() + jacobian_offsets_[b]);
    }
    KeepPoint(parameters);
    return true;
  }

  // Evaluates again at `parameters` (all Jacobians) into the copies.
  bool Relinearize(double const* const* parameters) const {
    has_point_ = false;
    if (!factor_->Evaluate(parameters, values_.data(), jacobian_ptrs_.data())) return false;
    std::fill(kept_jacobians_.begin(), kept_jacobians_.end(), true);
    KeepPoint(parameters);
    return true;
  }
  const double* residuals() const { return values_.data(); }
  const double* jacobian(int block) const { return values_.data() + jacobian_offsets_[block]; }

 private:
  void KeepPoint(double const* const* parameters) const {
    for (size_t b = 0; b < point_offsets_.size(); ++b) {
      std::copy(parameters[b], parameters[b] + parameter_block_sizes()[b],
                point_.begin() + point_offsets_[b]);
    }
    has_point_ = true;
  }
  bool AtKeptPoint(double const* const* parameters, double** jacobians) const {
    if (!has_point_) return false;
    for (size_t b = 0; b < point_offsets_.size(); ++b) {
      if (jacobians != nullptr && jacobians[b] != nullptr && !kept_jacobians_[b]) return false;
      const size_t bytes = sizeof(double) * parameter_block_sizes()[b];
      if (std::memcmp(parameters[b], point_.data() + point_offsets_[b], bytes) != 0) return false;
    }
    return true;
  }

  std::unique_ptr<ceres::CostFunction> factor_;
  std::vector<int> jacobian_offsets_;
  std::vector<int> point_offsets_;
  mutable std::vector<double> values_;  // residuals, then each block's row-major Jacobian
  mutable std::vector<double*> jacobian_ptrs_;
  mutable std::vector<double> point_;  // the parameters of the copies
  mutable std::vector<bool> kept_jacobians_;  // which blocks' Jacobians are at point_
  mutable bool has_point_ = false;
};

}  // namespace mocap
