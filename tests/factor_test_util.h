// Helpers shared by the factor tests: gradient checks with manifolds and
// evaluation into NaN-filled outputs.
#pragma once

#include <cmath>
#include <limits>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <gtest/gtest.h>

namespace mocap {
namespace testing_util {

// Runs ceres::GradientChecker at `parameters` (manifolds may hold nullptr for
// Euclidean blocks). Returns the probe result; prints the checker's report on failure.
inline ::testing::AssertionResult GradientsMatch(const ceres::CostFunction& cost,
                                                 const std::vector<const ceres::Manifold*>& manifolds,
                                                 const std::vector<const double*>& parameters,
                                                 double relative_precision = 1e-7) {
  ceres::NumericDiffOptions numeric_options;
  numeric_options.relative_step_size = 1e-7;
  ceres::GradientChecker checker(&cost, &manifolds, numeric_options);
  ceres::GradientChecker::ProbeResults results;
  if (checker.Probe(parameters.data(), relative_precision, &results)) {
    return ::testing::AssertionSuccess() << "max relative error " << results.maximum_relative_error;
  }
  return ::testing::AssertionFailure() << results.error_log;
}

struct Evaluation {
  bool ok = false;
  std::vector<double> residuals;
  // jacobians[b]: row-major num_residuals x block_size.
  std::vector<std::vector<double>> jacobians;
  bool AllFinite() const {
    for (double r : residuals) if (!std::isfinite(r)) return false;
    for (const auto& j : jacobians) for (double v : j) if (!std::isfinite(v)) return false;
    return true;
  }
  double J(int block, int row, int col, int block_size) const {
    return jacobians[block][row * block_size + col];
  }
};

// Evaluates with every output pre-filled with NaN, so that an output the cost
// function forgets to write shows up.
inline Evaluation EvaluateNanFilled(const ceres::CostFunction& cost,
                                    const std::vector<const double*>& parameters) {
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  Evaluation evaluation;
  evaluation.residuals.assign(cost.num_residuals(), kNan);
  std::vector<double*> jacobian_ptrs;
  for (int size : cost.parameter_block_sizes()) {
    evaluation.jacobians.emplace_back(static_cast<size_t>(size) * cost.num_residuals(), kNan);
  }
  for (auto& j : evaluation.jacobians) jacobian_ptrs.push_back(j.data());
  evaluation.ok = cost.Evaluate(parameters.data(), evaluation.residuals.data(), jacobian_ptrs.data());
  return evaluation;
}

}  // namespace testing_util
}  // namespace mocap
