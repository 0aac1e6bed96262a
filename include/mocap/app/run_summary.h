// The statistics of a run, as the exit summary prints them and as the live
// view's GET /stats serves them while the run goes on: one body's estimates
// summarised (file runs), and the live runner's statistics as JSON.
#pragma once

#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "mocap/app/live_runner.h"
#include "mocap/core/estimate.h"

namespace mocap {

// How often a run publishes its statistics to the live view, wall time.
constexpr double kLiveViewStatsPeriodS = 0.5;

struct BodyRunSummary {
  int64_t ticks = 0;
  int64_t uninitialized = 0;  // ticks without a pose: uninitialized or calibrating
  int64_t lost = 0;
  int64_t overruns = 0;  // ticks over the window's solve budget
  // [k]: initialised ticks with k markers predicted, k = 0 .. number of markers.
  std::vector<int64_t> ticks_by_predicted;
  int64_t markers_rejected = 0;  // by the EKF's gate
  double solve_us_mean = 0.0;
  double solve_us_p99 = 0.0;

  nlohmann::json ToJson() const;
};

// A body's run summarised estimate by estimate, as the estimates come (a
// run that streams them keeps only this: a solve time per tick).
class BodyRunSummarizer {
 public:
  explicit BodyRunSummarizer(int num_markers);
  void Add(const Estimate& estimate);
  BodyRunSummary Summary() const;
  int64_t ticks() const { return static_cast<int64_t>(solve_us_.size()); }

 private:
  BodyRunSummary counts_;  // every field but the solve times
  std::vector<double> solve_us_;
};

// The first `count` estimates of a body's run.
BodyRunSummary SummarizeBodyRun(const Estimate* estimates, size_t count, int num_markers);

// LiveStats::ToString's content as JSON: "run": "live", "ticks", "frames"
// (received, used, late, duplicate, malformed and malformed_by_kind),
// "ticks_by_status", "solve_us" (median, p99, max), overruns.
nlohmann::json LiveStatsToJson(const LiveStats& stats);

}  // namespace mocap
