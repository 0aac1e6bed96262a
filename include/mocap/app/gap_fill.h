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

// One body of the gap fill: its points in the file and its markers as read
// (Recording::SelectMarkers of those points).
struct GapFillBody {
  const BodySelection* selection = nullptr;
  const Recording* recording = nullptr;
};

// ticks: the frames of each tick (as GroupFramesIntoTicks gives them);
// estimates[b][k]: body b's estimate of tick k, which describes the newest
// frame of the tick. Writes output_path atomically (a copy of input_path with
// the fills); false with *error when the input cannot be read or the output
// written.
bool WriteGapFilledCapture(const std::string& input_path, const std::vector<std::vector<int>>& ticks,
                           const std::vector<GapFillBody>& bodies,
                           const std::vector<const std::vector<Estimate>*>& estimates,
                           const std::string& output_path, GapFillSummary* summary, std::string* error);

// The frame that each tick's estimate describes: the newest frame of the tick
// (-1 for a tick without frames).
std::vector<int> EstimateFrames(const std::vector<std::vector<int>>& ticks);

// The same from fills already collected: fills[b] those of body b
// (CollectGapFills).
bool WriteGapFilledCapture(const std::string& input_path, const std::vector<GapFillBody>& bodies,
                           const std::vector<std::vector<C3dSampleFill>>& fills,
                           const std::string& output_path, GapFillSummary* summary, std::string* error);

}  // namespace mocap
