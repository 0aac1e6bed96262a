#include "mocap/core/estimate.h"

#include <limits>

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
    case EstimateStatus::kCalibrating: return "calibrating";
  }
  return "unknown";
}

EstimateStatus InitializedStatus(bool any_marker_used, double time_since_last_used_s,
                                 double lost_timeout_s) {
  if (any_marker_used) return EstimateStatus::kTracking;
  return time_since_last_used_s > lost_timeout_s ? EstimateStatus::kLost : EstimateStatus::kPredicted;
}

void SetMarkersSeenOnly(const Frame* frame, int num_markers, Estimate* estimate) {
  estimate->marker_world_m.assign(num_markers,
                                  Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  estimate->marker_source.assign(num_markers, MarkerSource::kPredicted);
  for (int i = 0; frame != nullptr && i < num_markers; ++i) {
    if (frame->marker_world_m[i]) {
      estimate->marker_world_m[i] = *frame->marker_world_m[i];
      estimate->marker_source[i] = MarkerSource::kMeasured;
    }
  }
}

}  // namespace mocap
