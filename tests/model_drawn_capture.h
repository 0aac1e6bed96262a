// Captures drawn from constant_velocity_3d itself (truth exactly the model the
// estimators assume, at a chosen intensity), for tests of consistency and of
// fitted noise levels: batch_smoother_test.cc, dead_reckoning_level_test.cc.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <glog/logging.h>

#include "mocap/estimation/estimator.h"
#include "mocap/core/recording.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {
namespace testing_util {

// A body of four markers, for the captures drawn from the model below.
inline RigidBody FourMarkerBody(std::vector<Eigen::Vector3d>* layout_m) {
  *layout_m = {{0.08, 0.0, 0.0}, {-0.05, 0.07, 0.0}, {-0.03, -0.06, 0.02}, {0.0, 0.01, 0.09}};
  RigidBody body;
  std::string error;
  CHECK(RigidBody::FromLayout({"a", "b", "c", "d"}, *layout_m, &body, &error)) << error;
  return body;
}

// A capture drawn from constant_velocity_3d itself at 100 Hz: each step
// Step(x) [+] sqrt(intensity(f)) w with w ~ N(0, Q) (Q the model's at
// `model`), each marker not hidden[f][i] seen with noise_m per axis; truth
// per frame (state and markers).
struct ModelDrawnCapture {
  std::vector<Eigen::Matrix<double, ConstantVelocity3dModel::kStateSize, 1>> truth;
  std::vector<std::vector<Eigen::Vector3d>> truth_m;
  Recording recording;
};
inline constexpr double kModelDrawnDtS = 0.01;
inline ModelDrawnCapture DrawFromTheModel(const RigidBody& body, const std::vector<Eigen::Vector3d>& layout_m,
                                   const ConstantVelocity3dModel::Options& model, int frames, double noise_m,
                                   uint64_t seed, const std::function<double(int)>& intensity,
                                   const std::function<bool(int, int)>& hidden) {
  using Model = ConstantVelocity3dModel;
  const Eigen::Matrix<double, Model::kTangentSize, Model::kTangentSize> L =
      Model::ProcessCovariance(model, kModelDrawnDtS).llt().matrixL();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  ModelDrawnCapture capture{{}, {}, Recording(body.labels(), 1.0 / kModelDrawnDtS)};
  capture.truth.resize(frames);
  capture.truth_m.resize(frames);
  capture.truth[0] << 0.1, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 0.3, -0.1, 0.05, 0.5, -0.3, 1.0;
  for (int f = 0; f < frames; ++f) {
    if (f > 0) {
      double mean[Model::kStateSize];
      Model::Step(capture.truth[f - 1].data(), kModelDrawnDtS, mean);
      Eigen::Matrix<double, Model::kTangentSize, 1> w;
      for (int j = 0; j < Model::kTangentSize; ++j) w[j] = normal(rng);
      const Eigen::Matrix<double, Model::kTangentSize, 1> step = std::sqrt(intensity(f)) * (L * w);
      Model::Plus(mean, step.data(), capture.truth[f].data());
    }
    capture.recording.AddFrame(f * kModelDrawnDtS);
    for (int i = 0; i < body.num_markers(); ++i) {
      Eigen::Vector3d world;
      Model::MarkerWorld(capture.truth[f].data(), layout_m[i].data(), world.data());
      capture.truth_m[f].push_back(world);
      if (hidden(f, i)) {
        capture.recording.SetMissing(f, i);
        continue;
      }
      capture.recording.SetPosition(f, i,
                                    world + noise_m * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    }
  }
  return capture;
}

// The pose NEES (6 dof) of estimate e against the true state.
inline double PoseNees(const Estimate& e, const Eigen::Matrix<double, ConstantVelocity3dModel::kStateSize, 1>& truth) {
  using Model = ConstantVelocity3dModel;
  Eigen::Matrix<double, Model::kStateSize, 1> x = Eigen::Matrix<double, Model::kStateSize, 1>::Zero();
  x.head<3>() = e.position_world_m;
  x.segment<4>(Model::kQ) = e.q_world_body.coeffs();
  Eigen::Matrix<double, Model::kTangentSize, 1> d;
  Model::Minus(truth.data(), x.data(), d.data());
  const Eigen::Matrix<double, 6, 1> pose_error = d.head<6>();
  const Eigen::Matrix<double, 6, 6> P = e.pose_covariance;
  return pose_error.dot(P.ldlt().solve(pose_error));
}

}  // namespace testing_util
}  // namespace mocap
