// Helpers shared by the factor tests: gradient checks with manifolds and
// evaluation into NaN-filled outputs.
#pragma once

#include <algorithm>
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
// Euclidean blocks) and compares the analytic (autodiff) and numeric (Ridders)
// Jacobians in the tangent space of the manifolds: every entry must agree to
// `precision` relative to the largest entry of its block (the checker's own
// per-entry relative error is meaningless for entries that are ~0).
inline ::testing::AssertionResult GradientsMatch(const ceres::CostFunction& cost,
                                                 const std::vector<const ceres::Manifold*>& manifolds,
                                                 const std::vector<const double*>& parameters,
                                                 double precision = 1e-7) {
  ceres::NumericDiffOptions numeric_options;
  numeric_options.relative_step_size = 1e-6;
  numeric_options.ridders_relative_initial_step_size = 1e-4;  // the checker uses Ridders
  ceres::GradientChecker checker(&cost, &manifolds, numeric_options);
  ceres::GradientChecker::ProbeResults results;
  checker.Probe(parameters.data(), precision, &results);
  if (!results.return_value) return ::testing::AssertionFailure() << "Evaluate returned false";
  double worst = 0.0;
  for (size_t b = 0; b < results.local_jacobians.size(); ++b) {
    const Eigen::MatrixXd& user = results.local_jacobians[b];
    const Eigen::MatrixXd& numeric = results.local_numeric_jacobians[b];
    if (user.size() == 0) continue;
    if (!user.allFinite() || !numeric.allFinite()) {
      return ::testing::AssertionFailure() << "non-finite Jacobian in block " << b;
    }
    const double scale = std::max({1.0, user.cwiseAbs().maxCoeff(), numeric.cwiseAbs().maxCoeff()});
    worst = std::max(worst, (user - numeric).cwiseAbs().maxCoeff() / scale);
  }
  if (worst <= precision) {
    return ::testing::AssertionSuccess() << "worst scaled error " << worst;
  }
  return ::testing::AssertionFailure() << "worst scaled error " << worst << "\n" << results.error_log;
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
