#include "mocap/model/control_history.h"

#include <cmath>

namespace mocap {

bool ControlHistory::Add(double time_s, const Controls& controls) {
  if (!std::isfinite(time_s) || !std::isfinite(controls.u_throttle) ||
      !std::isfinite(controls.u_steering)) {
    return false;
  }
  if (!samples_.empty()) {
    const double newest = samples_.back().time_s;
    if (time_s < newest - kTimeToleranceS) return false;
    if (time_s <= newest + kTimeToleranceS) {
      samples_.back().controls = controls;
      return true;
    }
  }
  samples_.push_back(Sample{time_s, controls});
  return true;
}

int ControlHistory::IndexAt(double time_s) const {
  // Binary search for the last sample with time <= time_s (+ tolerance).
  int lo = 0, hi = static_cast<int>(samples_.size()) - 1, found = -1;
  while (lo <= hi) {
    const int mid = (lo + hi) / 2;
    if (samples_[mid].time_s <= time_s + kTimeToleranceS) {
      found = mid;
      lo = mid + 1;
    } else {
      hi = mid - 1;
    }
  }
  return found;
}

std::optional<Controls> ControlHistory::At(double time_s) const {
  if (samples_.empty()) return std::nullopt;
  const int index = IndexAt(time_s);
  return samples_[index < 0 ? 0 : index].controls;
}

std::optional<Controls> ControlHistory::Delayed(double time_s, double throttle_delay_s,
                                                double steering_delay_s) const {
  if (samples_.empty()) return std::nullopt;
  Controls out;
  out.u_throttle = At(time_s - throttle_delay_s)->u_throttle;
  out.u_steering = At(time_s - steering_delay_s)->u_steering;
  return out;
}

void ControlHistory::DropBefore(double time_s) {
  const int index = IndexAt(time_s);
  for (int i = 0; i < index; ++i) samples_.pop_front();
}

}  // namespace mocap
