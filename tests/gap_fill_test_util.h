// Shared by the tests of the offline fills (two-filter smoother, batch): the
// hidden-marker RMSE of a fill against the true markers.
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "mocap/core/recording.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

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

}  // namespace testing_util
}  // namespace mocap
