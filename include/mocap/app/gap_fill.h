// The gap-fill pipeline of mocap_estimator --output=FILE.c3d: every selected
// body's estimates turned into sample fills of a copy of the input C3D.
#pragma once

#include <string>
#include <vector>

#include "mocap/app/body_selection.h"
#include "mocap/core/estimate.h"
#include "mocap/core/recording.h"
#include "mocap/io/c3d_gap_fill.h"

namespace mocap {

struct GapFillSummary {
  C3dGapFillResult file;
  std::vector<int> filled_per_body;   // samples filled, per body
  std::vector<int> missing_per_body;  // samples not seen in the input, per body
};

// recording: the input C3D as read (every point); ticks: the frames of each
// tick (as GroupFramesIntoTicks gives them); estimates[b][k]: body b's estimate
// of tick k, which describes the newest frame of the tick. Writes output_path
// atomically; false with *error when the input cannot be read or the output
// written.
bool WriteGapFilledCapture(const std::string& input_path, const Recording& recording,
                           const std::vector<std::vector<int>>& ticks,
                           const std::vector<BodySelection>& bodies,
                           const std::vector<const std::vector<Estimate>*>& estimates,
                           const std::string& output_path, GapFillSummary* summary,
                           std::string* error);

}  // namespace mocap
