// The seeded simulated paper cases for the estimator tests: case 1..7 of the
// paper's Table IV on the simulated truck, at least 30 s long.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>

#include <glog/logging.h>

#include "mocap/sim/truck_simulator.h"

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

}  // namespace testing_util
}  // namespace mocap
