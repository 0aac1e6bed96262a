// Marginalization prior of the 3D window: the information of the states that
// left the window, kept as a linear cost on the blocks that remain,
//
//   r = r0 + J (x [-] x0)                                    (rows of J residuals)
//
// where x [-] x0 stacks, block by block, the tangent-space difference of the
// block's manifold:
//   - Euclidean blocks (position, velocity, angular velocity): x - x0;
//   - quaternion blocks (Eigen storage x, y, z, w, ceres::EigenQuaternionManifold):
//     the manifold's Minus, delta = theta/2 * axis of q (x) q0^-1 (Ceres's
//     convention: Plus(q0, delta) = [sin|delta| delta/|delta|, cos|delta|] (x) q0,
//     a world-frame rotation by 2|delta|), taking the shorter of +-q (x) q0^-1.
// J is over the concatenated tangent spaces (3 per quaternion block), built by
// the Schur complement of the leaving state on the Gauss-Newton system in those
// same tangent coordinates (SchurComplement / FactorQuadraticCost in
// marginalization_prior.h). Autodiff on the ambient parameters; the solver
// multiplies by the manifold's PlusJacobian, which makes the tangent Jacobian J
// at x = x0. The initial prior of the first state is the same cost with
// J = diag(1 / stddev) and r0 = 0.
#pragma once

#include <cmath>
#include <vector>

#include <ceres/dynamic_autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <glog/logging.h>

#include "cost_functions/whitening.h"

namespace mocap {

// delta with EigenQuaternionManifold::Plus(q0, delta) == q (up to sign), for
// doubles and Jets. Eigen storage (x, y, z, w) for q and q0.
template <typename T>
Eigen::Matrix<T, 3, 1> EigenQuaternionTangentMinus(const T* q, const Eigen::Quaterniond& q0) {
  using std::atan2;
  using std::sqrt;
  const Eigen::Map<const Eigen::Quaternion<T>> q_map(q);
  Eigen::Quaternion<T> d = q_map * q0.conjugate().cast<T>();
  if (ScalarPart(d.w()) < 0.0) d.coeffs() = -d.coeffs();
  const Eigen::Matrix<T, 3, 1> u = d.vec();
  const T u_squared = u.squaredNorm();
  if (ScalarPart(u_squared) < 1e-24) return u / d.w();  // first order at zero (finite Jets)
  const T u_norm = sqrt(u_squared);
  return u * (atan2(u_norm, d.w()) / u_norm);
}

class SpatialMarginalizationPrior {
 public:
  enum class BlockKind { kEuclidean3, kQuaternion };

  // kinds: per kept block; x0: per block its ambient value (3 or 4 entries);
  // jacobian: rows x (3 * blocks); r0: rows.
  SpatialMarginalizationPrior(std::vector<BlockKind> kinds, std::vector<Eigen::Vector4d> x0,
                              Eigen::MatrixXd jacobian, Eigen::VectorXd r0)
      : kinds_(std::move(kinds)),
        x0_(std::move(x0)),
        jacobian_(std::move(jacobian)),
        r0_(std::move(r0)) {
    CHECK_EQ(kinds_.size(), x0_.size());
    CHECK_EQ(jacobian_.cols(), 3 * static_cast<int>(kinds_.size()));
    CHECK_EQ(jacobian_.rows(), r0_.size());
  }

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const {
    const int n = static_cast<int>(kinds_.size());
    Eigen::Matrix<T, Eigen::Dynamic, 1> delta(3 * n);
    for (int b = 0; b < n; ++b) {
      if (kinds_[b] == BlockKind::kEuclidean3) {
        for (int i = 0; i < 3; ++i) delta[3 * b + i] = parameters[b][i] - T(x0_[b][i]);
      } else {
        const Eigen::Quaterniond q0(x0_[b][3], x0_[b][0], x0_[b][1], x0_[b][2]);
        delta.template segment<3>(3 * b) = EigenQuaternionTangentMinus(parameters[b], q0);
      }
    }
    Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, 1>>(residuals, r0_.size()) =
        r0_.cast<T>() + jacobian_.cast<T>() * delta;
    return true;
  }

  static ceres::CostFunction* Create(const std::vector<BlockKind>& kinds,
                                     const std::vector<Eigen::Vector4d>& x0,
                                     const Eigen::MatrixXd& jacobian, const Eigen::VectorXd& r0) {
    auto* cost = new ceres::DynamicAutoDiffCostFunction<SpatialMarginalizationPrior, 4>(
        new SpatialMarginalizationPrior(kinds, x0, jacobian, r0));
    for (BlockKind kind : kinds) {
      cost->AddParameterBlock(kind == BlockKind::kQuaternion ? 4 /* q (x, y, z, w) */
                                                             : 3 /* vector, m or m/s or rad/s */);
    }
    cost->SetNumResiduals(static_cast<int>(r0.size()) /* whitened prior rows */);
    return cost;
  }

 private:
  const std::vector<BlockKind> kinds_;
  const std::vector<Eigen::Vector4d> x0_;
  const Eigen::MatrixXd jacobian_;
  const Eigen::VectorXd r0_;
};

}  // namespace mocap
