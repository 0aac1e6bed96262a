// Marginalization prior: the information of the states that left the window,
// kept as a linear cost on the parameter blocks that remain.
//
//   r = r0 + J (x [-] x0)                         (rank(H) residuals)
//
// x is the kept blocks: the state of the oldest remaining tick (a model's
// state, mocap/model/state_model.h) and the persistent Euclidean blocks (the
// layout, the model's parameters), in the order given at construction; x0 the
// linearisation point (their values when the prior was built) and [-] the
// state manifold's Minus (StateManifold<Model>: the planar yaw difference
// wrapped, the spatial rotation Log(q0^-1 q) in the body frame), the plain
// difference for the Euclidean blocks. J is over the tangent spaces; the
// Jacobian with respect to the state's ambient parameters is J dMinus/dx
// (the identity for the planar states). The initial prior of a first state is
// the same cost with J = diag(1 / stddev) and r0 = 0 (Initial).
//
// Built from the Gauss-Newton system of the factors touching the leaving
// state m, linearised at the current estimate (gradient b = J_f^T r_f,
// information H = J_f^T J_f over [m, kept]):
//   H' = H_kk - H_km H_mm^+ H_mk,  b' = b_k - H_km H_mm^+ b_m    (Schur complement)
// and factored as H' = V L V^T, J = L^1/2 V^T, r0 = L^-1/2 V^T b' over the
// eigenvalues above a relative floor, so that J^T J = H' and J^T r0 = b'.
// Where a block is well conditioned (its reciprocal condition number, as
// Eigen's LLT estimates it, at least kCholeskyMinRcond times that floor,
// so that no eigenvalue can be near it), both steps take the Cholesky factor
// H = L L^T instead of the eigendecomposition: H_mm^+ = H_mm^-1 through L,
// and J = L^T, r0 = L^-1 b'. That is the same quadratic (J^T J = H', J^T r0 =
// b'), equal up to rounding, at a fraction of the cost.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <glog/logging.h>

#include "cost_functions/state_manifold.h"
#include "cost_functions/whitening.h"

namespace mocap {

// How far above an eigenvalue floor a matrix's estimated reciprocal
// condition number must be for the Cholesky paths (see the header comment):
// the estimate is within a small factor of the true one, and the L1 and the
// spectral condition numbers differ by at most the dimension.
constexpr double kCholeskyMinRcond = 1e3;

// The Cholesky factor of a symmetric matrix when it is positive definite with
// a reciprocal condition number of at least min_rcond; false otherwise.
inline bool WellConditionedCholesky(const Eigen::MatrixXd& matrix, double min_rcond,
                                    Eigen::LLT<Eigen::MatrixXd>* llt) {
  if (matrix.rows() == 0) return false;
  llt->compute(matrix);
  return llt->info() == Eigen::Success && llt->rcond() >= min_rcond;
}

// Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues
// below relative_floor * the largest count as zero).
constexpr double kPseudoInverseRelativeFloor = 1e-12;
inline Eigen::MatrixXd SymmetricPseudoInverse(const Eigen::MatrixXd& matrix,
                                              double relative_floor = kPseudoInverseRelativeFloor) {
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
  Eigen::LLT<Eigen::MatrixXd> llt;
  if (WellConditionedCholesky(information.topLeftCorner(m, m),
                              kCholeskyMinRcond * kPseudoInverseRelativeFloor, &llt)) {
    // H_km H_mm^-1 H_mk = W^T W and H_km H_mm^-1 b_m = W^T w, W = L^-1 H_mk, w = L^-1 b_m.
    const Eigen::MatrixXd w = llt.matrixL().solve(information.topRightCorner(m, k));
    const Eigen::VectorXd w_b = llt.matrixL().solve(gradient.head(m));
    *information_kept = information.bottomRightCorner(k, k) - w.transpose() * w;
    *information_kept = 0.5 * (*information_kept + information_kept->transpose()).eval();
    *gradient_kept = gradient.tail(k) - w.transpose() * w_b;
    return;
  }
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
  Eigen::LLT<Eigen::MatrixXd> llt;
  if (WellConditionedCholesky(information, kCholeskyMinRcond * relative_floor, &llt)) {
    *jacobian = llt.matrixU();
    *r0 = llt.matrixL().solve(gradient);
    return true;
  }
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

template <class Model>
class MarginalizationPrior : public ceres::CostFunction {
 public:
  static constexpr int kState = Model::kStateSize;
  static constexpr int kTangent = Model::kTangentSize;

  // The blocks: the state x [kState] first (linearised at x0_state), then
  // Euclidean blocks of extra_sizes (linearised at x0_extra, concatenated).
  // jacobian: rows x (kTangent + sum(extra_sizes)); r0: rows.
  MarginalizationPrior(const double* x0_state, const std::vector<int>& extra_sizes,
                       Eigen::VectorXd x0_extra, Eigen::MatrixXd jacobian, Eigen::VectorXd r0)
      : x0_extra_(std::move(x0_extra)), jacobian_(std::move(jacobian)), r0_(std::move(r0)) {
    std::copy(x0_state, x0_state + kState, x0_state_);
    mutable_parameter_block_sizes()->push_back(kState);
    int total = 0;
    for (int size : extra_sizes) {
      CHECK_GT(size, 0);
      mutable_parameter_block_sizes()->push_back(size);
      extra_offsets_.push_back(total);
      total += size;
    }
    CHECK_EQ(x0_extra_.size(), total);
    CHECK_EQ(jacobian_.cols(), kTangent + total);
    CHECK_EQ(jacobian_.rows(), r0_.size());
    set_num_residuals(static_cast<int>(r0_.size()));
  }

  // The prior of a first state alone: r = diag(1 / stddev) (x [-] x0).
  static MarginalizationPrior* Initial(const double* x0_state,
                                       const Eigen::Matrix<double, kTangent, 1>& stddev) {
    return new MarginalizationPrior(x0_state, {}, Eigen::VectorXd(),
                                    Eigen::MatrixXd(stddev.cwiseInverse().asDiagonal()),
                                    Eigen::VectorXd::Zero(kTangent));
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const int total = static_cast<int>(x0_extra_.size());
    const int rows = static_cast<int>(r0_.size());
    Eigen::Matrix<double, kTangent, kState, Eigen::RowMajor> minus_jacobian;
    Eigen::VectorXd delta(kTangent + total);
    if constexpr (Model::kEuclideanChart) {
      Model::Minus(parameters[0], x0_state_, delta.data());
    } else {
      StateManifold<Model>::MinusJacobianAt(parameters[0], x0_state_, minus_jacobian.data(),
                                            delta.data());
    }
    const std::vector<int32_t>& sizes = parameter_block_sizes();
    for (size_t b = 1; b < sizes.size(); ++b) {
      const int offset = extra_offsets_[b - 1];
      for (int i = 0; i < sizes[b]; ++i) {
        delta[kTangent + offset + i] = parameters[b][i] - x0_extra_[offset + i];
      }
    }
    Eigen::Map<Eigen::VectorXd> residual_vector(residuals, rows);
    residual_vector = r0_ + jacobian_ * delta;
    if (jacobians == nullptr) return true;
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    if (jacobians[0] != nullptr) {
      Eigen::Map<RowMajor> j(jacobians[0], rows, kState);
      if constexpr (Model::kEuclideanChart) {
        j = jacobian_.leftCols(kTangent);
      } else {
        j = jacobian_.leftCols(kTangent) * minus_jacobian;
      }
    }
    for (size_t b = 1; b < sizes.size(); ++b) {
      if (jacobians[b] == nullptr) continue;
      Eigen::Map<RowMajor> jacobian_b(jacobians[b], rows, sizes[b]);
      jacobian_b = jacobian_.middleCols(kTangent + extra_offsets_[b - 1], sizes[b]);
    }
    return true;
  }

  const double* x0_state() const { return x0_state_; }
  const Eigen::VectorXd& x0_extra() const { return x0_extra_; }
  const Eigen::MatrixXd& jacobian() const { return jacobian_; }
  const Eigen::VectorXd& r0() const { return r0_; }

 private:
  double x0_state_[kState];
  std::vector<int> extra_offsets_;
  const Eigen::VectorXd x0_extra_;
  const Eigen::MatrixXd jacobian_;
  const Eigen::VectorXd r0_;
};

}  // namespace mocap
