#include "mocap/model/rigid_fit.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace mocap {
namespace {

Eigen::Vector3d RandomVector(std::mt19937_64* rng, double scale) {
  std::uniform_real_distribution<double> uniform(-scale, scale);
  return Eigen::Vector3d(uniform(*rng), uniform(*rng), uniform(*rng));
}

Eigen::Isometry3d RandomPose(std::mt19937_64* rng) {
  Eigen::Vector4d q(RandomVector(rng, 1.0).x(), RandomVector(rng, 1.0).y(),
                    RandomVector(rng, 1.0).z(), 0.7);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::Quaterniond(q(3), q(0), q(1), q(2)).normalized().toRotationMatrix();
  pose.translation() = RandomVector(rng, 2.0);
  return pose;
}

double RotationAngleRad(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

TEST(RigidFitTest, RecoversKnownPoseExactly) {
  std::mt19937_64 rng(42);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d truth = RandomPose(&rng);
    std::vector<Eigen::Vector3d> body, world;
    for (int i = 0; i < 3 + trial % 5; ++i) {
      body.push_back(RandomVector(&rng, 0.3));
      world.push_back(truth * body.back());
    }
    RigidFitResult fit;
    ASSERT_TRUE(FitRigidTransform(body, world, {}, &fit));
    EXPECT_LT(RotationAngleRad(fit.T_world_body.linear(), truth.linear()), 1e-9) << trial;
    EXPECT_LT((fit.T_world_body.translation() - truth.translation()).norm(), 1e-9) << trial;
    EXPECT_LT(fit.rms_residual_m, 1e-9);
    EXPECT_NEAR(fit.T_world_body.linear().determinant(), 1.0, 1e-12);
  }
}

TEST(RigidFitTest, NoisyFitIsLeastSquaresAndWeightsMatter) {
  std::mt19937_64 rng(7);
  const Eigen::Isometry3d truth = RandomPose(&rng);
  std::vector<Eigen::Vector3d> body, world;
  std::normal_distribution<double> noise(0.0, 1e-3);
  for (int i = 0; i < 8; ++i) {
    body.push_back(RandomVector(&rng, 0.2));
    world.push_back(truth * body.back() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  RigidFitResult fit;
  ASSERT_TRUE(FitRigidTransform(body, world, {}, &fit));
  EXPECT_LT((fit.T_world_body.translation() - truth.translation()).norm(), 2e-3);
  EXPECT_GT(fit.rms_residual_m, 1e-4);
  EXPECT_LT(fit.rms_residual_m, 3e-3);
  // The residual is minimal: the true pose cannot do better than the fit.
  double truth_sq = 0.0;
  for (size_t i = 0; i < body.size(); ++i) truth_sq += (truth * body[i] - world[i]).squaredNorm();
  EXPECT_LE(fit.rms_residual_m, std::sqrt(truth_sq / body.size()) + 1e-15);

  // A gross outlier with zero weight is ignored entirely.
  world[0] += Eigen::Vector3d(0.5, -0.3, 0.2);
  std::vector<double> weights(body.size(), 1.0);
  weights[0] = 0.0;
  RigidFitResult weighted;
  ASSERT_TRUE(FitRigidTransform(body, world, weights, &weighted));
  EXPECT_LT((weighted.T_world_body.translation() - truth.translation()).norm(), 2e-3);
  RigidFitResult unweighted;
  ASSERT_TRUE(FitRigidTransform(body, world, {}, &unweighted));
  EXPECT_GT((unweighted.T_world_body.translation() - truth.translation()).norm(), 0.02);
}

TEST(RigidFitTest, ReflectionIsFixedToProperRotation) {
  // The world points are a mirror image of the body points (z flipped): the
  // best orthogonal matrix is a reflection; the fit must return a rotation.
  const std::vector<Eigen::Vector3d> body = {
      {0.0, 0.0, 0.0}, {0.1, 0.0, 0.0}, {0.0, 0.2, 0.0}, {0.0, 0.0, 0.3}};
  std::vector<Eigen::Vector3d> world;
  for (const auto& b : body) world.push_back(Eigen::Vector3d(b.x(), b.y(), -b.z()) + Eigen::Vector3d(1, 2, 3));
  RigidFitResult fit;
  ASSERT_TRUE(FitRigidTransform(body, world, {}, &fit));
  EXPECT_TRUE(fit.reflection_fixed);
  EXPECT_NEAR(fit.T_world_body.linear().determinant(), 1.0, 1e-12);
  EXPECT_NEAR((fit.T_world_body.linear() * fit.T_world_body.linear().transpose() -
               Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-12);
  EXPECT_GT(fit.rms_residual_m, 0.01);

  // A planar point set (3 points) is never reported as a reflection.
  const std::vector<Eigen::Vector3d> tri = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.05, 0}};
  std::vector<Eigen::Vector3d> tri_world;
  for (const auto& b : tri) tri_world.push_back(Eigen::Vector3d(b.x(), b.y(), 0.0));
  ASSERT_TRUE(FitRigidTransform(tri, tri_world, {}, &fit));
  EXPECT_FALSE(fit.reflection_fixed);
  EXPECT_LT(RotationAngleRad(fit.T_world_body.linear(), Eigen::Matrix3d::Identity()), 1e-9);
}

TEST(RigidFitTest, NearCollinearPointsStayProperAndFitTheLine) {
  std::mt19937_64 rng(3);
  const Eigen::Isometry3d truth = RandomPose(&rng);
  // Points along x with a 1 micrometre offset of one of them.
  const std::vector<Eigen::Vector3d> body = {
      {0.0, 0.0, 0.0}, {0.1, 0.0, 0.0}, {0.2, 1e-6, 0.0}, {0.3, 0.0, 0.0}};
  std::vector<Eigen::Vector3d> world;
  for (const auto& b : body) world.push_back(truth * b);
  RigidFitResult fit;
  ASSERT_TRUE(FitRigidTransform(body, world, {}, &fit));
  EXPECT_NEAR(fit.T_world_body.linear().determinant(), 1.0, 1e-9);
  EXPECT_LT(fit.singular_values(1) / fit.singular_values(0), 1e-4);
  // The line itself (direction and points) is recovered even though the roll
  // about it is poorly determined.
  for (size_t i = 0; i < body.size(); ++i) {
    EXPECT_LT((fit.T_world_body * body[i] - world[i]).norm(), 1e-6) << i;
  }
  const Eigen::Vector3d axis_fit = fit.T_world_body.linear() * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d axis_truth = truth.linear() * Eigen::Vector3d::UnitX();
  EXPECT_GT(axis_fit.dot(axis_truth), 1.0 - 1e-9);
}

TEST(RigidFitTest, RejectsTooFewOrDegeneratePoints) {
  RigidFitResult fit;
  const std::vector<Eigen::Vector3d> two = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_FALSE(FitRigidTransform(two, two, {}, &fit));
  const std::vector<Eigen::Vector3d> same = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};
  EXPECT_FALSE(FitRigidTransform(same, same, {}, &fit));
  const std::vector<Eigen::Vector3d> three = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_FALSE(FitRigidTransform(three, two, {}, &fit));          // sizes differ
  EXPECT_FALSE(FitRigidTransform(three, three, {1.0, 0.0, 1.0}, &fit));  // 2 weighted
  EXPECT_TRUE(FitRigidTransform(three, three, {1.0, 2.0, 1.0}, &fit));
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
}

}  // namespace
}  // namespace mocap
