// Runs an estimator over a recording offline: ticks at rate_hz from the first
// frame's time (tick k at t0 + k / rate_hz); the frames with capture time in
// (previous tick, tick] go to Update. rate_hz = 0: one tick per frame.
#pragma once

#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator.h"

namespace mocap {

struct OfflineRunOptions {
  double rate_hz = 10.0;
};

// body_recording holds only the body's markers, in the estimator's body label
// order. False with *error when the rate is negative or the recording empty.
bool RunOffline(const Recording& body_recording, const OfflineRunOptions& options,
                Estimator* estimator, std::vector<Estimate>* estimates, std::string* error);

// One tick of RunOffline: the frames `tick` (indices into the recording) to
// Update at tick_time_s. *frames is scratch space, reused between calls.
Estimate UpdateOnTick(const Recording& body_recording, const std::vector<int>& tick, double tick_time_s,
                      Estimator* estimator, std::vector<Frame>* frames);

// The frames (indices into the recording) of each tick, as RunOffline groups them.
std::vector<std::vector<int>> GroupFramesIntoTicks(const Recording& recording, double rate_hz,
                                                   std::vector<double>* tick_time_s);

}  // namespace mocap
