#include "mocap/app/live_runner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <utility>

#include <glog/logging.h>

namespace mocap {
namespace {

// Time stamps closer than this are the same frame.
constexpr double kSameTimeS = 1e-9;
constexpr size_t kRecentUsedTimes = 4096;
// The longest wait inside one Poll, so the stop flag is seen promptly.
constexpr double kMaxPollWaitS = 0.05;

double Percentile(std::vector<double> values, double fraction) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  // Nearest rank.
  const double rank = std::ceil(fraction * static_cast<double>(values.size()));
  const size_t index =
      static_cast<size_t>(std::clamp(rank, 1.0, static_cast<double>(values.size()))) - 1;
  return values[index];
}

}  // namespace

bool LiveRunnerOptions::IsValid(std::string* error) const {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz) || rate_hz > 10000.0) {
    *error = "rate_hz must be in (0, 10000] for live mode, got " + std::to_string(rate_hz);
    return false;
  }
  if (!(lost_after_s > 0.0) || !std::isfinite(lost_after_s)) {
    *error = "lost_after_s must be a positive number of seconds, got " +
             std::to_string(lost_after_s);
    return false;
  }
  if (!(stats_every_s >= 0.0) || !std::isfinite(stats_every_s)) {
    *error = "stats_every_s must be >= 0 (0 = only at exit), got " + std::to_string(stats_every_s);
    return false;
  }
  if (max_ticks < 0) {
    *error = "max_ticks must be >= 0 (0 = no limit)";
    return false;
  }
  if (!(max_duration_s >= 0.0) || !std::isfinite(max_duration_s)) {
    *error = "max_duration_s must be >= 0 (0 = no limit)";
    return false;
  }
  return true;
}

std::string LiveStats::ToString() const {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1);
  out << "live statistics after " << elapsed_s << " s: " << ticks << " ticks";
  if (period_s > 0.0) out << " at " << 1.0 / period_s << " Hz";
  out << "\n  frames: received " << frames_received << ", used " << frames_used << ", late "
      << frames_late << ", duplicate " << frames_duplicate << ", malformed " << frames_malformed;
  if (frames_malformed > 0) {
    out << " (";
    bool first = true;
    for (int k = 0; k < kNumWireErrorKinds; ++k) {
      if (malformed_by_kind[k] == 0) continue;
      out << (first ? "" : ", ") << mocap::ToString(static_cast<WireErrorKind>(k)) << " "
          << malformed_by_kind[k];
      first = false;
    }
    out << ")";
  }
  if (unknown_labels > 0) out << ", unknown marker labels " << unknown_labels;
  if (!protocol_errors.empty()) {
    out << "\n  protocol faults:";
    for (size_t k = 0; k < protocol_errors.size(); ++k) {
      out << (k == 0 ? " " : ", ") << protocol_errors[k].first << " " << protocol_errors[k].second;
    }
  }
  out << "\n  ticks by status:";
  for (int s = 0; s < kNumEstimateStatuses; ++s) {
    out << (s == 0 ? " " : ", ") << mocap::ToString(static_cast<EstimateStatus>(s)) << " "
        << ticks_by_status[s];
  }
  out << "\n  solve time (us): median " << solve_us_median << ", p99 " << solve_us_p99
      << ", max " << solve_us_max << "; tick work max " << tick_work_us_max << " us";
  out << "\n  tick overruns (work > " << period_s * 1e3 << " ms period): " << tick_overruns
      << ", skipped tick slots " << skipped_tick_slots << "\n";
  return out.str();
}

LiveRunner::LiveRunner(const LiveRunnerOptions& options, FrameSource* source,
                       Estimator* estimator, EstimateSink sink)
    : options_(options), source_(source), estimator_(estimator), sink_(std::move(sink)) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
  CHECK(source_ != nullptr && estimator_ != nullptr && sink_);
  stats_.period_s = 1.0 / options_.rate_hz;
}

double LiveRunner::WallSeconds() const {
  const double now_s = std::chrono::duration<double>(
                           std::chrono::steady_clock::now().time_since_epoch())
                           .count();
  return now_s - start_steady_s_;
}

bool LiveRunner::Run(const std::atomic<bool>* stop, std::string* error) {
  start_steady_s_ = 0.0;
  start_steady_s_ = WallSeconds();
  const double period_s = stats_.period_s;
  double next_tick_s = period_s;
  double next_stats_s = options_.stats_every_s;
  stop_reason_ = StopReason::kNotStopped;
  std::vector<Frame> received;
  while (true) {
    // Gather frames until the tick is due.
    bool end_of_input = false;
    while (true) {
      if (stop != nullptr && stop->load()) {
        stop_reason_ = StopReason::kStopFlag;
        break;
      }
      const double now_s = WallSeconds();
      if (now_s >= next_tick_s) break;
      received.clear();
      if (!source_->Poll(std::min(next_tick_s - now_s, kMaxPollWaitS), &received, error)) {
        stats_.elapsed_s = WallSeconds();
        return false;
      }
      const double arrival_s = WallSeconds();
      for (Frame& frame : received) pending_.push_back({std::move(frame), arrival_s});
      if (source_->AtEnd()) {
        end_of_input = true;
        break;
      }
    }
    if (stop_reason_ == StopReason::kStopFlag) break;

    const double tick_start_s = WallSeconds();
    if (!Tick(tick_start_s, error)) {
      stats_.elapsed_s = WallSeconds();
      return false;
    }
    const double tick_end_s = WallSeconds();
    const double work_s = tick_end_s - tick_start_s;
    stats_.tick_work_us_max = std::max(stats_.tick_work_us_max, work_s * 1e6);
    if (work_s > period_s) ++stats_.tick_overruns;

    if (end_of_input) {
      stop_reason_ = StopReason::kEndOfInput;
      // The estimates still owed at the lag (--lag_ticks), to the sink.
      if (!FlushLagged(tick_end_s, error)) {
        stats_.elapsed_s = WallSeconds();
        return false;
      }
      break;
    }
    if ((options_.max_ticks > 0 && stats_.ticks >= options_.max_ticks) ||
        (options_.max_duration_s > 0.0 && tick_end_s >= options_.max_duration_s)) {
      stop_reason_ = StopReason::kLimit;
      break;
    }
    if (options_.stats_every_s > 0.0 && options_.stats_out != nullptr &&
        tick_end_s >= next_stats_s) {
      stats_.elapsed_s = tick_end_s;
      *options_.stats_out << stats().ToString() << std::flush;
      while (next_stats_s <= tick_end_s) next_stats_s += options_.stats_every_s;
    }
    // The next slot; slots already past (the tick overran) are skipped.
    next_tick_s += period_s;
    if (tick_end_s >= next_tick_s) {
      const int64_t missed =
          static_cast<int64_t>(std::floor((tick_end_s - next_tick_s) / period_s)) + 1;
      stats_.skipped_tick_slots += missed;
      next_tick_s += static_cast<double>(missed) * period_s;
    }
  }
  stats_.elapsed_s = WallSeconds();
  return true;
}

bool LiveRunner::Tick(double wall_s, std::string* error) {
  // Capture order; ties keep arrival order.
  std::stable_sort(pending_.begin(), pending_.end(), [](const Pending& a, const Pending& b) {
    return a.frame.time_s < b.frame.time_s;
  });
  std::vector<Frame> frames;
  double newest_arrival_s = 0.0;
  auto was_used = [this](double time_s) {
    const auto it = std::lower_bound(recent_used_times_s_.begin(), recent_used_times_s_.end(),
                                     time_s - kSameTimeS);
    return it != recent_used_times_s_.end() && *it <= time_s + kSameTimeS;
  };
  for (Pending& pending : pending_) {
    const double time_s = pending.frame.time_s;
    if (!frames.empty() && std::abs(time_s - frames.back().time_s) <= kSameTimeS) {
      ++stats_.frames_duplicate;
      continue;
    }
    if (have_estimator_time_ && time_s <= estimator_time_s_ + kSameTimeS) {
      if (was_used(time_s)) {
        ++stats_.frames_duplicate;
      } else {
        ++stats_.frames_late;
      }
      continue;
    }
    newest_arrival_s = std::max(newest_arrival_s, pending.arrival_wall_s);
    frames.push_back(std::move(pending.frame));
  }
  pending_.clear();

  double estimator_time_s = 0.0;
  if (!frames.empty()) {
    estimator_time_s = frames.back().time_s;
  } else if (have_used_frame_) {
    // Lags the sender's clock by one period, so that the first frames after a
    // silence are not behind the prediction (they would be dropped as late).
    estimator_time_s =
        newest_used_time_s_ + std::max(0.0, wall_s - newest_used_arrival_wall_s_ - stats_.period_s);
  } else {
    // Nothing seen yet: the wall time since the start, which sets no
    // watermark (the sender's clock is not known yet).
    estimator_time_s = wall_s;
  }
  if (have_estimator_time_) estimator_time_s = std::max(estimator_time_s, estimator_time_s_);

  Estimate estimate = estimator_->Update(frames, estimator_time_s);
  if (have_used_frame_ || !frames.empty()) {
    have_estimator_time_ = true;
    estimator_time_s_ = estimator_time_s;
  }

  if (!frames.empty()) {
    for (const Frame& frame : frames) recent_used_times_s_.push_back(frame.time_s);
    if (recent_used_times_s_.size() > kRecentUsedTimes) {
      recent_used_times_s_.erase(
          recent_used_times_s_.begin(),
          recent_used_times_s_.begin() +
              static_cast<std::ptrdiff_t>(recent_used_times_s_.size() - kRecentUsedTimes));
    }
    have_used_frame_ = true;
    newest_used_time_s_ = frames.back().time_s;
    newest_used_arrival_wall_s_ = newest_arrival_s;
    last_used_wall_s_ = wall_s;
    stats_.frames_used += static_cast<int64_t>(frames.size());
  } else if (estimate.lag_ticks == 0 && HasPose(estimate.status) &&
             estimate.status != EstimateStatus::kOverrun) {
    // (A lagged estimate is of an older tick, whose frames it has.)
    const double silent_s = wall_s - (have_used_frame_ ? last_used_wall_s_ : 0.0);
    if (silent_s > options_.lost_after_s || estimate.status == EstimateStatus::kLost) {
      estimate.status = EstimateStatus::kLost;
    } else {
      estimate.status = EstimateStatus::kPredicted;
    }
  }

  LiveTick tick;
  tick.index = stats_.ticks;
  tick.wall_s = wall_s;
  tick.frames_used = static_cast<int>(frames.size());
  tick.estimator_time_s = estimator_time_s;
  ++stats_.ticks;
  solve_us_.push_back(estimate.solve_us);
  // The first --lag_ticks ticks owe no estimate yet.
  if (estimate.pending) return true;
  ++stats_.ticks_by_status[static_cast<int>(estimate.status)];
  return sink_(estimate, tick, error);
}

bool LiveRunner::FlushLagged(double wall_s, std::string* error) {
  for (const Estimate& estimate : estimator_->Flush()) {
    LiveTick tick;
    tick.index = stats_.ticks - 1;
    tick.wall_s = wall_s;
    tick.frames_used = 0;
    tick.estimator_time_s = estimator_time_s_;
    ++stats_.ticks_by_status[static_cast<int>(estimate.status)];
    if (!sink_(estimate, tick, error)) return false;
  }
  return true;
}

LiveStats LiveRunner::stats() const {
  LiveStats out = stats_;
  const FrameSourceStats& source = source_->stats();
  out.frames_received = source.frames;
  out.frames_malformed = source.malformed;
  out.malformed_by_kind = source.malformed_by_kind;
  out.unknown_labels = source.unknown_labels;
  out.protocol_errors = source.protocol_errors;
  out.solve_us_median = Percentile(solve_us_, 0.5);
  out.solve_us_p99 = Percentile(solve_us_, 0.99);
  out.solve_us_max =
      solve_us_.empty() ? 0.0 : *std::max_element(solve_us_.begin(), solve_us_.end());
  return out;
}

}  // namespace mocap
