// The queue of a fixed-lag estimator's output (--lag_ticks = L): each tick
// returns the estimate of the tick L ticks back, smoothed with the L newer
// ones. The queue holds the ticks whose estimates are still owed, oldest
// first; the estimator says what a queued tick is (Tick) and how its estimate
// is made now (make(tick, newer_ticks)). Both estimation modes use it
// (window_smoother.h, ekf.h), so they follow one output rule (estimator.h):
// the first L ticks return pending estimates, Flush returns the last L.
#pragma once

#include <deque>
#include <utility>
#include <vector>

#include "mocap/core/estimate.h"

namespace mocap {

template <class Tick>
class LaggedTicks {
 public:
  explicit LaggedTicks(int lag_ticks) : lag_ticks_(lag_ticks) {}

  int lag_ticks() const { return lag_ticks_; }
  const std::deque<Tick>& ticks() const { return ticks_; }

  // Queues this tick's record; then the oldest is due when more than
  // lag_ticks are queued: its estimate (made with lag_ticks newer ticks) is
  // returned and it leaves the queue. Else a pending estimate at `newest`'s
  // time (the output owes nothing yet).
  template <class Make>
  Estimate PushAndTakeDue(Tick tick, const Estimate& newest, Make make) {
    ticks_.push_back(std::move(tick));
    if (static_cast<int>(ticks_.size()) <= lag_ticks_) return PendingEstimate(newest);
    Estimate e = make(ticks_.front(), lag_ticks_);
    e.lag_ticks = lag_ticks_;
    ticks_.pop_front();
    return e;
  }

  // Every queued tick's estimate, oldest first, each made with the ticks
  // newer than it (fewer than lag_ticks): the end of an offline input.
  template <class Make>
  std::vector<Estimate> Flush(Make make) {
    std::vector<Estimate> estimates;
    while (!ticks_.empty()) {
      const int newer = static_cast<int>(ticks_.size()) - 1;
      estimates.push_back(make(ticks_.front(), newer));
      estimates.back().lag_ticks = newer;
      ticks_.pop_front();
    }
    return estimates;
  }

  static Estimate PendingEstimate(const Estimate& newest) {
    Estimate e;
    e.pending = true;
    e.time_s = newest.time_s;
    e.status = EstimateStatus::kUninitialized;
    e.marker_world_m = newest.marker_world_m;
    e.marker_source = newest.marker_source;
    return e;
  }

 private:
  int lag_ticks_ = 0;
  std::deque<Tick> ticks_;
};

}  // namespace mocap
