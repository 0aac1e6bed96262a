// MarginalizationPrior<Model>: r = r0 + J (x [-] x0) with the state block's
// manifold Minus and Euclidean extra blocks, its factorisation of the
// Gauss-Newton system (SchurComplement, FactorQuadraticCost), and a variable
// that has only the prior, for the planar and the spatial models.
#include "cost_functions/marginalization_prior.h"

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "cost_functions/state_manifold.h"
#include "factor_test_util.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/truck_model.h"
#include "mocap/model/unicycle_model.h"
#include "spatial_test_util.h"

namespace mocap {
namespace {

using testing_util::Cv3dState;
using testing_util::EvaluateNanFilled;
using testing_util::ExpByAngleAxis;
using testing_util::GradientsMatch;
using testing_util::LogByAngleAxis;
using testing_util::MakeCv3dState;
using testing_util::QuaternionOf;
using testing_util::TestRotations;

using Cv = ConstantVelocity3dModel;

Eigen::MatrixXd RandomSpd(int n, std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd a(n + 2, n);
  for (int i = 0; i < a.rows(); ++i) for (int j = 0; j < n; ++j) a(i, j) = normal(*rng);
  return a.transpose() * a + 0.1 * Eigen::MatrixXd::Identity(n, n);
}

ceres::Solver::Options TightSolverOptions() {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 100;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  return options;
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

// Both steps take the Cholesky factor only where no eigenvalue can be near
// their floors. Which path ran shows in the factor's shape: Cholesky gives
// the upper triangular L^T, the eigen path L^1/2 V^T (full for a rotated
// matrix).
TEST(MarginalizationPriorTest, CholeskyOnlyWhereTheFloorCannotMatter) {
  const double c = std::cos(0.3), s = std::sin(0.3);
  Eigen::Matrix2d rotation;
  rotation << c, -s, s, c;
  auto rotated = [&](double small) {
    return Eigen::Matrix2d(rotation * Eigen::Vector2d(1.0, small).asDiagonal() *
                           rotation.transpose());
  };
  const Eigen::Vector2d b(1.0, 0.5);
  Eigen::MatrixXd J;
  Eigen::VectorXd r0;
  // Condition 1e6 (rcond 1e-6, above 1e3 x FactorQuadraticCost's 1e-10 floor): Cholesky.
  ASSERT_TRUE(FactorQuadraticCost(rotated(1e-6), b, &J, &r0));
  ASSERT_EQ(J.rows(), 2);
  EXPECT_EQ(J(1, 0), 0.0);
  EXPECT_LT((J.transpose() * J - rotated(1e-6)).norm(), 1e-14);
  EXPECT_LT((J.transpose() * r0 - b).norm(), 1e-12);
  // Condition 1e9: above the floor, under the Cholesky margin: the eigen
  // path, which keeps both eigenvalues.
  ASSERT_TRUE(FactorQuadraticCost(rotated(1e-9), b, &J, &r0));
  ASSERT_EQ(J.rows(), 2);
  EXPECT_GT(std::abs(J(1, 0)), 1e-6);
  EXPECT_LT((J.transpose() * J - rotated(1e-9)).norm(), 1e-14);
  // An eigenvalue of 1e-11 relative: under the floor, dropped as before.
  ASSERT_TRUE(FactorQuadraticCost(rotated(1e-11), b, &J, &r0));
  EXPECT_EQ(J.rows(), 1);
  // The Schur complement: a marginalized block of condition 1e13 (beyond the
  // pseudo-inverse's 1e-12 floor) keeps only its range, as the eigen path did:
  // the direction of 1e-13 carries no coupling through.
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(3, 3);
  H(0, 0) = 1.0;
  H(1, 1) = 1e-13;
  H(2, 2) = 2.0;
  H(1, 2) = H(2, 1) = 1e-7;
  Eigen::MatrixXd H_kept;
  Eigen::VectorXd b_kept;
  SchurComplement(H, Eigen::Vector3d(0.0, 1e-7, 1.0), 2, &H_kept, &b_kept);
  EXPECT_NEAR(H_kept(0, 0), 2.0, 1e-15);
  EXPECT_NEAR(b_kept[0], 1.0, 1e-15);
  // At condition 1e4 the coupling goes through (either path gives this exact
  // complement; SchurComplementIsTheMarginalInformation checks the Cholesky
  // one on a dense block).
  H(1, 1) = 1e-4;
  SchurComplement(H, Eigen::Vector3d(0.0, 1e-7, 1.0), 2, &H_kept, &b_kept);
  EXPECT_NEAR(H_kept(0, 0), 2.0 - 1e-14 / 1e-4, 1e-15);
  EXPECT_NEAR(b_kept[0], 1.0 - 1e-7 * 1e-7 / 1e-4, 1e-15);
}

// ---- Planar states ----

TEST(MarginalizationPriorTest, ResidualIsLinearWithWrappedAngle) {
  // Blocks: a truck pose (x, y, yaw) and a 2-vector.
  const double x0_pose[3] = {1.0, 2.0, kPi - 0.01};
  const Eigen::Vector2d x0_extra(0.5, -0.5);
  Eigen::MatrixXd J(5, 5);
  J << 2, 0, 0, 0, 0,
       0.5, 3, 0, 0, 0,
       0, 0, 10, 0, 1,
       0, 0, 0, 4, 0,
       0, 1, 0, 0, 5;
  const Eigen::VectorXd r0 = Eigen::VectorXd::LinSpaced(5, 0.1, 0.5);
  const MarginalizationPrior<TruckModel> prior(x0_pose, {2}, x0_extra, J, r0);
  ASSERT_EQ(prior.num_residuals(), 5);
  ASSERT_EQ(prior.parameter_block_sizes().size(), 2u);
  EXPECT_EQ(prior.parameter_block_sizes()[0], 3);
  EXPECT_EQ(prior.parameter_block_sizes()[1], 2);
  // Yaw crosses the seam: x0 yaw = pi - 0.01, x yaw = -pi + 0.01, so x [-] x0 = 0.02.
  const double pose[3] = {1.1, 2.0, -kPi + 0.01};
  const double vec[2] = {0.5, -0.4};
  const auto eval = EvaluateNanFilled(prior, {pose, vec});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  // r0 + J (0.1, 0, 0.02, 0, 0.1), row by row.
  const double expected[5] = {0.1 + 2 * 0.1, 0.2 + 0.5 * 0.1, 0.3 + 10 * 0.02 + 0.1, 0.4,
                              0.5 + 5 * 0.1};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(eval.residuals[i], expected[i], 1e-12) << i;
  // The Jacobians are the blocks of J (the planar Minus Jacobian is the identity).
  for (int r = 0; r < 5; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(eval.J(0, r, c, 3), J(r, c));
    for (int c = 0; c < 2; ++c) EXPECT_EQ(eval.J(1, r, c, 2), J(r, 3 + c));
  }
  const StateManifold<TruckModel> manifold;
  EXPECT_TRUE(GradientsMatch(prior, {&manifold, nullptr}, {pose, vec}));
  EXPECT_TRUE(GradientsMatch(prior, {&manifold, nullptr}, {x0_pose, x0_extra.data()}));
}

TEST(MarginalizationPriorTest, UnicycleStateAndTwoExtraBlocks) {
  const double x0_state[5] = {0.0, 1.0, -kPi + 0.05, 2.0, -0.5};
  Eigen::VectorXd x0_extra(6);
  x0_extra << 0.03, -0.2, -0.02, 0.3, /* second block */ 0.1, 0.2;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(4, 11);
  J(0, 2) = 2.0;   // yaw
  J(1, 3) = 3.0;   // v
  J(1, 5) = 1.0;   // extra block 0, element 0
  J(2, 8) = -4.0;  // extra block 0, element 3
  J(3, 10) = 5.0;  // extra block 1, element 1
  J(3, 0) = 1.0;   // x
  const Eigen::Vector4d r0(0.0, 0.1, 0.2, 0.3);
  const MarginalizationPrior<UnicycleModel> prior(x0_state, {4, 2}, x0_extra, J, r0);
  ASSERT_EQ(prior.parameter_block_sizes().size(), 3u);
  EXPECT_EQ(prior.parameter_block_sizes()[0], 5);
  EXPECT_EQ(prior.parameter_block_sizes()[1], 4);
  EXPECT_EQ(prior.parameter_block_sizes()[2], 2);
  const double state[5] = {0.2, 1.0, kPi - 0.05, 2.5, -0.5};  // yaw: -0.1 across the seam
  const double extra0[4] = {0.13, -0.2, -0.02, 0.1};
  const double extra1[2] = {0.1, 0.0};
  const auto eval = EvaluateNanFilled(prior, {state, extra0, extra1});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 2.0 * -0.1, 1e-12);
  EXPECT_NEAR(eval.residuals[1], 0.1 + 3.0 * 0.5 + 1.0 * 0.1, 1e-12);
  EXPECT_NEAR(eval.residuals[2], 0.2 - 4.0 * -0.2, 1e-12);
  EXPECT_NEAR(eval.residuals[3], 0.3 + 5.0 * -0.2 + 1.0 * 0.2, 1e-12);
  EXPECT_EQ(eval.J(1, 1, 0, 4), 1.0);
  EXPECT_EQ(eval.J(1, 2, 3, 4), -4.0);
  EXPECT_EQ(eval.J(2, 3, 1, 2), 5.0);
  EXPECT_EQ(eval.J(0, 3, 0, 5), 1.0);
  const StateManifold<UnicycleModel> manifold;
  EXPECT_TRUE(GradientsMatch(prior, {&manifold, nullptr, nullptr}, {state, extra0, extra1}));
}

TEST(MarginalizationPriorTest, InitialPriorIsTheWhitenedDifference) {
  const double x0[3] = {1.0, -1.0, kPi - 0.1};
  const Eigen::Vector3d stddev(0.01, 0.02, 0.05);
  std::unique_ptr<MarginalizationPrior<TruckModel>> prior(
      MarginalizationPrior<TruckModel>::Initial(x0, stddev));
  ASSERT_EQ(prior->num_residuals(), 3);
  ASSERT_EQ(prior->parameter_block_sizes().size(), 1u);
  const double x[3] = {1.01, -1.04, -kPi + 0.1};
  const auto eval = EvaluateNanFilled(*prior, {x});
  ASSERT_TRUE(eval.ok);
  ASSERT_TRUE(eval.AllFinite());
  EXPECT_NEAR(eval.residuals[0], 1.0, 1e-9);
  EXPECT_NEAR(eval.residuals[1], -2.0, 1e-9);
  EXPECT_NEAR(eval.residuals[2], 0.2 / 0.05, 1e-9);
  EXPECT_NEAR(eval.J(0, 0, 0, 3), 100.0, 1e-12);
  EXPECT_NEAR(eval.J(0, 2, 2, 3), 20.0, 1e-12);
  EXPECT_EQ(eval.J(0, 0, 1, 3), 0.0);
  const StateManifold<TruckModel> manifold;
  EXPECT_TRUE(GradientsMatch(*prior, {&manifold}, {x}));
}

// A variable constrained by the prior alone: the solution is x0 [+] (-H^-1 b)
// and ceres::Covariance returns H^-1.
TEST(MarginalizationPriorTest, VariableWithOnlyThePrior) {
  std::mt19937 rng(8);
  const Eigen::MatrixXd H = RandomSpd(3, &rng);
  const Eigen::Vector3d b(0.2, -0.1, 0.05);
  Eigen::MatrixXd J;
  Eigen::VectorXd r0;
  ASSERT_TRUE(FactorQuadraticCost(H, b, &J, &r0));
  const double x0[3] = {0.5, 0.25, kPi - 0.001};
  double pose[3] = {x0[0], x0[1], x0[2]};
  ceres::Problem problem;
  problem.AddParameterBlock(pose, 3, new StateManifold<TruckModel>);
  problem.AddResidualBlock(new MarginalizationPrior<TruckModel>(x0, {}, Eigen::VectorXd(), J, r0),
                           nullptr, pose);
  ceres::Solver::Summary summary;
  ceres::Solve(TightSolverOptions(), &problem, &summary);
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

// ---- Spatial state (13 parameters, tangent 12) ----

Cv3dState SpatialX0(const Eigen::Quaterniond& q0) {
  return MakeCv3dState(Eigen::Vector3d(1.0, 2.0, 3.0), q0, Eigen::Vector3d(0.5, -0.5, 0.0),
                       Eigen::Vector3d(0.0, 0.1, -0.2));
}

// J: 15 x 15 (12 tangent + a 3-vector), upper triangular with a non-trivial coupling.
Eigen::MatrixXd SpatialJacobian() {
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(15, 15);
  for (int i = 0; i < 15; ++i) {
    J(i, i) = 2.0 + i;
    if (i + 1 < 15) J(i, i + 1) = 0.5;
    if (i + 4 < 15) J(i, i + 4) = -0.25;
  }
  return J;
}

// x0 [+] (dp, dtheta, dv, dw) built by hand: the rotation q0 (x) Exp(dtheta)
// with AngleAxisd.
Cv3dState HandPlus(const Cv3dState& x0, const Eigen::Matrix<double, 12, 1>& d) {
  Cv3dState x = x0;
  x.segment<3>(Cv::kP) += d.segment<3>(kErrPosition);
  x.segment<4>(Cv::kQ) =
      (QuaternionOf(x0) * ExpByAngleAxis(Eigen::Vector3d(d.segment<3>(kErrRotation)))).coeffs();
  x.segment<3>(Cv::kV) += d.segment<3>(kErrVelocity);
  x.segment<3>(Cv::kW) += d.segment<3>(kErrAngularVelocity);
  return x;
}

// d (prior) / d (tangent of the state, extra block) at x: the ambient state
// Jacobian times the manifold's PlusJacobian.
Eigen::MatrixXd TangentJacobian(const testing_util::Evaluation& eval, const Cv3dState& x,
                                int rows, int extra_size) {
  const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
      state(eval.jacobians[0].data(), rows, 13);
  Eigen::Matrix<double, 13, 12, Eigen::RowMajor> plus;
  EXPECT_TRUE(StateManifold<Cv>().PlusJacobian(x.data(), plus.data()));
  Eigen::MatrixXd tangent(rows, 12 + extra_size);
  tangent.leftCols(12) = state * plus;
  if (extra_size > 0) {
    tangent.rightCols(extra_size) =
        Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            eval.jacobians[1].data(), rows, extra_size);
  }
  return tangent;
}

TEST(SpatialMarginalizationPriorTest, ValueAndGradientCheck) {
  const StateManifold<Cv> manifold;
  const Eigen::MatrixXd J = SpatialJacobian();
  const Eigen::VectorXd r0 = Eigen::VectorXd::LinSpaced(15, -0.7, 0.7);
  const Eigen::Vector3d extra0(0.1, -0.2, 0.3);
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x0 = SpatialX0(q0);
    const MarginalizationPrior<Cv> prior(x0.data(), {3}, extra0, J, r0);
    ASSERT_EQ(prior.num_residuals(), 15);
    ASSERT_EQ(prior.parameter_block_sizes().size(), 2u);
    EXPECT_EQ(prior.parameter_block_sizes()[0], 13);
    EXPECT_EQ(prior.parameter_block_sizes()[1], 3);
    // At x0 the residual is r0 and the tangent Jacobian is J.
    auto e = EvaluateNanFilled(prior, {x0.data(), extra0.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (int i = 0; i < 15; ++i) EXPECT_NEAR(e.residuals[i], r0[i], 1e-12);
    EXPECT_LT((TangentJacobian(e, x0, 15, 3) - J).cwiseAbs().maxCoeff(), 1e-12)
        << "q0 " << q0.coeffs().transpose();
    EXPECT_TRUE(GradientsMatch(prior, {&manifold, nullptr}, {x0.data(), extra0.data()}, 1e-7))
        << "q0 " << q0.coeffs().transpose();
    // The same state stored as -q: the same residual and tangent Jacobian.
    Cv3dState x0_negated = x0;
    x0_negated.segment<4>(Cv::kQ) = -x0.segment<4>(Cv::kQ);
    e = EvaluateNanFilled(prior, {x0_negated.data(), extra0.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (int i = 0; i < 15; ++i) EXPECT_NEAR(e.residuals[i], r0[i], 1e-12);
    EXPECT_LT((TangentJacobian(e, x0_negated, 15, 3) - J).cwiseAbs().maxCoeff(), 1e-12)
        << "-q0 " << q0.coeffs().transpose();
    EXPECT_TRUE(
        GradientsMatch(prior, {&manifold, nullptr}, {x0_negated.data(), extra0.data()}, 1e-7))
        << "-q0 " << q0.coeffs().transpose();
    // Away from x0 (a generic, a tiny and a near-pi rotation): r = r0 + J d by hand.
    for (const Eigen::Vector3d& dtheta :
         {Eigen::Vector3d(0.05, -0.02, 0.03), Eigen::Vector3d(1e-9, 0.0, -2e-9),
          // Near pi, 0.05 rad short: the numeric differences (Ridders, steps up to
          // ~1e-2) must not cross the seam of Log at pi, where x [-] x0 jumps.
          Eigen::Vector3d(0.0, 0.0, kPi - 0.05)}) {
      Eigen::Matrix<double, 12, 1> d;
      d << 0.01, 0.0, -0.01, dtheta, 0.1, 0.2, 0.3, -0.1, 0.0, 0.1;
      const Cv3dState x = HandPlus(x0, d);
      const Eigen::Vector3d extra = extra0 + Eigen::Vector3d(0.01, 0.02, 0.03);
      Eigen::VectorXd dx(15);
      dx << d, 0.01, 0.02, 0.03;
      const Eigen::VectorXd expected = r0 + J * dx;
      e = EvaluateNanFilled(prior, {x.data(), extra.data()});
      ASSERT_TRUE(e.ok);
      ASSERT_TRUE(e.AllFinite());
      for (int i = 0; i < 15; ++i) {
        EXPECT_NEAR(e.residuals[i], expected[i], 1e-9)
            << "q0 " << q0.coeffs().transpose() << " dtheta " << dtheta.transpose() << " row " << i;
      }
      EXPECT_TRUE(GradientsMatch(prior, {&manifold, nullptr}, {x.data(), extra.data()}, 1e-7))
          << "q0 " << q0.coeffs().transpose() << " dtheta " << dtheta.transpose();
    }
  }
}

// The prior built from (H, b) reproduces them through the manifold at x0:
// J_t^T J_t = H and J_t^T r(x0) = b, J_t the tangent Jacobian.
TEST(SpatialMarginalizationPriorTest, ReproducesTheGaussNewtonSystemInTheTangentSpace) {
  std::mt19937 rng(9);
  const Eigen::MatrixXd H = RandomSpd(15, &rng);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd b(15);
  for (int i = 0; i < 15; ++i) b[i] = normal(rng);
  Eigen::MatrixXd J;
  Eigen::VectorXd r0;
  ASSERT_TRUE(FactorQuadraticCost(H, b, &J, &r0));
  ASSERT_EQ(J.rows(), 15);
  EXPECT_LT((J.transpose() * J - H).norm(), 1e-9 * H.norm());
  EXPECT_LT((J.transpose() * r0 - b).norm(), 1e-9 * (1.0 + b.norm()));
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x0 = SpatialX0(q0);
    const Eigen::Vector3d extra0(0.0, 0.05, 0.1);
    const MarginalizationPrior<Cv> prior(x0.data(), {3}, extra0, J, r0);
    const auto e = EvaluateNanFilled(prior, {x0.data(), extra0.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    const Eigen::MatrixXd tangent = TangentJacobian(e, x0, 15, 3);
    const Eigen::Map<const Eigen::VectorXd> r(e.residuals.data(), 15);
    EXPECT_LT((tangent.transpose() * tangent - H).norm(), 1e-9 * H.norm());
    EXPECT_LT((tangent.transpose() * r - b).norm(), 1e-9 * (1.0 + b.norm()));
  }
}

TEST(SpatialMarginalizationPriorTest, InitialPriorIsTheWhitenedTangentDifference) {
  Eigen::Matrix<double, 12, 1> stddev;
  stddev << 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0;
  for (const Eigen::Quaterniond& q0 : TestRotations()) {
    const Cv3dState x0 = SpatialX0(q0);
    std::unique_ptr<MarginalizationPrior<Cv>> prior(MarginalizationPrior<Cv>::Initial(x0.data(), stddev));
    ASSERT_EQ(prior->num_residuals(), 12);
    ASSERT_EQ(prior->parameter_block_sizes().size(), 1u);
    Eigen::Matrix<double, 12, 1> d;
    d << 0.01, -0.02, 0.0, 0.1, 0.0, -0.2, 0.5, 0.0, 0.0, 0.0, 1.0, -1.0;
    const Cv3dState x = HandPlus(x0, d);
    const auto e = EvaluateNanFilled(*prior, {x.data()});
    ASSERT_TRUE(e.ok);
    ASSERT_TRUE(e.AllFinite());
    for (int i = 0; i < 12; ++i) EXPECT_NEAR(e.residuals[i], d[i] / stddev[i], 1e-9) << i;
    const StateManifold<Cv> manifold;
    EXPECT_TRUE(GradientsMatch(*prior, {&manifold}, {x.data()}, 1e-7));
  }
}

// A variable with only a prior: the solve lands where J (x [-] x0) = -r0, i.e.
// x [-] x0 = -H^-1 b; with b = 0 it stays at x0 and its tangent covariance is H^-1.
TEST(SpatialMarginalizationPriorTest, PriorOnlyVariableSolvesToItsMean) {
  std::mt19937 rng(10);
  const Eigen::MatrixXd H = 100.0 * RandomSpd(12, &rng);
  Eigen::VectorXd b(12);
  for (int i = 0; i < 12; ++i) b[i] = 2.0 * std::sin(1.0 + i);
  for (const Eigen::Quaterniond& q0 : {TestRotations()[4], TestRotations()[5]}) {  // near pi, w < 0
    const Cv3dState x0 = SpatialX0(q0);
    Eigen::MatrixXd J;
    Eigen::VectorXd r0;
    ASSERT_TRUE(FactorQuadraticCost(H, b, &J, &r0));
    Cv3dState x = x0;
    ceres::Problem problem;
    problem.AddParameterBlock(x.data(), 13, new StateManifold<Cv>);
    problem.AddResidualBlock(new MarginalizationPrior<Cv>(x0.data(), {}, Eigen::VectorXd(), J, r0),
                             nullptr, x.data());
    ceres::Solver::Summary summary;
    ceres::Solve(TightSolverOptions(), &problem, &summary);
    ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
    EXPECT_LT(summary.final_cost, 1e-16);
    // x [-] x0 by hand (AngleAxisd for the rotation).
    Eigen::Matrix<double, 12, 1> delta;
    delta.segment<3>(kErrPosition) = x.segment<3>(Cv::kP) - x0.segment<3>(Cv::kP);
    delta.segment<3>(kErrRotation) = LogByAngleAxis(QuaternionOf(x0).conjugate() * QuaternionOf(x));
    delta.segment<3>(kErrVelocity) = x.segment<3>(Cv::kV) - x0.segment<3>(Cv::kV);
    delta.segment<3>(kErrAngularVelocity) = x.segment<3>(Cv::kW) - x0.segment<3>(Cv::kW);
    const Eigen::VectorXd expected = -H.ldlt().solve(b);
    EXPECT_LT((delta - expected).norm(), 1e-8) << delta.transpose() << "\n" << expected.transpose();

    // b = 0, started away from x0: back at x0, with the tangent covariance H^-1.
    ASSERT_TRUE(FactorQuadraticCost(H, Eigen::VectorXd::Zero(12), &J, &r0));
    Eigen::Matrix<double, 12, 1> start;
    start << 0.01, 0.0, -0.01, 0.05, -0.05, 0.02, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0;
    Cv3dState y = HandPlus(x0, start);
    ceres::Problem centred;
    centred.AddParameterBlock(y.data(), 13, new StateManifold<Cv>);
    centred.AddResidualBlock(new MarginalizationPrior<Cv>(x0.data(), {}, Eigen::VectorXd(), J, r0),
                             nullptr, y.data());
    ceres::Solve(TightSolverOptions(), &centred, &summary);
    ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
    Eigen::Matrix<double, 12, 1> back;
    Cv::Minus(y.data(), x0.data(), back.data());
    EXPECT_LT(back.norm(), 1e-9);
    ceres::Covariance::Options covariance_options;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{y.data(), y.data()}};
    ASSERT_TRUE(covariance.Compute(blocks, &centred));
    Eigen::Matrix<double, 12, 12, Eigen::RowMajor> sigma;
    ASSERT_TRUE(covariance.GetCovarianceBlockInTangentSpace(y.data(), y.data(), sigma.data()));
    const Eigen::MatrixXd H_inverse = H.inverse();
    EXPECT_LT((Eigen::MatrixXd(sigma) - H_inverse).norm(), 1e-6 * H_inverse.norm());
  }
}

}  // namespace
}  // namespace mocap
