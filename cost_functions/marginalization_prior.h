// Marginalization prior: the information of the states that left the window,
// kept as a linear cost on the parameter blocks that remain.
//
//   r = r0 + J (x [-] x0)                         (rank(H) residuals)
//
// x is the concatenation of the kept parameter blocks (any number, dynamic
// sizes, in the order given at construction), x0 the linearisation point
// (their values when the prior was built) and [-] the blocks' manifold Minus:
// elementwise difference, with the elements flagged as angles wrapped to
// [-pi, pi) (the yaw of a planar state). Its Jacobian is J (the Minus
// Jacobians are the identity for the planar state manifold).
//
// Built from the Gauss-Newton system of the factors touching the leaving
// state m, linearised at the current estimate (gradient b = J_f^T r_f,
// information H = J_f^T J_f over [m, kept]):
//   H' = H_kk - H_km H_mm^+ H_mk,  b' = b_k - H_km H_mm^+ b_m    (Schur complement)
// and factored as H' = V L V^T, J = L^1/2 V^T, r0 = L^-1/2 V^T b' over the
// eigenvalues above a relative floor, so that J^T J = H' and J^T r0 = b'.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <glog/logging.h>

#include "cost_functions/whitening.h"

namespace mocap {

// Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues
// below relative_floor * the largest count as zero).
inline Eigen::MatrixXd SymmetricPseudoInverse(const Eigen::MatrixXd& matrix,
                                              double relative_floor = 1e-12) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(matrix);
  const Eigen::VectorXd& values = eigen.eigenvalues();
  const double floor = relative_floor * std::max(values.cwiseAbs().maxCoeff(), 1e-300);
  Eigen::VectorXd inverse_values(values.size());
  for (int i = 0; i < values.size(); ++i) {
    inverse_values[i] = values[i] > floor ? 1.0 / values[i] : 0.0;
  }
  return eigen.eigenvectors() * inverse_values.asDiagonal() * eigen.eigenvectors().transpose();
}

// Eliminates the first num_marginalized variables of the system (H, b).
inline void SchurComplement(const Eigen::MatrixXd& information, const Eigen::VectorXd& gradient,
                            int num_marginalized, Eigen::MatrixXd* information_kept,
                            Eigen::VectorXd* gradient_kept) {
  const int m = num_marginalized;
  const int k = static_cast<int>(information.rows()) - m;
  CHECK_GE(m, 0);
  CHECK_GE(k, 0);
  const Eigen::MatrixXd h_mm_inverse = SymmetricPseudoInverse(information.topLeftCorner(m, m));
  const Eigen::MatrixXd h_km = information.bottomLeftCorner(k, m);
  const Eigen::MatrixXd gain = h_km * h_mm_inverse;
  *information_kept = information.bottomRightCorner(k, k) - gain * h_km.transpose();
  *information_kept = 0.5 * (*information_kept + information_kept->transpose()).eval();
  *gradient_kept = gradient.tail(k) - gain * gradient.head(m);
}

// Factors H = J^T J, b = J^T r0 (see the header comment). Returns false when H
// has no eigenvalue above the floor (no information left).
inline bool FactorQuadraticCost(const Eigen::MatrixXd& information, const Eigen::VectorXd& gradient,
                                Eigen::MatrixXd* jacobian, Eigen::VectorXd* r0,
                                double relative_floor = 1e-10) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(information);
  const Eigen::VectorXd& values = eigen.eigenvalues();
  if (values.size() == 0 || values.maxCoeff() <= 0.0) return false;
  const double floor = relative_floor * values.maxCoeff();
  std::vector<int> kept;
  for (int i = 0; i < values.size(); ++i) {
    if (values[i] > floor) kept.push_back(i);
  }
  const int rank = static_cast<int>(kept.size());
  jacobian->resize(rank, information.cols());
  r0->resize(rank);
  for (int row = 0; row < rank; ++row) {
    const int i = kept[row];
    const double root = std::sqrt(values[i]);
    jacobian->row(row) = root * eigen.eigenvectors().col(i).transpose();
    (*r0)[row] = eigen.eigenvectors().col(i).dot(gradient) / root;
  }
  return true;
}

class MarginalizationPriorFactor : public ceres::CostFunction {
 public:
  // block_sizes: sizes of the kept parameter blocks in order; x0: their
  // concatenated values at linearisation; is_angle: per element of x0, whether
  // it is an angle (wrapped in x [-] x0); jacobian (rows x sum(block_sizes)), r0 (rows).
  MarginalizationPriorFactor(const std::vector<int>& block_sizes, Eigen::VectorXd x0,
                             std::vector<bool> is_angle, Eigen::MatrixXd jacobian,
                             Eigen::VectorXd r0)
      : x0_(std::move(x0)),
        is_angle_(std::move(is_angle)),
        jacobian_(std::move(jacobian)),
        r0_(std::move(r0)) {
    int total = 0;
    for (int size : block_sizes) {
      CHECK_GT(size, 0);
      mutable_parameter_block_sizes()->push_back(size);
      offsets_.push_back(total);
      total += size;
    }
    CHECK_EQ(x0_.size(), total);
    CHECK_EQ(static_cast<int>(is_angle_.size()), total);
    CHECK_EQ(jacobian_.cols(), total);
    CHECK_EQ(jacobian_.rows(), r0_.size());
    set_num_residuals(static_cast<int>(r0_.size()));
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int total = static_cast<int>(x0_.size());
    Eigen::VectorXd delta(total);
    const std::vector<int32_t>& sizes = parameter_block_sizes();
    for (size_t b = 0; b < sizes.size(); ++b) {
      for (int i = 0; i < sizes[b]; ++i) {
        const int e = offsets_[b] + i;
        const double d = parameters[b][i] - x0_[e];
        delta[e] = is_angle_[e] ? WrapAngleDiff(d) : d;
      }
    }
    Eigen::Map<Eigen::VectorXd>(residuals, r0_.size()) = r0_ + jacobian_ * delta;
    if (jacobians != nullptr) {
      for (size_t b = 0; b < sizes.size(); ++b) {
        if (jacobians[b] == nullptr) continue;
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            jacobians[b], r0_.size(), sizes[b]) = jacobian_.middleCols(offsets_[b], sizes[b]);
      }
    }
    return true;
  }

  const Eigen::VectorXd& x0() const { return x0_; }
  const Eigen::MatrixXd& jacobian() const { return jacobian_; }
  const Eigen::VectorXd& r0() const { return r0_; }

 private:
  std::vector<int> offsets_;
  const Eigen::VectorXd x0_;
  const std::vector<bool> is_angle_;
  const Eigen::MatrixXd jacobian_;
  const Eigen::VectorXd r0_;
};

}  // namespace mocap
