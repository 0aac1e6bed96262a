// Whitening of residuals by the square-root information, in one place for all
// factors of the window smoother.
//
// A factor with residual e and covariance C (information I = C^-1) minimises
// e^T I e = |S e|^2 with S^T S = I. With the Cholesky factor I = L L^T the
// square-root information is S = L^T (the upper factor U). Using L itself
// (llt().matrixL(), as the Ceres pose-graph example does) is wrong for a
// non-diagonal information: L^T L != L L^T.
#pragma once

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/Core>
#include <glog/logging.h>

#include "mocap/core/math.h"

namespace mocap {

// S with S^T S == information. information must be symmetric positive
// definite (a programmer error otherwise: noise values are validated as options).
template <typename Derived>
Eigen::Matrix<double, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>
SqrtInformation(const Eigen::MatrixBase<Derived>& information) {
  using Matrix =
      Eigen::Matrix<double, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>;
  CHECK_EQ(information.rows(), information.cols());
  const Eigen::LLT<Matrix> llt(information.eval());
  CHECK(llt.info() == Eigen::Success) << "information matrix is not positive definite";
  return llt.matrixU();  // = L^T
}

// S for a covariance C: information C^-1, computed once when a factor is built
// (never inside Evaluate).
template <typename Derived>
Eigen::Matrix<double, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime>
SqrtInformationFromCovariance(const Eigen::MatrixBase<Derived>& covariance) {
  return SqrtInformation(covariance.inverse().eval());
}

// S = diag(1 / stddev) for independent residual components.
template <int N>
Eigen::Matrix<double, N, N> SqrtInformationFromStddev(const Eigen::Matrix<double, N, 1>& stddev) {
  CHECK((stddev.array() > 0.0).all()) << "standard deviations must be positive";
  return stddev.cwiseInverse().asDiagonal();
}

}  // namespace mocap
