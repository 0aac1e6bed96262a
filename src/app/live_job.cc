#include "mocap/app/live_job.h"

#include <atomic>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>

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

}  // namespace

int RunLiveJob(const LiveJobOptions& options, const std::string& body_name,
               const std::vector<std::string>& labels, bool planar, Estimator* estimator,
               std::string* error) {
  LiveRunnerOptions runner_options = options.runner;
  runner_options.stats_out = &std::cerr;
  if (!runner_options.IsValid(error)) {
    *error = "live mode: " + *error;
    return kExitUsage;
  }
  FrameSourceOptions source_options;
  source_options.labels = labels;
  source_options.log = &std::cerr;
  std::unique_ptr<FrameSource> source;
  if (!OpenFrameSource(options.input, source_options, &source, error)) {
    *error = "--input: " + *error;
    return kExitUsage;
  }
  // Sinks: estimate CSV, JSON lines on stdout, or JSON datagrams.
  EstimateWireContext context;
  context.body = body_name;
  context.mode = estimator->name();
  context.labels = labels;
  context.planar = planar;  // planar bodies send markers as [x, y]
  EstimateCsvWriter csv;
  UdpSender udp;
  const std::string& output = options.output;
  const bool to_udp = IsUdpUrl(output);
  const bool to_stdout = output == "-";
  if (to_udp) {
    UdpEndpoint endpoint;
    if (!ParseUdpUrl(output, &endpoint, error) || !udp.Open(endpoint, error)) {
      *error = "--output: " + *error;
      return kExitUsage;
    }
  } else if (!output.empty() && !to_stdout &&
             !csv.Open(output, body_name, estimator->name(), labels, error)) {
    return kExitFailure;
  }
  LiveViewServer* view = options.view;
  const LiveRunner* runner_for_stats = nullptr;  // set once the runner exists
  double next_stats_wall_s = 0.0;
  EstimateSink sink = [&](const Estimate& estimate, const LiveTick& tick, std::string* sink_error) {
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
    if (!to_json) return csv.Write(estimate, sink_error);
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
  std::fprintf(stderr, "mocap_estimator: live from %s, body '%s' (%zu markers), mode %s, "
               "%.4g Hz ticks; Ctrl-C to stop\n", source->name().c_str(), body_name.c_str(),
               labels.size(), estimator->name().c_str(), runner_options.rate_hz);
  LiveRunner runner(runner_options, source.get(), estimator, sink);
  runner_for_stats = &runner;
  const bool ok = runner.Run(&g_stop_requested, error);
  if (view != nullptr) {
    view->PublishStats(LiveStatsToJson(runner.stats()));
    view->Finish();
  }
  std::string close_error;
  const bool closed = output.empty() || to_udp || to_stdout || csv.Close(&close_error);
  std::cerr << runner.stats().ToString() << std::flush;
  if (!ok) return kExitFailure;
  if (!closed) {
    *error = close_error;
    return kExitFailure;
  }
  return 0;
}

}  // namespace mocap
