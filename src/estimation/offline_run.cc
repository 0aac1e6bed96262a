#include "mocap/estimation/offline_run.h"

#include <cmath>

#include <glog/logging.h>

namespace mocap {

std::vector<std::vector<int>> GroupFramesIntoTicks(const Recording& recording, double rate_hz,
                                                   std::vector<double>* tick_time_s) {
  std::vector<std::vector<int>> ticks;
  tick_time_s->clear();
  if (recording.num_frames() == 0) return ticks;
  if (rate_hz <= 0.0) {
    for (int f = 0; f < recording.num_frames(); ++f) {
      ticks.push_back({f});
      tick_time_s->push_back(recording.time_s(f));
    }
    return ticks;
  }
  // Frame times are sums of floats: a frame within kEpsilonTicks of a tick belongs to it.
  constexpr double kEpsilonTicks = 1e-6;
  const double t0 = recording.time_s(0);
  for (int f = 0; f < recording.num_frames(); ++f) {
    const double ticks_since = (recording.time_s(f) - t0) * rate_hz;
    const long k = std::max(0L, static_cast<long>(std::ceil(ticks_since - kEpsilonTicks)));
    while (static_cast<long>(ticks.size()) <= k) {
      tick_time_s->push_back(t0 + static_cast<double>(ticks.size()) / rate_hz);
      ticks.emplace_back();
    }
    ticks[k].push_back(f);
  }
  return ticks;
}

bool RunOffline(const Recording& recording, const OfflineRunOptions& options, Estimator* estimator,
                std::vector<Estimate>* estimates, std::string* error) {
  CHECK(estimator != nullptr && estimates != nullptr && error != nullptr);
  estimates->clear();
  if (!std::isfinite(options.rate_hz) || options.rate_hz < 0.0) {
    *error = "offline run: rate_hz must be >= 0 (0 = every frame), got " + std::to_string(options.rate_hz);
    return false;
  }
  if (recording.num_frames() == 0) {
    *error = "offline run: the recording has no frames";
    return false;
  }
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(recording, options.rate_hz, &tick_time_s);
  estimates->reserve(ticks.size());
  std::vector<Frame> frames;
  // With a lag, the first ticks' estimates are pending and the last ones come
  // from Flush: one estimate per tick either way.
  for (size_t k = 0; k < ticks.size(); ++k) {
    Estimate e = UpdateOnTick(recording, ticks[k], tick_time_s[k], estimator, &frames);
    if (!e.pending) estimates->push_back(std::move(e));
  }
  for (Estimate& e : estimator->Flush()) estimates->push_back(std::move(e));
  return true;
}

Estimate UpdateOnTick(const Recording& recording, const std::vector<int>& tick, double tick_time_s,
                      Estimator* estimator, std::vector<Frame>* frames) {
  frames->clear();
  for (int f : tick) frames->push_back(recording.FrameAt(f));
  return estimator->Update(*frames, tick_time_s);
}

}  // namespace mocap
