// Helpers shared by the layout tests (rigid_body, window_smoother_3d,
// layout_bootstrap): errors of a layout's inter-marker distances against the
// true layout (same marker order).
#pragma once

#include <algorithm>
#include <cmath>

#include "mocap/model/rigid_body.h"

namespace mocap {
namespace testing_util {

// RMS over the pairs of the distance errors, m.
inline double DistanceRmsErrorM(const RigidBody& layout, const RigidBody& truth) {
  double sq = 0.0;
  int pairs = 0;
  for (int i = 0; i < truth.num_markers(); ++i) {
    for (int j = 0; j < i; ++j) {
      const double e = layout.distance_m(i, j) - truth.distance_m(i, j);
      sq += e * e;
      ++pairs;
    }
  }
  return pairs > 0 ? std::sqrt(sq / pairs) : 0.0;
}

// Largest distance error over the pairs, m.
inline double MaxDistanceErrorM(const RigidBody& layout, const RigidBody& truth) {
  double worst = 0.0;
  for (int i = 0; i < truth.num_markers(); ++i) {
    for (int j = 0; j < i; ++j) {
      worst = std::max(worst, std::abs(layout.distance_m(i, j) - truth.distance_m(i, j)));
    }
  }
  return worst;
}

}  // namespace testing_util
}  // namespace mocap
