#include "cost_functions/marginalization_prior.h"

#include <cmath>
#include <memory>
#include <random>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "cost_functions/planar_pose_manifold.h"
#include "factor_test_util.h"

namespace mocap {
namespace {

using testing_util::EvaluateNanFilled;
using testing_util::GradientsMatch;

constexpr double kPi = 3.14159265358979323846;

Eigen::MatrixXd RandomSpd(int n, std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd a(n + 2, n);
  for (int i = 0; i < a.rows(); ++i) for (int j = 0; j < n; ++j) a(i, j) = normal(*rng);
  return a.transpose() * a + 0.1 * Eigen::MatrixXd::Identity(n, n);
}

TEST(MarginalizationPriorTest, SchurComplementIsTheMarginalInformation) {
  std::mt19937 rng(5);
  const Eigen::MatrixXd H = RandomSpd(7, &rng);
  Eigen::VectorXd b(7);
  b << 0.3, -1.0, 0.2, 0.5, -0.7, 0.1, 0.9;
  Eigen::MatrixXd H_kept;
  Eigen::VectorXd b_kept;
  SchurComplement(H, b, 3, &H_kept, &b_kept);
  // The marginal covariance of the kept variables is the block of H^-1.
  const Eigen::MatrixXd covariance = H.inverse();
  EXPECT_LT((H_kept.inverse() - covariance.bottomRightCorner(4, 4)).norm(), 1e-9);
  // The kept minimiser of 0.5 dx^T H dx + b^T dx is unchanged.
  const Eigen::VectorXd full_step = -H.ldlt().solve(b);
  const Eigen::VectorXd kept_step = -H_kept.ldlt().solve(b_kept);
  EXPECT_LT((full_step.tail(4) - kept_step).norm(), 1e-9);
}

TEST(MarginalizationPriorTest, FactorReproducesTheQuadratic) {
  std::mt19937 rng(6);
  const Eigen::MatrixXd H = RandomSpd(5, &rng);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(5, -1.0, 2.0);
  Eigen::MatrixXd J;
  Eigen::VectorXd r0;
  ASSERT_TRUE(FactorQuadraticCost(H, b, &J, &r0));
  EXPECT_EQ(J.rows(), 5);
  EXPECT_LT((J.transpose() * J - H).norm(), 1e-9);
  EXPECT_LT((J.transpose() * r0 - b).norm(), 1e-9);
  // Rank-deficient information keeps only its range.
  Eigen::MatrixXd singular = Eigen::MatrixXd::Zero(3, 3);
  singular(0, 0) = 4.0;
  ASSERT_TRUE(FactorQuadraticCost(singular, Eigen::Vector3d(2.0, 0.0, 0.0), &J, &r0));
  ASSERT_EQ(J.rows(), 1);
  EXPECT_NEAR(std::abs(J(0, 0)), 2.0, 1e-12);
  EXPECT_NEAR(J(0, 0) * r0[0], 2.0, 1e-12);
  EXPECT_FALSE(FactorQuadraticCost(Eigen::MatrixXd::Zero(2, 2), Eigen::Vector2d::Zero(), &J, &r0));
}

std::unique_ptr<MarginalizationPriorFactor> MakePoseAndVectorPrior(Eigen::VectorXd* x0) {
  // Blocks: a planar pose (x, y, yaw) and a 2-vector.
  x0->resize(5);
  *x0 << 1.0, 2.0, kPi - 0.01, 0.5, -0.5;
  Eigen::MatrixXd J(5, 5);
  J << 2, 0, 0, 0, 0,
       0.5, 3, 0, 0, 0,
       0, 0, 10, 0, 1,
       0, 0, 0, 4, 0,
       0, 1, 0, 0, 5;
  const Eigen::VectorXd r0 = Eigen::VectorXd::LinSpaced(5, 0.1, 0.5);
  return std::make_unique<MarginalizationPriorFactor>(
      std::vector<int>{3, 2}, *x0, std::vector<bool>{false, false, true, false, false}, J, r0);
}

TEST(MarginalizationPriorTest, ResidualIsLinearWithWrappedAngle) {
  Eigen::VectorXd x0;
  const auto prior = MakePoseAndVectorPrior(&x0);
  // Yaw crosses the seam: x0 yaw = pi - 0.01, x yaw = -pi + 0.01, so x [-] x0 = 0.02.
  const double pose[3] = {1.1, 2.0, -kPi + 0.01};
  const double vec[2] = {0.5, -0.4};
  const auto eval = EvaluateNanFilled(*prior, {pose, vec});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  Eigen::VectorXd delta(5);
  delta << 0.1, 0.0, 0.02, 0.0, 0.1;
  const Eigen::VectorXd expected = prior->r0() + prior->jacobian() * delta;
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(eval.residuals[i], expected[i], 1e-12);
  EXPECT_NEAR(eval.residuals[2], 0.3 + 10 * 0.02 + 0.1, 1e-12);
  EXPECT_EQ(eval.J(0, 2, 2, 3), 10.0);
  EXPECT_EQ(eval.J(1, 2, 1, 2), 1.0);
  const PlanarStateManifold manifold(3);
  EXPECT_TRUE(GradientsMatch(*prior, {&manifold, nullptr}, {pose, vec}));
}

// A variable constrained by the prior alone: the solution is x0 - H^-1 b and
// ceres::Covariance returns H^-1.
TEST(MarginalizationPriorTest, VariableWithOnlyThePrior) {
  std::mt19937 rng(8);
  const Eigen::MatrixXd H = RandomSpd(3, &rng);
  const Eigen::Vector3d b(0.2, -0.1, 0.05);
  Eigen::MatrixXd J;
  Eigen::VectorXd r0;
  ASSERT_TRUE(FactorQuadraticCost(H, b, &J, &r0));
  const Eigen::Vector3d x0(0.5, 0.25, kPi - 0.001);
  double pose[3] = {x0[0], x0[1], x0[2]};
  ceres::Problem problem;
  problem.AddParameterBlock(pose, 3, new PlanarStateManifold(3));
  problem.AddResidualBlock(new MarginalizationPriorFactor({3}, x0, {false, false, true}, J, r0),
                           nullptr, pose);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  const Eigen::Vector3d step = -H.ldlt().solve(b);
  EXPECT_NEAR(pose[0], x0[0] + step[0], 1e-9);
  EXPECT_NEAR(pose[1], x0[1] + step[1], 1e-9);
  EXPECT_NEAR(WrapAngleDiff(pose[2] - x0[2]), step[2], 1e-9);
  EXPECT_GE(pose[2], -kPi);
  EXPECT_LT(pose[2], kPi);
  ceres::Covariance::Options covariance_options;
  ceres::Covariance covariance(covariance_options);
  std::vector<std::pair<const double*, const double*>> blocks = {{pose, pose}};
  ASSERT_TRUE(covariance.Compute(blocks, &problem));
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> sigma;
  ASSERT_TRUE(covariance.GetCovarianceBlock(pose, pose, sigma.data()));
  EXPECT_LT((sigma - H.inverse()).norm(), 1e-9 * H.inverse().norm());
}

}  // namespace
}  // namespace mocap
