// Live mode of mocap_estimator: frames from UDP or stdin, one estimate per
// wall-clock tick to an estimate CSV, stdout (JSON lines) or UDP (JSON
// datagrams), until SIGINT/SIGTERM or the end of stdin.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "mocap/app/live_runner.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/layout_bootstrap.h"
#include "mocap/model/rigid_body.h"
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

// Live calibration (no body file, no capture): the body's labels come from
// the stream (`body_prefix`: the markers "PREFIX:*" of the first message that
// has any) unless `labels` names them; a LayoutBootstrapEstimator learns the
// layout from the first frames (every tick `calibrating` until then, the
// progress on stderr at most once a second), then tracks.
struct LiveCalibrationOptions {
  std::vector<std::string> labels;  // --markers; empty: learned with body_prefix
  std::string body_prefix;
  LayoutBootstrapOptions bootstrap;
  // Called once, when the layout is calibrated (--save_body_def); false with
  // *error stops the run with an error.
  std::function<bool(const RigidBody& body, std::string* error)> on_calibrated;
};

// One body (name, labels in frame order, planar or not) through `estimator`.
// Installs SIGINT/SIGTERM handlers that stop the run, then flushes the output
// and prints the statistics to stderr. Returns the exit status (0; 1 when the
// input or output fails; 2 for bad options) with *error when not 0.
int RunLiveJob(const LiveJobOptions& options, const std::string& body_name,
               const std::vector<std::string>& labels, bool planar, Estimator* estimator,
               std::string* error);

// The same with the layout calibrated online (LiveCalibrationOptions). The
// estimate CSV is opened once the labels are known (the ticks before them are
// written then, without markers); a stream that never names the body's
// markers ends with an error.
int RunLiveCalibrationJob(const LiveJobOptions& options, const std::string& body_name,
                          const LiveCalibrationOptions& calibration, std::string* error);

}  // namespace mocap
