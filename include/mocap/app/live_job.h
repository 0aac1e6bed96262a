// Live mode of mocap_estimator: frames from UDP or stdin, one estimate per
// wall-clock tick to an estimate CSV, stdout (JSON lines) or UDP (JSON
// datagrams), until SIGINT/SIGTERM or the end of stdin.
#pragma once

#include <string>
#include <vector>

#include "mocap/app/live_runner.h"
#include "mocap/estimation/estimator.h"
#include "mocap/serve/live_view_server.h"

namespace mocap {

struct LiveJobOptions {
  std::string input;   // udp://HOST:PORT or - (stdin)
  std::string output;  // FILE.csv, - (JSON lines on stdout), udp://HOST:PORT, or empty (none)
  LiveRunnerOptions runner;
  // The browser view: every estimate and, twice a second, the statistics are
  // published to it; Finish()ed at the end. Null: none. Not owned.
  LiveViewServer* view = nullptr;
};

// One body (name, labels in frame order, planar or not) through `estimator`.
// Installs SIGINT/SIGTERM handlers that stop the run, then flushes the output
// and prints the statistics to stderr. Returns the exit status (0; 1 when the
// input or output fails; 2 for bad options) with *error when not 0.
int RunLiveJob(const LiveJobOptions& options, const std::string& body_name,
               const std::vector<std::string>& labels, bool planar, Estimator* estimator,
               std::string* error);

}  // namespace mocap
