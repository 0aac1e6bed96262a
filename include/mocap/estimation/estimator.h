// The one interface of both estimation modes (--mode=ekf and --mode=window).
// Estimators know nothing of files or sockets: each tick they take the frames
// received since the last tick and return an Estimate.
#pragma once

#include <string>
#include <vector>

#include "mocap/core/estimate.h"
#include "mocap/core/recording.h"

namespace mocap {

class Estimator {
 public:
  virtual ~Estimator() = default;
  // Consumes the frames captured since the last tick (possibly none, in capture
  // order) and returns the estimate at the newest capture time (or tick_time_s
  // when no frame arrived). With a lag of L ticks (--lag_ticks), the estimate
  // of the tick L ticks back instead, smoothed with the L newer ticks (its
  // time_s that tick's; lag_ticks = L); the first L ticks of a run owe no
  // estimate yet and return one marked pending (lagged_ticks.h).
  virtual Estimate Update(const std::vector<Frame>& frames, double tick_time_s) = 0;
  // At the end of the input: the estimates still owed at the lag (of the last
  // L ticks, oldest first, each smoothed with the ticks there are after it).
  // Empty without a lag. Update's estimates followed by Flush's, without the
  // pending ones, are one estimate per tick.
  virtual std::vector<Estimate> Flush() { return {}; }
  virtual std::string name() const = 0;
  // How a tick is solved, for a run's summary beside name() (the window:
  // "incremental solve: 10 active of 20 ticks" or "full solve of 20 ticks");
  // empty where there is nothing to say (the filter).
  virtual std::string SolveDescription() const { return {}; }
};

}  // namespace mocap
