// The live loop: ticks on the wall clock at rate_hz and, at each tick, hands
// the frames received since the last tick to an Estimator and the Estimate to
// a sink. Every tick produces exactly one estimate, frames or not.
//
// Time: the capture time stamps (Frame::time_s), not the arrival times, drive
// the models. At a tick the frames are sorted by time_s; a frame older than or
// equal to the newest state time already given to the estimator is dropped
// and counted as late, or as a duplicate when its time stamp equals that of a
// frame already used. A tick without new frames asks the estimator for a
// prediction at the capture time extrapolated on the wall clock from the
// newest frame used (newest time_s + wall time since it arrived - one period;
// the lag keeps the first frames after a silence from being dropped as late).
// Before the first frame the sender's clock is unknown: the estimator (which
// has no state yet) is asked at the wall time since the start, and this sets
// no limit for the frames to come. From the first frame on, the times handed
// to the estimator never decrease.
//
// Status: the estimator's status on ticks with frames. On a tick without new
// frames the status is `predicted`, and `lost` once no frame has been used for
// lost_after_s of wall time (an `uninitialized`, `calibrating`, `lost` or
// `overrun` status from the estimator is kept). Frames arriving again re-acquire the body.
//
// Stops on the stop flag (set from a signal handler), at the end of the input
// (after a last tick with the frames still pending), or at max_ticks /
// max_duration_s.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "mocap/estimation/estimator.h"
#include "mocap/io/frame_source.h"

namespace mocap {

struct LiveRunnerOptions {
  double rate_hz = 10.0;       // ticks per second of wall time, > 0
  double lost_after_s = 1.0;   // no frame used for this long -> status lost, > 0
  double stats_every_s = 0.0;  // print the statistics this often to stats_out; 0 = never
  std::ostream* stats_out = nullptr;
  int64_t max_ticks = 0;        // stop after this many ticks; 0 = no limit
  double max_duration_s = 0.0;  // stop after this much wall time; 0 = no limit

  bool IsValid(std::string* error) const;
};

// What the sink learns about a tick besides its Estimate.
struct LiveTick {
  int64_t index = 0;          // 0, 1, 2, ...
  double wall_s = 0.0;        // wall time of the tick since Run started
  int frames_used = 0;        // frames handed to the estimator this tick
  double estimator_time_s = 0.0;  // capture time the estimator was asked for
};

// Returns false (with *error) to stop the run with an error.
using EstimateSink =
    std::function<bool(const Estimate& estimate, const LiveTick& tick, std::string* error)>;

constexpr int kNumEstimateStatuses = 6;  // the values of EstimateStatus

struct LiveStats {
  double elapsed_s = 0.0;  // wall time since Run started
  double period_s = 0.0;
  int64_t ticks = 0;
  int64_t frames_received = 0;   // well-formed frames from the source
  int64_t frames_used = 0;       // handed to the estimator
  int64_t frames_late = 0;       // older than the newest state time: dropped
  int64_t frames_duplicate = 0;  // same time stamp as a frame already used: dropped
  int64_t frames_malformed = 0;  // messages the source rejected
  std::array<int64_t, kNumWireErrorKinds> malformed_by_kind{};
  int64_t unknown_labels = 0;
  // Faults of the protocol under the frames (NatNet, QTM), by kind (FrameSourceStats).
  std::vector<std::pair<std::string, int64_t>> protocol_errors;
  std::array<int64_t, kNumEstimateStatuses> ticks_by_status{};  // indexed by EstimateStatus
  // Estimate::solve_us over all ticks.
  double solve_us_median = 0.0;
  double solve_us_p99 = 0.0;
  double solve_us_max = 0.0;
  double tick_work_us_max = 0.0;  // estimator + sink, per tick
  int64_t tick_overruns = 0;      // ticks whose work took longer than the period
  int64_t skipped_tick_slots = 0; // tick slots missed because of overruns

  int64_t TicksWith(EstimateStatus status) const {
    return ticks_by_status[static_cast<int>(status)];
  }
  // A few lines of text, for stderr.
  std::string ToString() const;
};

class LiveRunner {
 public:
  enum class StopReason { kNotStopped, kStopFlag, kEndOfInput, kLimit };

  // Nothing is owned; all must outlive the runner. CHECKs the options are valid
  // (validate them with IsValid first).
  LiveRunner(const LiveRunnerOptions& options, FrameSource* source, Estimator* estimator,
             EstimateSink sink);

  // Runs until stopped (stop may be null). False with *error on an I/O error
  // of the source or a sink error; the statistics are valid either way.
  bool Run(const std::atomic<bool>* stop, std::string* error);

  LiveStats stats() const;
  StopReason stop_reason() const { return stop_reason_; }

 private:
  struct Pending {
    Frame frame;
    double arrival_wall_s;
  };
  bool Tick(double wall_s, std::string* error);
  // At the end of the input: the estimates still owed at the lag, to the sink.
  bool FlushLagged(double wall_s, std::string* error);
  double WallSeconds() const;

  LiveRunnerOptions options_;
  FrameSource* source_;
  Estimator* estimator_;
  EstimateSink sink_;
  StopReason stop_reason_ = StopReason::kNotStopped;

  double start_steady_s_ = 0.0;
  std::vector<Pending> pending_;
  bool have_used_frame_ = false;
  double newest_used_time_s_ = 0.0;
  double newest_used_arrival_wall_s_ = 0.0;
  double last_used_wall_s_ = 0.0;
  bool have_estimator_time_ = false;
  double estimator_time_s_ = 0.0;  // newest time handed to the estimator
  std::vector<double> recent_used_times_s_;  // ascending, bounded
  std::vector<double> solve_us_;
  LiveStats stats_;
};

}  // namespace mocap
