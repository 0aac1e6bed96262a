#include "mocap/app/live_job.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <utility>

#include "mocap/app/run_summary.h"
#include "mocap/app/tracking_job.h"
#include "mocap/io/estimate_csv.h"
#include "mocap/io/frame_source.h"
#include "mocap/io/udp.h"
#include "mocap/io/wire_format.h"

namespace mocap {
namespace {

// Set from the signal handler: a plain lock-free atomic is all it may touch.
std::atomic<bool> g_stop_requested{false};
extern "C" void RequestStop(int /*signal*/) { g_stop_requested = true; }

// The estimator of a live calibration: a LayoutBootstrapEstimator, created
// once the source knows the body's labels; `calibrating` until it has learned
// the layout. Progress goes to stderr at most once a second of wall time.
class LiveCalibrationEstimator : public Estimator {
 public:
  LiveCalibrationEstimator(const LiveCalibrationOptions& options, std::string body_name,
                           const FrameSource* source)
      : options_(options), body_name_(std::move(body_name)), source_(source) {}

  Estimate Update(const std::vector<Frame>& frames, double tick_time_s) override {
    if (bootstrap_ == nullptr && error_.empty() && source_->labels_known()) {
      bootstrap_ = LayoutBootstrapEstimator::Create(options_.bootstrap, source_->labels(), &error_);
      if (bootstrap_ == nullptr) error_ = "body '" + body_name_ + "': " + error_;
    }
    if (bootstrap_ == nullptr) {
      Estimate e;
      e.time_s = frames.empty() ? tick_time_s : frames.back().time_s;
      e.status = EstimateStatus::kCalibrating;
      return e;
    }
    if (bootstrap_->calibrated()) return bootstrap_->Update(frames, tick_time_s);
    Estimate e = bootstrap_->Update(frames, tick_time_s);
    if (bootstrap_->calibrated()) {
      std::fprintf(stderr, "mocap_estimator: body '%s': layout calibrated from %d frames at %.3f s\n",
                   body_name_.c_str(), bootstrap_->calibration_frames(), bootstrap_->calibration_time_s());
      newly_calibrated_ = true;
    } else {
      ReportProgress();
    }
    return e;
  }
  std::vector<Estimate> Flush() override {
    return bootstrap_ != nullptr ? bootstrap_->Flush() : std::vector<Estimate>();
  }
  std::string name() const override { return options_.bootstrap.config.mode; }

  // Set when the bootstrap cannot be created for the labels the stream gave.
  const std::string& error() const { return error_; }
  bool calibrated() const { return bootstrap_ != nullptr && bootstrap_->calibrated(); }
  const LayoutBootstrapEstimator* bootstrap() const { return bootstrap_.get(); }
  // True once, after the tick that calibrated the layout.
  bool TakeNewlyCalibrated() { return std::exchange(newly_calibrated_, false); }

 private:
  void ReportProgress() {
    const auto now = std::chrono::steady_clock::now();
    if (reported_ && now - last_report_ < std::chrono::seconds(1)) return;
    reported_ = true;
    last_report_ = now;
    const LayoutBootstrapOptions& o = bootstrap_->options();
    std::fprintf(stderr, "mocap_estimator: calibrating body '%s': %d of %d complete frames (%d frames "
                 "over %.2f of %.2f s)\n", body_name_.c_str(), bootstrap_->buffered_complete_frames(),
                 o.complete_frames, bootstrap_->buffered_frames(), bootstrap_->buffered_span_s(), o.max_wait_s);
    if (!bootstrap_->last_calibration_error().empty()) {
      std::fprintf(stderr, "mocap_estimator:   last attempt: %s\n", bootstrap_->last_calibration_error().c_str());
    }
  }

  LiveCalibrationOptions options_;
  std::string body_name_;
  const FrameSource* source_;
  std::unique_ptr<LayoutBootstrapEstimator> bootstrap_;
  std::string error_;
  bool newly_calibrated_ = false;
  bool reported_ = false;
  std::chrono::steady_clock::time_point last_report_;
};

// The live run of RunLiveJob and RunLiveCalibrationJob: with `calibration`
// set, `estimator` is its LiveCalibrationEstimator and the labels may be
// learned from the stream.
int RunLive(const LiveJobOptions& options, const std::string& body_name,
            const FrameSourceOptions& source_options, bool planar, Estimator* estimator,
            const LiveCalibrationOptions* calibration,
            const std::function<Estimator*(const FrameSource*)>& make_estimator, std::string* error) {
  LiveRunnerOptions runner_options = options.runner;
  runner_options.stats_out = &std::cerr;
  if (!runner_options.IsValid(error)) {
    *error = "live mode: " + *error;
    return kExitUsage;
  }
  std::unique_ptr<FrameSource> source;
  if (!OpenFrameSource(options.input, source_options, &source, error)) {
    *error = "--input: " + *error;
    return kExitUsage;
  }
  if (estimator == nullptr) estimator = make_estimator(source.get());
  auto* online = calibration != nullptr ? static_cast<LiveCalibrationEstimator*>(estimator) : nullptr;
  // Sinks: estimate CSV, JSON lines on stdout, or JSON datagrams.
  EstimateWireContext context;
  context.body = body_name;
  context.mode = estimator->name();
  context.labels = source->labels();  // empty until the stream names the body's markers
  context.planar = planar;  // planar bodies send markers as [x, y]
  EstimateCsvWriter csv;
  UdpSender udp;
  const std::string& output = options.output;
  const bool to_udp = IsUdpUrl(output);
  const bool to_stdout = output == "-";
  const bool to_csv = !output.empty() && !to_udp && !to_stdout;
  bool csv_open = false;
  std::vector<Estimate> before_labels;  // CSV: the ticks before the labels were known
  if (to_udp) {
    UdpEndpoint endpoint;
    if (!ParseUdpUrl(output, &endpoint, error) || !udp.Open(endpoint, error)) {
      *error = "--output: " + *error;
      return kExitUsage;
    }
  } else if (to_csv && source->labels_known()) {
    if (!csv.Open(output, body_name, estimator->name(), source->labels(), error)) return kExitFailure;
    csv_open = true;
  }
  LiveViewServer* view = options.view;
  const LiveRunner* runner_for_stats = nullptr;  // set once the runner exists
  double next_stats_wall_s = 0.0;
  EstimateSink sink = [&](const Estimate& estimate, const LiveTick& tick, std::string* sink_error) {
    if (online != nullptr) {
      if (!online->error().empty()) {
        *sink_error = online->error();
        return false;
      }
      if (online->TakeNewlyCalibrated() && calibration->on_calibrated &&
          !calibration->on_calibrated(online->bootstrap()->initial_body(), sink_error)) {
        return false;
      }
      if (context.labels.empty() && source->labels_known()) context.labels = source->labels();
      context.planar = source->planar();
    }
    context.tick = tick.index;
    context.frames_used = tick.frames_used;
    const bool to_json = to_udp || to_stdout;
    const std::string line = to_json || view != nullptr ? EstimateToWireJson(estimate, context) : "";
    if (view != nullptr) {
      view->PublishEstimate(line);
      if (tick.wall_s >= next_stats_wall_s) {
        LiveStats stats = runner_for_stats->stats();
        stats.elapsed_s = tick.wall_s;
        view->PublishStats(LiveStatsToJson(stats));
        next_stats_wall_s = tick.wall_s + kLiveViewStatsPeriodS;
      }
    }
    if (output.empty()) return true;
    if (to_csv) {
      if (!csv_open && !source->labels_known()) {
        before_labels.push_back(estimate);
        return true;
      }
      if (!csv_open) {
        if (!csv.Open(output, body_name, estimator->name(), source->labels(), sink_error)) return false;
        csv_open = true;
        const int m = static_cast<int>(source->labels().size());
        for (Estimate& early : before_labels) {
          SetMarkersSeenOnly(nullptr, m, &early);
          if (!csv.Write(early, sink_error)) return false;
        }
        before_labels.clear();
      }
      return csv.Write(estimate, sink_error);
    }
    if (to_udp) return udp.Send(line, sink_error);
    std::cout << line << '\n' << std::flush;
    if (!std::cout) *sink_error = "writing to stdout failed";
    return static_cast<bool>(std::cout);
  };
  struct sigaction action {};
  action.sa_handler = RequestStop;  // no SA_RESTART: poll() returns at once
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  std::string mode_text = estimator->name();
  const std::string solve = estimator->SolveDescription();
  if (!solve.empty()) mode_text += " (" + solve + ")";
  if (source->labels_known()) {
    std::fprintf(stderr, "mocap_estimator: live from %s, body '%s' (%zu markers), mode %s, "
                 "%.4g Hz ticks; Ctrl-C to stop\n", source->name().c_str(), body_name.c_str(),
                 source->labels().size(), mode_text.c_str(), runner_options.rate_hz);
  } else {
    std::fprintf(stderr, "mocap_estimator: live from %s, body '%s' (the markers '%s:*' of the stream), "
                 "mode %s, %.4g Hz ticks; Ctrl-C to stop\n", source->name().c_str(), body_name.c_str(),
                 source_options.body_prefix.c_str(), mode_text.c_str(), runner_options.rate_hz);
  }
  if (online != nullptr) {
    const LayoutBootstrapOptions& b = calibration->bootstrap;
    std::fprintf(stderr, "mocap_estimator: no body file and no capture: calibrating the layout online "
                 "from the first %d complete frames (or %.2f s of frames); status 'calibrating' until then\n",
                 b.complete_frames, b.max_wait_s);
  }
  std::fflush(stderr);
  LiveRunner runner(runner_options, source.get(), estimator, sink);
  runner_for_stats = &runner;
  bool ok = runner.Run(&g_stop_requested, error);
  if (view != nullptr) {
    view->PublishStats(LiveStatsToJson(runner.stats()));
    view->Finish();
  }
  std::string close_error;
  const bool closed = !csv_open || csv.Close(&close_error);
  std::cerr << runner.stats().ToString() << std::flush;
  if (!ok) return kExitFailure;
  if (!closed) {
    *error = close_error;
    return kExitFailure;
  }
  if (online != nullptr && !source->labels_known()) {
    *error = "live calibration: the stream from " + source->name() + " never named the markers of body '" +
             body_name + "' ('" + source_options.body_prefix + ":*'); no estimates were written";
    return kExitFailure;
  }
  if (online != nullptr && !online->error().empty()) {
    *error = online->error();
    return kExitUsage;
  }
  if (online != nullptr && online->TakeNewlyCalibrated() && calibration->on_calibrated &&
      !calibration->on_calibrated(online->bootstrap()->initial_body(), error)) {
    return kExitFailure;
  }
  if (online != nullptr && online->bootstrap() == nullptr) {
    *error = "live calibration: the input ended before the first frame of body '" + body_name + "'";
    return kExitFailure;
  }
  if (online != nullptr && !online->calibrated()) {
    const std::string& last = online->bootstrap()->last_calibration_error();
    *error = "live calibration: the input ended before the layout of body '" + body_name + "' was learned (" +
             std::to_string(online->bootstrap()->buffered_complete_frames()) + " of " +
             std::to_string(calibration->bootstrap.complete_frames) + " complete frames" +
             (last.empty() ? std::string(")") : "; " + last + ")");
    return kExitFailure;
  }
  return 0;
}

}  // namespace

int RunLiveJob(const LiveJobOptions& options, const std::string& body_name,
               const std::vector<std::string>& labels, bool planar, Estimator* estimator,
               std::string* error) {
  FrameSourceOptions source_options;
  source_options.labels = labels;
  source_options.log = &std::cerr;
  return RunLive(options, body_name, source_options, planar, estimator, nullptr, nullptr, error);
}

int RunLiveCalibrationJob(const LiveJobOptions& options, const std::string& body_name,
                          const LiveCalibrationOptions& calibration, std::string* error) {
  FrameSourceOptions source_options;
  source_options.labels = calibration.labels;
  source_options.body_prefix = calibration.body_prefix;
  source_options.log = &std::cerr;
  std::unique_ptr<LiveCalibrationEstimator> estimator;
  const auto make = [&](const FrameSource* source) -> Estimator* {
    estimator = std::make_unique<LiveCalibrationEstimator>(calibration, body_name, source);
    return estimator.get();
  };
  return RunLive(options, body_name, source_options, /*planar=*/false, nullptr, &calibration, make, error);
}

}  // namespace mocap
