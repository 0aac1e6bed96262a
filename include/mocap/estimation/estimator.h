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
  // when no frame arrived).
  virtual Estimate Update(const std::vector<Frame>& frames, double tick_time_s) = 0;
  virtual std::string name() const = 0;
};

}  // namespace mocap
