#include "mocap/estimation/estimator.h"

namespace mocap {

const char* ToString(MarkerSource source) {
  switch (source) {
    case MarkerSource::kMeasured: return "measured";
    case MarkerSource::kPredicted: return "predicted";
  }
  return "unknown";
}

const char* ToString(EstimateStatus status) {
  switch (status) {
    case EstimateStatus::kUninitialized: return "uninitialized";
    case EstimateStatus::kTracking: return "tracking";
    case EstimateStatus::kPredicted: return "predicted";
    case EstimateStatus::kLost: return "lost";
    case EstimateStatus::kOverrun: return "overrun";
  }
  return "unknown";
}

EstimateStatus InitializedStatus(bool any_marker_used, double time_since_last_used_s,
                                 double lost_timeout_s) {
  if (any_marker_used) return EstimateStatus::kTracking;
  return time_since_last_used_s > lost_timeout_s ? EstimateStatus::kLost : EstimateStatus::kPredicted;
}

}  // namespace mocap
