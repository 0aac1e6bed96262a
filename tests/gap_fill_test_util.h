// Shared by the tests of the offline fills (two-filter smoother, batch): the
// hidden-marker RMSE of a fill against the true markers.
#pragma once

#include <cmath>
#include <cstdint>
#include <utility>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace testing_util {

// RMSE over the hidden samples of the first `dims` coordinates (2 planar, 3
// spatial), m; every hidden sample must be filled.
inline double HiddenRmseM(const Recording& filled, const HiddenMask& hidden,
                          const std::vector<std::vector<Eigen::Vector3d>>& truth_m, int dims = 3) {
  double sum = 0.0;
  int n = 0;
  for (int f = 0; f < filled.num_frames(); ++f) {
    for (int m = 0; m < filled.num_markers(); ++m) {
      if (!hidden.IsHidden(f, m)) continue;
      EXPECT_TRUE(filled.IsSeen(f, m)) << "frame " << f << " marker " << m << " not filled";
      if (!filled.IsSeen(f, m)) continue;
      sum += (filled.Position(f, m) - truth_m[f][m]).head(dims).squaredNorm();
      ++n;
    }
  }
  return n > 0 ? std::sqrt(sum / n) : NAN;
}

// The true markers of every frame of a simulated body.
inline std::vector<std::vector<Eigen::Vector3d>> TruthMarkers(const SimulatedBody3d& sim) {
  std::vector<std::vector<Eigen::Vector3d>> truth;
  for (const SpatialTruthFrame& frame : sim.truth) truth.push_back(frame.marker_world_m);
  return truth;
}

// A simulated 4-marker spatial body (rigid_body_simulator_3d.h defaults otherwise).
inline SimulatedBody3d SeededBody3d(uint64_t seed, double duration_s, std::vector<Occlusion3d> occlusions = {}) {
  RigidBodySimulator3dOptions options;
  options.seed = seed;
  options.num_markers = 4;
  options.duration_s = duration_s;
  options.occlusions = std::move(occlusions);
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

// The planar gap tests' drive: the simulated truck, seed 3, 12 s (circle).
inline TruckSimulation SeededTruckDrive() {
  TruckSimulatorOptions options;
  options.seed = 3;
  options.duration_s = 12.0;
  TruckSimulation truck;
  std::string error;
  EXPECT_TRUE(SimulateTruck(options, &truck, &error)) << error;
  return truck;
}

// The offline planar configuration of those tests: the unicycle model, every
// frame a tick, a window of 20 ticks bounded by iterations (not the load).
inline EstimatorConfig OfflineUnicycleConfig(const std::string& mode) {
  EstimatorConfig config;
  config.mode = mode;
  config.model.kind = ProcessModelKind::kUnicycle;
  config.rate_hz = 0.0;
  config.window.max_solve_ms = 1000.0;
  config.window.window_ticks = 20;
  return config;
}

}  // namespace testing_util
}  // namespace mocap
