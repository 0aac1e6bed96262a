// The tracking job of mocap_estimator: reads a capture (or listens live),
// selects the bodies, calibrates each body's layout, fits the truck's actuator
// models, runs one estimator per body (in parallel over a worker pool), writes
// the estimate CSV or the gap-filled C3D, and prints the summary. The tool's
// main only translates its flags into TrackingJobOptions and calls
// RunTrackingJob; tests call it directly.
#pragma once

#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "mocap/app/body_selection.h"
#include "mocap/app/gap_fill.h"
#include "mocap/core/estimate.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/serve/live_view_server.h"

namespace mocap {

// Exit statuses of the tools: bad options (flags) and failed input or output.
constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

struct TrackingJobOptions {
  // A capture file (.c3d or marker .csv), or live: udp://HOST:PORT or - (stdin).
  std::string input;
  // Estimate CSV, - (stdout), FILE.c3d (gap-filled copy of a C3D input), live
  // also udp://HOST:PORT; empty: only the summary.
  std::string output;
  // Mode, model and their options; config.rate_hz is the tick rate (0 = every frame).
  EstimatorConfig config;
  std::string model_name;  // as given on the command line, for the summary
  BodySelectionOptions selection;
  // A capture to calibrate the layouts from; "online": learned while running;
  // empty: the input.
  std::string layout_from;
  // A body definition (JSON: name, labels, body-frame coordinates in m) that
  // gives the layout instead of a calibration; live input then needs no
  // capture. save_body_def: write the (one) body's layout there after setup.
  std::string body_def;
  std::string save_body_def;
  // Truck: the capture to fit the actuator models on (empty: the input), unless
  // actuator_hmkn gives them as "h,m,k,n" (parsed with ParseActuatorHmkn).
  std::string actuator_from;
  std::string actuator_hmkn;
  int throttle_delay_ticks = 4;
  int steering_delay_ticks = 2;
  bool smooth = false;  // the two-filter smoother over the whole capture
  // Live only: the wall-clock tick rate (--rate_hz as given; config.rate_hz may
  // differ only for outputs that live mode refuses), status lost after this long
  // without a frame, and how often to print the statistics (0: only at exit).
  double live_rate_hz = 10.0;
  double lost_after_s = 1.0;
  double stats_every_s = 0.0;
  // Bodies estimated in parallel (>= 1); the output does not depend on it.
  int threads = 1;
  // File input: replay the capture on the wall clock at this multiple of its
  // own rate (1: real time), tick by tick over every body, so that the live
  // view can be watched; 0: as fast as it goes. The estimates do not depend on
  // it. Refused (> 0) for live input, which comes at the sender's pace.
  double speed = 0.0;
  // The browser view (--serve): served during the run when `serve` is set.
  bool serve = false;
  LiveViewOptions view;
  // Called once the view listens, before the first tick (tests: the port that
  // view.port = 0 got).
  std::function<void(const LiveViewServer&)> on_serving;
  // Notes and warnings go to `log`; the summary to `summary`, or, when null, to
  // stdout (stderr when the estimates go to stdout).
  FILE* log = stderr;
  FILE* summary = nullptr;
  // --mode=batch: each body's progress. When set, it is called from the body's
  // worker (several bodies may call at once) before each chunk's solve, with
  // the body's index, the number of bodies and the fraction of the body's
  // solves done (0 <= fraction < 1), and `log` gets no progress lines; else
  // each chunk's solve prints "batch: body 'NAME': pass P of Q, chunk C of D".
  std::function<void(int body, int bodies, double fraction_done)> on_batch_progress;
  // Return every body's estimate of every tick in TrackingJobResult::estimates.
  // False: a run that can stream them does and keeps none: --mode=batch to a
  // gap-filled C3D (not paced, no live view) turns each estimate into its
  // fills as the batch makes it, so that its memory does not grow with the
  // capture by an estimate per frame and body (the tools set it false; the
  // output is the same either way).
  bool keep_estimates = true;
};

// What an offline job estimated: the bodies tracked (those skipped under
// --bodies=all left out), in order, and each one's estimate of every tick.
struct TrackingJobResult {
  std::string mode_name;  // as the output names it (ekf, window, window_smoothed, ...)
  std::vector<BodySelection> bodies;
  std::vector<std::vector<Estimate>> estimates;  // empty per body when streamed (keep_estimates)
  int frames = 0;  // frames of the input
  // The gap-filled C3D output (--output=*.c3d): the samples filled, per body
  // and in all; empty otherwise.
  GapFillSummary gap_fill;
};

// Runs the job. Returns the exit status: 0 done, kExitFailure when the input
// or the output fails, kExitUsage when the options do not fit the input; *error
// says why (without the tool's name) when not 0. result may be null.
int RunTrackingJob(const TrackingJobOptions& options, TrackingJobResult* result, std::string* error);

// --actuator_hmkn: "h,m,k,n" (v = h u_throttle + m, w = k u_steering + n).
bool ParseActuatorHmkn(const std::string& text, TruckActuatorModel* model, std::string* error);

// Live input: udp://HOST:PORT or - (stdin); anything else is a capture file.
bool IsLiveInput(const std::string& input);

// True when the path ends in .c3d (any case).
bool IsC3dPath(const std::string& path);

// A dataset bundled in data/: ./data, ../data, then beside the executable (its
// ../data and data); empty when not found.
std::string FindBundledDataset(const char* argv0, const std::string& name);

}  // namespace mocap
