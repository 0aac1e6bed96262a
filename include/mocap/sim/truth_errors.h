// Errors of estimates against the simulator's truth, as the paper's Table IV
// reports them: mean error and mean absolute error of x, y and yaw.
#pragma once

#include <vector>

#include "mocap/core/estimate.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {

struct PoseErrorStats {
  int ticks = 0;
  double mean_error_x_m = 0.0, mean_error_y_m = 0.0, mean_error_yaw_rad = 0.0;
  double mean_abs_error_x_m = 0.0, mean_abs_error_y_m = 0.0, mean_abs_error_yaw_rad = 0.0;
  double max_position_error_m = 0.0;
  // Predicted (not measured) markers against their true positions.
  int predicted_markers = 0;
  double mean_predicted_marker_error_m = 0.0;
  double max_predicted_marker_error_m = 0.0;
  // Mean NEES of the pose (x, y, yaw) over the ticks with a valid covariance.
  double mean_nees = 0.0;
};

// Index of the simulation frame captured at time_s (nearest), or -1.
int TruthFrameAt(const TruckSimulation& simulation, double time_s);

// Compares the initialised estimates (error = estimate - truth, yaw wrapped) with
// the truth at their capture time. only_predicted_ticks: only the ticks where at
// least one marker was predicted (the occluded ones).
PoseErrorStats ComputePoseErrors(const TruckSimulation& simulation, const std::vector<Estimate>& estimates,
                                 bool only_predicted_ticks = false);

}  // namespace mocap
