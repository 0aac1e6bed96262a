#include "cost_functions/whitening.h"

#include <cmath>

#include <Eigen/Core>
#include <gtest/gtest.h>

namespace mocap {
namespace {

TEST(WhiteningTest, SqrtInformationSquaresToNonDiagonalInformation) {
  Eigen::Matrix3d information;
  information << 4.0, 1.2, -0.5,
                 1.2, 2.0, 0.3,
                 -0.5, 0.3, 1.5;
  const Eigen::Matrix3d S = SqrtInformation(information);
  EXPECT_LT((S.transpose() * S - information).norm(), 1e-12);
  // Upper triangular (S = L^T).
  EXPECT_DOUBLE_EQ(S(1, 0), 0.0);
  EXPECT_DOUBLE_EQ(S(2, 0), 0.0);
  EXPECT_DOUBLE_EQ(S(2, 1), 0.0);
  // The bug this guards against: L itself does not square to the information.
  const Eigen::Matrix3d L = S.transpose();
  EXPECT_GT((L.transpose() * L - information).norm(), 1e-3);
}

TEST(WhiteningTest, DynamicSizeAndCovarianceForm) {
  Eigen::MatrixXd covariance(2, 2);
  covariance << 0.04, 0.01, 0.01, 0.09;
  const Eigen::MatrixXd S = SqrtInformationFromCovariance(covariance);
  EXPECT_LT((S.transpose() * S * covariance - Eigen::MatrixXd::Identity(2, 2)).norm(), 1e-12);
  // A whitened residual of one standard deviation along a principal axis has unit norm.
  const Eigen::Vector2d e(0.2, 0.0);  // 1 sigma of x when uncorrelated; here correlated:
  const double mahalanobis = std::sqrt(e.dot(covariance.inverse() * e));
  EXPECT_NEAR((S * e).norm(), mahalanobis, 1e-12);
}

TEST(WhiteningTest, StddevGivesDiagonal) {
  const Eigen::Matrix2d S = SqrtInformationFromStddev<2>(Eigen::Vector2d(0.001, 0.5));
  EXPECT_DOUBLE_EQ(S(0, 0), 1000.0);
  EXPECT_DOUBLE_EQ(S(1, 1), 2.0);
  EXPECT_DOUBLE_EQ(S(0, 1), 0.0);
}

TEST(WhiteningTest, WrapAngleDiffKeepsRangeAndSlope) {
  constexpr double kPi = 3.14159265358979323846;
  EXPECT_NEAR(WrapAngleDiff(2.0 * kPi - 0.1), -0.1, 1e-12);
  EXPECT_NEAR(WrapAngleDiff(-2.0 * kPi + 0.1), 0.1, 1e-12);
  EXPECT_NEAR(WrapAngleDiff(0.3), 0.3, 1e-15);
  EXPECT_NEAR(WrapAngleDiff(kPi + 0.01), -kPi + 0.01, 1e-12);
  for (double a = -20.0; a < 20.0; a += 0.37) {
    const double w = WrapAngleDiff(a);
    EXPECT_GE(w, -kPi);
    EXPECT_LT(w, kPi);
    EXPECT_NEAR(std::remainder(w - a, 2.0 * kPi), 0.0, 1e-9);
  }
}

}  // namespace
}  // namespace mocap
