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

}  // namespace mocap
