// The seeded simulated paper cases for the estimator tests: case 1..7 of the
// paper's Table IV on the simulated truck, at least 30 s long, an offline run
// over one, and its errors against the simulator's truth.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <glog/logging.h>

#include "mocap/core/estimate.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/sim/truck_simulator.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace testing_util {

inline TruckSimulation SimulatePaperCase(int case_number, uint64_t seed) {
  TruckSimulatorOptions options;
  options.seed = seed;
  std::string error;
  CHECK(OcclusionCase(case_number, &options.occlusions, &error)) << error;
  options.duration_s = std::max(30.0, MinimumDurationS(options.occlusions, options.tick_rate_hz));
  TruckSimulation sim;
  CHECK(SimulateTruck(options, &sim, &error)) << error;
  return sim;
}

// The estimates of an offline run at 10 Hz ticks over the simulation.
inline std::vector<Estimate> RunOfflineOrDie(const TruckSimulation& sim, Estimator* estimator) {
  std::vector<Estimate> estimates;
  std::string error;
  CHECK(RunOffline(sim.markers, OfflineRunOptions(), estimator, &estimates, &error)) << error;
  return estimates;
}

// Calls visit(estimate, f) for every initialised estimate at a truth frame f.
template <class Visit>
void ForEachScoredEstimate(const TruckSimulation& sim, const std::vector<Estimate>& estimates,
                           Visit visit) {
  for (const Estimate& e : estimates) {
    if (e.status == EstimateStatus::kUninitialized) continue;
    const int f = TruthFrameAt(sim, e.time_s);
    if (f >= 0) visit(e, f);
  }
}

// Position error of P over the ticks where every marker is hidden (hidden)
// or every marker is seen (!hidden), RMS, m; *count the ticks.
inline double PositionRmseM(const TruckSimulation& sim, const std::vector<Estimate>& estimates,
                            bool hidden, int* count) {
  double sq = 0.0;
  *count = 0;
  ForEachScoredEstimate(sim, estimates, [&](const Estimate& e, int f) {
    int seen = 0;
    for (int i = 0; i < sim.markers.num_markers(); ++i) seen += sim.markers.IsSeen(f, i) ? 1 : 0;
    if (hidden ? seen != 0 : seen != sim.markers.num_markers()) return;
    const PlanarPose& truth = sim.T_world_body[f];
    sq += std::pow(e.position_world_m.x() - truth.x_m, 2) +
          std::pow(e.position_world_m.y() - truth.y_m, 2);
    ++*count;
  });
  return *count > 0 ? std::sqrt(sq / *count) : 0.0;
}

// Error of the hidden markers' output positions, RMS over every hidden
// sample of the estimated ticks, m; *count the samples.
inline double HiddenMarkerRmseM(const TruckSimulation& sim, const std::vector<Estimate>& estimates,
                                int* count) {
  double sq = 0.0;
  *count = 0;
  ForEachScoredEstimate(sim, estimates, [&](const Estimate& e, int f) {
    for (int i = 0; i < sim.markers.num_markers(); ++i) {
      if (sim.markers.IsSeen(f, i)) continue;
      sq += (e.marker_world_m[i].head<2>() - sim.marker_world_true_m[f][i].head<2>()).squaredNorm();
      ++*count;
    }
  });
  return *count > 0 ? std::sqrt(sq / *count) : 0.0;
}

}  // namespace testing_util
}  // namespace mocap
