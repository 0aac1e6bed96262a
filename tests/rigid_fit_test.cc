// Tests of the one rigid fit, FitRigidTransform<kDim>, in 2D and 3D (typed
// tests run each case in both dimensions; hand-checked fits per dimension;
// the 2D fit against the atan2 solution), and of the mean layout built on it.
#include "mocap/model/rigid_fit.h"

#include <cmath>
#include <limits>
#include <random>
#include <type_traits>

#include <gtest/gtest.h>

#include "atan2_fit_oracle.h"

namespace mocap {
namespace {

template <int kDim>
using VectorD = Eigen::Matrix<double, kDim, 1>;
template <int kDim>
using MatrixD = Eigen::Matrix<double, kDim, kDim>;

template <int kDim>
VectorD<kDim> RandomVector(std::mt19937_64* rng, double scale) {
  std::uniform_real_distribution<double> uniform(-scale, scale);
  VectorD<kDim> v;
  for (int i = 0; i < kDim; ++i) v(i) = uniform(*rng);
  return v;
}

template <int kDim>
MatrixD<kDim> RandomRotation(std::mt19937_64* rng);

template <>
MatrixD<2> RandomRotation<2>(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> uniform(-M_PI, M_PI);
  return Eigen::Rotation2Dd(uniform(*rng)).toRotationMatrix();
}

template <>
MatrixD<3> RandomRotation<3>(std::mt19937_64* rng) {
  const Eigen::Vector3d v = RandomVector<3>(rng, 1.0);
  return Eigen::Quaterniond(0.7, v.x(), v.y(), v.z()).normalized().toRotationMatrix();
}

// A rotation by an angle in [-max_angle_rad, max_angle_rad] (3D: about a random axis).
template <int kDim>
MatrixD<kDim> SmallRotation(std::mt19937_64* rng, double max_angle_rad);

template <>
MatrixD<2> SmallRotation<2>(std::mt19937_64* rng, double max_angle_rad) {
  std::uniform_real_distribution<double> uniform(-max_angle_rad, max_angle_rad);
  return Eigen::Rotation2Dd(uniform(*rng)).toRotationMatrix();
}

template <>
MatrixD<3> SmallRotation<3>(std::mt19937_64* rng, double max_angle_rad) {
  std::uniform_real_distribution<double> uniform(-max_angle_rad, max_angle_rad);
  return Eigen::AngleAxisd(uniform(*rng), RandomVector<3>(rng, 1.0).normalized()).toRotationMatrix();
}

// Angle of the rotation a^T b, rad.
double RotationAngleRad(const Eigen::Matrix2d& a, const Eigen::Matrix2d& b) {
  const Eigen::Matrix2d d = a.transpose() * b;
  return std::abs(std::atan2(d(1, 0), d(0, 0)));
}
double RotationAngleRad(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

// The weighted sum of squared residuals of a pose.
template <int kDim>
double SumSquaredM2(const MatrixD<kDim>& R, const VectorD<kDim>& t,
                    const std::vector<VectorD<kDim>>& from, const std::vector<VectorD<kDim>>& to,
                    const std::vector<double>& weights) {
  double sum = 0.0;
  for (size_t i = 0; i < from.size(); ++i) {
    sum += (weights.empty() ? 1.0 : weights[i]) * (R * from[i] + t - to[i]).squaredNorm();
  }
  return sum;
}

template <typename Dim>
class RigidFitDimTest : public ::testing::Test {};
using Dims = ::testing::Types<std::integral_constant<int, 2>, std::integral_constant<int, 3>>;
TYPED_TEST_SUITE(RigidFitDimTest, Dims);

TYPED_TEST(RigidFitDimTest, RecoversKnownPoseExactly) {
  constexpr int kDim = TypeParam::value;
  std::mt19937_64 rng(42);
  for (int trial = 0; trial < 20; ++trial) {
    const MatrixD<kDim> R = RandomRotation<kDim>(&rng);
    const VectorD<kDim> t = RandomVector<kDim>(&rng, 2.0);
    std::vector<VectorD<kDim>> from, to;
    for (int i = 0; i < kDim + trial % 5; ++i) {  // from the minimum kDim points up
      from.push_back(RandomVector<kDim>(&rng, 0.3));
      to.push_back(R * from.back() + t);
    }
    RigidFit<kDim> fit;
    ASSERT_TRUE(FitRigidTransform<kDim>(from, to, {}, &fit)) << trial;
    EXPECT_EQ(fit.failure, RigidFitFailure::kNone);
    EXPECT_EQ(fit.num_points, static_cast<int>(from.size()));
    EXPECT_LT(RotationAngleRad(fit.R_to_from, R), 1e-9) << trial;
    EXPECT_LT((fit.t_to_from_m - t).norm(), 1e-9) << trial;
    EXPECT_LT(fit.rms_residual_m, 1e-9);
    EXPECT_NEAR(fit.R_to_from.determinant(), 1.0, 1e-12);
    EXPECT_FALSE(fit.reflection_fixed);
    EXPECT_LT((fit.T_to_from() * from[0] - to[0]).norm(), 1e-9);
  }
}

TYPED_TEST(RigidFitDimTest, NoisyFitIsTheLeastSquaresMinimum) {
  constexpr int kDim = TypeParam::value;
  std::mt19937_64 rng(7);
  const MatrixD<kDim> R = RandomRotation<kDim>(&rng);
  const VectorD<kDim> t = RandomVector<kDim>(&rng, 2.0);
  std::normal_distribution<double> noise(0.0, 1e-3);
  std::vector<VectorD<kDim>> from, to;
  for (int i = 0; i < 8; ++i) {
    from.push_back(RandomVector<kDim>(&rng, 0.2));
    VectorD<kDim> n;
    for (int k = 0; k < kDim; ++k) n(k) = noise(rng);
    to.push_back(R * from.back() + t + n);
  }
  RigidFit<kDim> fit;
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, {}, &fit));
  EXPECT_LT((fit.t_to_from_m - t).norm(), 2e-3);
  EXPECT_LT(RotationAngleRad(fit.R_to_from, R), 2e-2);
  EXPECT_GT(fit.rms_residual_m, 1e-4);
  EXPECT_LT(fit.rms_residual_m, 3e-3);
  const double fit_sq = SumSquaredM2<kDim>(fit.R_to_from, fit.t_to_from_m, from, to, {});
  EXPECT_NEAR(fit.rms_residual_m, std::sqrt(fit_sq / from.size()), 1e-15);
  // The truth cannot do better than the fit, and neither can small rotations
  // and shifts of the fit (a minimum, not only a stationary point).
  EXPECT_LE(fit_sq, SumSquaredM2<kDim>(R, t, from, to, {}) + 1e-18);
  for (int trial = 0; trial < 50; ++trial) {
    const MatrixD<kDim> turn = SmallRotation<kDim>(&rng, 1e-3);
    const VectorD<kDim> shift = RandomVector<kDim>(&rng, 1e-3);
    EXPECT_LE(fit_sq,
              SumSquaredM2<kDim>(turn * fit.R_to_from, fit.t_to_from_m + shift, from, to, {}) + 1e-18)
        << trial;
  }
}

TYPED_TEST(RigidFitDimTest, WeightsActLikeRepeatedPointsAndZeroIgnoresAPoint) {
  constexpr int kDim = TypeParam::value;
  std::mt19937_64 rng(19);
  const MatrixD<kDim> R = RandomRotation<kDim>(&rng);
  const VectorD<kDim> t = RandomVector<kDim>(&rng, 1.0);
  std::vector<VectorD<kDim>> from, to;
  for (int i = 0; i < 5; ++i) {
    from.push_back(RandomVector<kDim>(&rng, 0.2));
    to.push_back(R * from.back() + t + RandomVector<kDim>(&rng, 0.01));
  }
  // Weight 3 on point 1 == point 1 three times.
  std::vector<double> weights(from.size(), 1.0);
  weights[1] = 3.0;
  std::vector<VectorD<kDim>> from_repeated = from, to_repeated = to;
  for (int copy = 0; copy < 2; ++copy) {
    from_repeated.push_back(from[1]);
    to_repeated.push_back(to[1]);
  }
  RigidFit<kDim> weighted, repeated, unweighted;
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, weights, &weighted));
  ASSERT_TRUE(FitRigidTransform<kDim>(from_repeated, to_repeated, {}, &repeated));
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, {}, &unweighted));
  EXPECT_LT((weighted.R_to_from - repeated.R_to_from).norm(), 1e-12);
  EXPECT_LT((weighted.t_to_from_m - repeated.t_to_from_m).norm(), 1e-12);
  EXPECT_NEAR(weighted.rms_residual_m, repeated.rms_residual_m, 1e-15);
  EXPECT_GT((weighted.t_to_from_m - unweighted.t_to_from_m).norm(), 1e-5);
  // Scaling every weight changes nothing.
  std::vector<double> scaled = weights;
  for (double& w : scaled) w *= 1e-4;
  RigidFit<kDim> small;
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, scaled, &small));
  EXPECT_LT((small.t_to_from_m - weighted.t_to_from_m).norm(), 1e-12);
  EXPECT_NEAR(small.rms_residual_m, weighted.rms_residual_m, 1e-15);

  // A gross outlier with zero weight is ignored entirely (even a NaN one).
  std::vector<double> drop(from.size(), 1.0);
  drop[0] = 0.0;
  std::vector<VectorD<kDim>> from_rest(from.begin() + 1, from.end());
  std::vector<VectorD<kDim>> to_rest(to.begin() + 1, to.end());
  RigidFit<kDim> rest;
  ASSERT_TRUE(FitRigidTransform<kDim>(from_rest, to_rest, {}, &rest));
  to[0] = VectorD<kDim>::Constant(std::numeric_limits<double>::quiet_NaN());
  RigidFit<kDim> dropped;
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, drop, &dropped));
  EXPECT_EQ(dropped.num_points, 4);
  EXPECT_LT((dropped.R_to_from - rest.R_to_from).norm(), 1e-12);
  EXPECT_LT((dropped.t_to_from_m - rest.t_to_from_m).norm(), 1e-12);
  EXPECT_NEAR(dropped.rms_residual_m, rest.rms_residual_m, 1e-15);
}

TYPED_TEST(RigidFitDimTest, WeightedFitByHand) {
  // The 2 kDim points +-e_i onto themselves, except +e_last moved 0.6 m
  // outwards, with weight w on it. By symmetry H is diagonal and positive, so
  // R = I, and t is the weighted mean offset: 0.6 w / (2 kDim - 1 + w) along
  // e_last. Residuals: t on the unmoved points, 0.6 - t on the moved one.
  constexpr int kDim = TypeParam::value;
  using Vector = VectorD<kDim>;
  std::vector<Vector> from, to;
  for (int axis = 0; axis < kDim; ++axis) {
    for (double sign : {-1.0, 1.0}) {
      from.push_back(sign * Vector::Unit(axis));
      to.push_back(from.back());
    }
  }
  to.back()(kDim - 1) += 0.6;  // +e_last
  for (double w : {0.0, 1.0, 7.0}) {
    std::vector<double> weights(from.size(), 1.0);
    weights.back() = w;
    RigidFit<kDim> fit;
    ASSERT_TRUE(FitRigidTransform<kDim>(from, to, weights, &fit)) << w;
    const double t_m = 0.6 * w / (2 * kDim - 1 + w);
    EXPECT_LT((fit.R_to_from - MatrixD<kDim>::Identity()).norm(), 1e-12) << w;
    EXPECT_LT((fit.t_to_from_m - t_m * Vector::Unit(kDim - 1)).norm(), 1e-12) << w;
    const double sum_sq_m2 = (2 * kDim - 1) * t_m * t_m + w * (0.6 - t_m) * (0.6 - t_m);
    EXPECT_NEAR(fit.rms_residual_m, std::sqrt(sum_sq_m2 / (2 * kDim - 1 + w)), 1e-12) << w;
    EXPECT_EQ(fit.num_points, w > 0.0 ? 2 * kDim : 2 * kDim - 1);
  }
}

TYPED_TEST(RigidFitDimTest, RefusesTooFewCoincidentOrNonFinitePointsWithoutCrashing) {
  constexpr int kDim = TypeParam::value;
  using Vector = VectorD<kDim>;
  RigidFit<kDim> fit;
  std::vector<Vector> enough;  // kDim points, not coincident
  for (int i = 0; i < kDim; ++i) enough.push_back(0.1 * Vector::Unit(i));
  ASSERT_TRUE(FitRigidTransform<kDim>(enough, enough, {}, &fit));

  const std::vector<Vector> too_few(enough.begin(), enough.end() - 1);
  EXPECT_FALSE(FitRigidTransform<kDim>(too_few, too_few, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kTooFewPoints);
  EXPECT_EQ(fit.num_points, kDim - 1);
  std::vector<double> one_zero(kDim, 1.0);
  one_zero[1] = 0.0;
  EXPECT_FALSE(FitRigidTransform<kDim>(enough, enough, one_zero, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kTooFewPoints);
  EXPECT_FALSE(FitRigidTransform<kDim>({}, {}, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kTooFewPoints);

  EXPECT_FALSE(FitRigidTransform<kDim>(enough, too_few, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kSizeMismatch);
  EXPECT_FALSE(FitRigidTransform<kDim>(enough, enough, {1.0}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kSizeMismatch);

  const std::vector<Vector> same(kDim + 1, Vector::Constant(1.0));
  EXPECT_FALSE(FitRigidTransform<kDim>(same, same, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kCoincidentPoints);
  // Within a fraction of a micrometre of each other: still coincident.
  std::vector<Vector> nearly = same;
  nearly[0] += Vector::Constant(1e-7);
  EXPECT_FALSE(FitRigidTransform<kDim>(nearly, nearly, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kCoincidentPoints);
  // Coincident `to` points are a valid (if uninformative) target.
  EXPECT_TRUE(FitRigidTransform<kDim>(enough, std::vector<Vector>(kDim, Vector::Zero()), {}, &fit));
  EXPECT_NEAR(fit.R_to_from.determinant(), 1.0, 1e-12);

  std::vector<Vector> with_nan = enough;
  with_nan[0](0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(FitRigidTransform<kDim>(with_nan, enough, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kNonFinitePoint);
  with_nan[0](0) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(FitRigidTransform<kDim>(enough, with_nan, {}, &fit));
  EXPECT_EQ(fit.failure, RigidFitFailure::kNonFinitePoint);
}

TYPED_TEST(RigidFitDimTest, MirrorImageIsFixedToTheBestProperRotation) {
  // Points symmetric about the origin on the axes, at 0.1, 0.2 (and 0.3) m;
  // `to` is their mirror image in the last axis. H = diag(0.02, 0.08[, 0.18])
  // with the last entry negated: the best rotation flips the smallest
  // singular direction (x) too, R = diag(-1, ..., -1) in 2D (a half turn) and
  // diag(-1, 1, -1) in 3D (a half turn about y). The x markers are then
  // 0.2 m off, the others exact: rms = sqrt(2 * 0.2^2 / (2 kDim)).
  constexpr int kDim = TypeParam::value;
  using Vector = VectorD<kDim>;
  std::vector<Vector> from, to;
  for (int axis = 0; axis < kDim; ++axis) {
    for (double sign : {1.0, -1.0}) {
      from.push_back(sign * 0.1 * (axis + 1) * Vector::Unit(axis));
      Vector mirrored = from.back();
      mirrored(kDim - 1) *= -1.0;
      to.push_back(mirrored + Vector::Constant(1.0));
    }
  }
  RigidFit<kDim> fit;
  ASSERT_TRUE(FitRigidTransform<kDim>(from, to, {}, &fit));
  EXPECT_TRUE(fit.reflection_fixed);
  MatrixD<kDim> expected = MatrixD<kDim>::Identity();
  expected(0, 0) = -1.0;
  expected(kDim - 1, kDim - 1) = -1.0;
  EXPECT_LT((fit.R_to_from - expected).norm(), 1e-12) << fit.R_to_from;
  EXPECT_LT((fit.t_to_from_m - Vector::Constant(1.0)).norm(), 1e-12);
  EXPECT_NEAR(fit.rms_residual_m, std::sqrt(2 * 0.04 / (2 * kDim)), 1e-12);
  EXPECT_NEAR(fit.R_to_from.determinant(), 1.0, 1e-12);
  Vector singular;
  if (kDim == 2) {
    singular.head(2) << 0.08, 0.02;
  } else {
    singular << 0.18, 0.08, 0.02;
  }
  EXPECT_LT((fit.singular_values - singular).norm(), 1e-12) << fit.singular_values.transpose();
  // The points onto themselves: the identity, no reflection.
  ASSERT_TRUE(FitRigidTransform<kDim>(from, from, {}, &fit));
  EXPECT_FALSE(fit.reflection_fixed);
  EXPECT_LT((fit.R_to_from - MatrixD<kDim>::Identity()).norm(), 1e-12);
}

TEST(RigidFitTest, HandChecked2d) {
  // Two points a quarter turn apart: R = [[0, -1], [1, 0]], t = (2, 3).
  RigidFit2d fit;
  ASSERT_TRUE(FitRigidTransform<2>({{0, 0}, {1, 0}}, {{2, 3}, {2, 4}}, {}, &fit));
  EXPECT_LT((fit.R_to_from - (Eigen::Matrix2d() << 0, -1, 1, 0).finished()).norm(), 1e-12);
  EXPECT_LT((fit.t_to_from_m - Eigen::Vector2d(2, 3)).norm(), 1e-12);
  EXPECT_NEAR(fit.rms_residual_m, 0.0, 1e-12);
  EXPECT_NEAR(fit.singular_values(1), 0.0, 1e-12);  // two points: rank 1
  EXPECT_FALSE(fit.reflection_fixed);  // a rank-1 H is never reported as a reflection
  // (-1, 0), (1, 0) onto (-1, -0.1), (1, 0.1): yaw = atan2(0.2, 2) = atan(0.1),
  // t = 0, each point off by sqrt(1.01) - 1 (its distance from the centroid).
  ASSERT_TRUE(FitRigidTransform<2>({{-1, 0}, {1, 0}}, {{-1, -0.1}, {1, 0.1}}, {}, &fit));
  EXPECT_NEAR(std::atan2(fit.R_to_from(1, 0), fit.R_to_from(0, 0)), std::atan(0.1), 1e-12);
  EXPECT_LT(fit.t_to_from_m.norm(), 1e-12);
  EXPECT_NEAR(fit.rms_residual_m, std::sqrt(1.01) - 1.0, 1e-12);
}

TEST(RigidFitTest, HandChecked3d) {
  // The unit axes turned a quarter about z and shifted by (1, 2, 3).
  const std::vector<Eigen::Vector3d> from = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const std::vector<Eigen::Vector3d> to = {{1, 2, 3}, {1, 3, 3}, {0, 2, 3}, {1, 2, 4}};
  RigidFit3d fit;
  ASSERT_TRUE(FitRigidTransform<3>(from, to, {}, &fit));
  const Eigen::Matrix3d expected = (Eigen::Matrix3d() << 0, -1, 0, 1, 0, 0, 0, 0, 1).finished();
  EXPECT_LT((fit.R_to_from - expected).norm(), 1e-12);
  EXPECT_LT((fit.t_to_from_m - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_NEAR(fit.rms_residual_m, 0.0, 1e-12);
  EXPECT_LT((fit.T_to_from().linear() - expected).norm(), 1e-12);
  EXPECT_LT((fit.Apply(from[1]) - to[1]).norm(), 1e-12);
}

TEST(RigidFitTest, PlanarFitIsTheAtan2Solution) {
  // The SVD with the reflection fix equals the classic planar closed form
  // yaw = atan2(sum a x b, sum a . b) over the centred points, with any
  // number of points from 2, with noise and with weights.
  std::mt19937_64 rng(2024);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_real_distribution<double> weight(0.1, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix2d R = RandomRotation<2>(&rng);
    const Eigen::Vector2d t = RandomVector<2>(&rng, 3.0);
    std::vector<Eigen::Vector2d> from, to;
    std::vector<double> weights;
    for (int i = 0; i < 2 + trial % 6; ++i) {
      from.push_back(RandomVector<2>(&rng, 0.3));
      to.push_back(R * from.back() + t + Eigen::Vector2d(noise(rng), noise(rng)));
      weights.push_back(trial % 2 ? weight(rng) : 1.0);
    }
    RigidFit2d fit;
    ASSERT_TRUE(FitRigidTransform<2>(from, to, weights, &fit)) << trial;
    const testing_util::Atan2Fit expected = testing_util::Atan2PlanarFit(from, to, weights);
    const Eigen::Matrix2d R_atan2 = Eigen::Rotation2Dd(expected.yaw_rad).toRotationMatrix();
    EXPECT_LT((fit.R_to_from - R_atan2).norm(), 1e-12) << trial;
    EXPECT_LT((fit.t_to_from_m - expected.t_to_from_m).norm(), 1e-12) << trial;
  }
}

TEST(RigidFitTest, NearCollinearPointsStayProperAndFitTheLine) {
  std::mt19937_64 rng(3);
  const Eigen::Matrix3d R = RandomRotation<3>(&rng);
  const Eigen::Vector3d t = RandomVector<3>(&rng, 2.0);
  // Points along x with a 1 micrometre offset of one of them.
  const std::vector<Eigen::Vector3d> body = {
      {0.0, 0.0, 0.0}, {0.1, 0.0, 0.0}, {0.2, 1e-6, 0.0}, {0.3, 0.0, 0.0}};
  std::vector<Eigen::Vector3d> world;
  for (const auto& b : body) world.push_back(R * b + t);
  RigidFit3d fit;
  ASSERT_TRUE(FitRigidTransform<3>(body, world, {}, &fit));
  EXPECT_NEAR(fit.R_to_from.determinant(), 1.0, 1e-9);
  EXPECT_LT(fit.singular_values(1) / fit.singular_values(0), 1e-4);
  // The line itself (direction and points) is recovered even though the roll
  // about it is poorly determined.
  for (size_t i = 0; i < body.size(); ++i) {
    EXPECT_LT((fit.Apply(body[i]) - world[i]).norm(), 1e-6) << i;
  }
  const Eigen::Vector3d axis_fit = fit.R_to_from * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d axis_truth = R * Eigen::Vector3d::UnitX();
  EXPECT_GT(axis_fit.dot(axis_truth), 1.0 - 1e-9);
}

Eigen::Isometry3d RandomPose(std::mt19937_64* rng) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = RandomRotation<3>(rng);
  pose.translation() = RandomVector<3>(rng, 2.0);
  return pose;
}

TEST(RigidFitTest, MeanLayoutRecoversShapeFromNoisyMovingFrames) {
  std::mt19937_64 rng(11);
  const std::vector<Eigen::Vector3d> shape = {
      {0.0, 0.0, 0.0}, {0.12, 0.0, 0.01}, {0.03, 0.09, 0.0}, {0.05, 0.04, 0.07}};
  Recording body({"b:1", "b:2", "b:3", "b:4"}, 100.0);
  std::normal_distribution<double> noise(0.0, 2e-4);
  for (int f = 0; f < 200; ++f) {
    body.AddFrame(0.01 * f);
    const Eigen::Isometry3d pose = RandomPose(&rng);
    for (int m = 0; m < 4; ++m) {
      body.SetPosition(f, m, pose * shape[m] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
    }
    if (f % 3 == 0) body.SetMissing(f, f % 4);  // partly visible frames are not used
  }
  MeanLayout layout;
  std::string error;
  ASSERT_TRUE(ComputeMeanLayout(body, MeanLayoutOptions(), &layout, &error)) << error;
  EXPECT_EQ(layout.frames_used, 200 - 67);
  ASSERT_EQ(layout.marker_body_m.size(), 4u);
  // Compare inter-marker distances with the true shape (frame-independent).
  for (int i = 0; i < 4; ++i) {
    for (int j = i + 1; j < 4; ++j) {
      EXPECT_NEAR((layout.marker_body_m[i] - layout.marker_body_m[j]).norm(),
                  (shape[i] - shape[j]).norm(), 1e-4) << i << "," << j;
    }
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : layout.marker_body_m) centroid += p;
  EXPECT_LT(centroid.norm(), 1e-12);
  EXPECT_NEAR(layout.rms_residual_m, 2e-4 * std::sqrt(3.0), 1e-4);
  // A frame range restricts the frames averaged.
  MeanLayout single;
  ASSERT_TRUE(ComputeMeanLayout(body, MeanLayoutOptions(), &single, &error, 1, 1)) << error;
  EXPECT_EQ(single.frames_used, 1);
}

TEST(RigidFitTest, MeanLayoutErrors) {
  Recording body({"b:1", "b:2", "b:3"}, 100.0);
  body.AddFrame(0.0);
  body.SetPosition(0, 0, Eigen::Vector3d(0, 0, 0));
  MeanLayout layout;
  std::string error;
  EXPECT_FALSE(ComputeMeanLayout(body, MeanLayoutOptions(), &layout, &error));
  EXPECT_NE(error.find("b:1,b:2,b:3"), std::string::npos) << error;
  Recording two({"a", "b"}, 100.0);
  EXPECT_FALSE(ComputeMeanLayout(two, MeanLayoutOptions(), &layout, &error));
  EXPECT_NE(error.find("at least 3"), std::string::npos) << error;
  // Every marker seen but all in one place: an error, not a crash.
  body.SetPosition(0, 1, Eigen::Vector3d(0, 0, 0));
  body.SetPosition(0, 2, Eigen::Vector3d(0, 0, 0));
  EXPECT_FALSE(ComputeMeanLayout(body, MeanLayoutOptions(), &layout, &error));
  EXPECT_NE(error.find("coincide"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
