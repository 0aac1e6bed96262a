#include "mocap/app/run_summary.h"

#include <algorithm>

namespace mocap {

nlohmann::json BodyRunSummary::ToJson() const {
  return {{"ticks", ticks},
          {"uninitialized", uninitialized},
          {"lost", lost},
          {"overruns", overruns},
          {"ticks_by_predicted", ticks_by_predicted},
          {"markers_rejected", markers_rejected},
          {"solve_us", {{"mean", solve_us_mean}, {"p99", solve_us_p99}}}};
}

BodyRunSummarizer::BodyRunSummarizer(int num_markers) {
  counts_.ticks_by_predicted.assign(static_cast<size_t>(num_markers) + 1, 0);
}

void BodyRunSummarizer::Add(const Estimate& e) {
  if (!HasPose(e.status)) {
    ++counts_.uninitialized;
  } else {
    ++counts_.ticks_by_predicted[std::count(e.marker_source.begin(), e.marker_source.end(),
                                            MarkerSource::kPredicted)];
  }
  counts_.lost += e.status == EstimateStatus::kLost ? 1 : 0;
  counts_.overruns += e.status == EstimateStatus::kOverrun ? 1 : 0;
  counts_.markers_rejected += e.markers_rejected;
  solve_us_.push_back(e.solve_us);
}

BodyRunSummary BodyRunSummarizer::Summary() const {
  BodyRunSummary out = counts_;
  out.ticks = ticks();
  if (!solve_us_.empty()) {
    std::vector<double> solve_us = solve_us_;
    std::sort(solve_us.begin(), solve_us.end());
    double sum_us = 0.0;
    for (double us : solve_us) sum_us += us;
    out.solve_us_mean = sum_us / static_cast<double>(solve_us.size());
    out.solve_us_p99 = solve_us[std::min(solve_us.size() - 1, static_cast<size_t>(0.99 * solve_us.size()))];
  }
  return out;
}

BodyRunSummary SummarizeBodyRun(const Estimate* estimates, size_t count, int num_markers) {
  BodyRunSummarizer summarizer(num_markers);
  for (size_t i = 0; i < count; ++i) summarizer.Add(estimates[i]);
  return summarizer.Summary();
}

nlohmann::json LiveStatsToJson(const LiveStats& stats) {
  nlohmann::json by_kind = nlohmann::json::object();
  for (int k = 0; k < kNumWireErrorKinds; ++k) {
    by_kind[ToString(static_cast<WireErrorKind>(k))] = stats.malformed_by_kind[k];
  }
  nlohmann::json protocol_errors = nlohmann::json::object();
  for (const auto& [kind, count] : stats.protocol_errors) protocol_errors[kind] = count;
  nlohmann::json by_status = nlohmann::json::object();
  for (int s = 0; s < kNumEstimateStatuses; ++s) {
    by_status[ToString(static_cast<EstimateStatus>(s))] = stats.ticks_by_status[s];
  }
  return {{"run", "live"},
          {"elapsed_s", stats.elapsed_s},
          {"period_s", stats.period_s},
          {"ticks", stats.ticks},
          {"frames",
           {{"received", stats.frames_received},
            {"used", stats.frames_used},
            {"late", stats.frames_late},
            {"duplicate", stats.frames_duplicate},
            {"malformed", stats.frames_malformed},
            {"malformed_by_kind", std::move(by_kind)}}},
          {"unknown_labels", stats.unknown_labels},
          {"protocol_errors", std::move(protocol_errors)},
          {"ticks_by_status", std::move(by_status)},
          {"solve_us",
           {{"median", stats.solve_us_median}, {"p99", stats.solve_us_p99}, {"max", stats.solve_us_max}}},
          {"tick_work_us_max", stats.tick_work_us_max},
          {"tick_overruns", stats.tick_overruns},
          {"skipped_tick_slots", stats.skipped_tick_slots}};
}

}  // namespace mocap
