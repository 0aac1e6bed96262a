// The commands sent to the truck, by capture time, answering "which command was
// in effect at time t - delay" (zero-order hold: the newest sample at or before
// that time). The paper's transport delays are 4 ticks on the throttle and 2 on
// the steering at 10 Hz, i.e. 0.4 s and 0.2 s. Shared by the EKF and the window.
#pragma once

#include <deque>
#include <optional>

#include "mocap/core/recording.h"

namespace mocap {

class ControlHistory {
 public:
  // Times within this tolerance count as equal (frame times are sums of floats).
  static constexpr double kTimeToleranceS = 1e-6;

  // Adds the command captured at time_s. Times must not decrease; a sample at the
  // same time as the newest one replaces it. Returns false (ignored) when time_s
  // is older than the newest sample or not finite.
  bool Add(double time_s, const Controls& controls);

  // The command in effect at time_s: the newest sample at or before it. Before the
  // first sample, the first sample (the truck is assumed to have been driven by its
  // first command before the capture started). nullopt only when empty.
  std::optional<Controls> At(double time_s) const;
  // Throttle from time_s - throttle_delay_s and steering from time_s - steering_delay_s.
  std::optional<Controls> Delayed(double time_s, double throttle_delay_s,
                                  double steering_delay_s) const;

  // Forgets samples that can no longer be in effect at or after time_s (keeps the
  // one in effect at time_s).
  void DropBefore(double time_s);

  bool empty() const { return samples_.empty(); }
  int size() const { return static_cast<int>(samples_.size()); }
  double oldest_time_s() const { return samples_.front().time_s; }
  double newest_time_s() const { return samples_.back().time_s; }

 private:
  struct Sample {
    double time_s;
    Controls controls;
  };
  // Index of the newest sample at or before time_s, or -1.
  int IndexAt(double time_s) const;

  std::deque<Sample> samples_;
};

}  // namespace mocap
