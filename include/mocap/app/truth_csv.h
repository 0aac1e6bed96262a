// The simulator's truth as a file (mocap_simulate --truth). Here, not in sim/,
// because the simulator layer writes no files (it may use core/ and model/ only).
#pragma once

#include <string>

#include "mocap/sim/truck_simulator.h"

namespace mocap {

// TRUTH.csv: time_s,x_m,y_m,yaw_rad then <label>_x_m,<label>_y_m per marker, one
// row per frame. x_m, y_m, yaw_rad: the rear axle (TruckSimulation::T_world_body),
// also when the marker centroid is not above it. Written atomically.
bool WriteTruthCsv(const TruckSimulation& simulation, const std::string& path, std::string* error);

}  // namespace mocap
