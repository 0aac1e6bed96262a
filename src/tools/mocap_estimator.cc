// mocap_estimator: tracks rigid bodies through a capture file (or a live
// stream) and writes the estimate CSV (one row per tick and body) or a
// gap-filled C3D; with --output_dir it gap-fills many files into a folder.
// With no arguments it runs the main job on the bundled data/truck_markers.csv
// and prints a summary. See --help. This main only checks the flags and
// translates them into mocap::TrackingJobOptions; the job itself is
// mocap::RunTrackingJob (src/app/tracking_job.cc), the many-files batch
// mocap::RunBatchFiles (src/app/batch_files.cc).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include <unistd.h>

#include <gflags/gflags.h>

#include "flag_check.h"

#include "mocap/app/allocator_tuning.h"
#include "mocap/app/batch_files.h"
#include "mocap/app/tracking_job.h"
#include "mocap/app/worker_pool.h"

DEFINE_string(mode, "window", "estimator: window (the Ceres fixed-lag sliding-window smoother), "
              "ekf (the paper's extended Kalman filter, the baseline) or batch (offline input only: "
              "the whole capture as one Ceres problem, one state per frame, solved in overlapping "
              "chunks; docs/formulation_batch.md); --output=*.c3d defaults to batch unless "
              "--mode or --smooth is given");
DEFINE_double(batch_chunk_s, 30.0, "batch: length of the chunks a long capture is solved in, s "
              "(> --batch_overlap_s)");
DEFINE_double(batch_overlap_s, 2.0, "batch: overlap of consecutive chunks, s (>= 0; each output "
              "frame is at least half of it from a chunk end)");
DEFINE_int32(batch_noise_passes, 1, "batch: re-estimations of the motion prior's intensity from the "
             "seen frames, each followed by a solve (0..10; 0: the model's configured noise)");
DEFINE_double(batch_intensity_bandwidth_s, mocap::BatchOptions().intensity_bandwidth_s,
              "batch: the motion prior's level per step, from the likelihood of the seen markers "
              "within a Gaussian kernel of this standard deviation in time, s (one level through "
              "each stretch with nothing seen; 0: one level for the whole capture)");
DEFINE_int32(window, 20, "window: length of the fixed-lag window, ticks (>= 2, and > "
             "--lag_ticks; 20 ties 50 and 100 in accuracy at lags up to 10: docs/RESULTS.md)");
DEFINE_string(window_solve, "incremental", "window: full (every state of the window re-solved at "
              "every tick) or incremental (the default: the newest --active_ticks in the problem, "
              "the older ones summarized by the marginalization prior and re-solved only while "
              "the pose is uncertain, when markers reappear, a fault is found late or the "
              "summary's linearization is off; docs/formulation.md, \"Incremental window\")");
DEFINE_int32(active_ticks, 10, "window, --window_solve=incremental: ticks kept in the problem "
             "(>= 2, <= --window; grown to --lag_ticks + 1 when that is larger)");
DEFINE_int32(lag_ticks, 0, "output the estimate of the state this many ticks back, smoothed with "
             "the newer ticks (window: its lagged state, at most --window - 1; ekf: the fixed-lag "
             "Rauch-Tung-Striebel smoother); the latency is the lag; 0 = the newest state");
DEFINE_string(frames, "", "frames of a tick the estimator uses: all (window: one state per "
              "frame, solved once per tick; ekf: an update per frame) or newest (the paper's "
              "decimation: the newest frame of each tick); default: newest, except all for the "
              "spatial ekf (docs/RESULTS.md, \"Every frame\")");
DEFINE_double(max_solve_ms, 5.0, "window: budget of a whole tick (solve and covariance), ms; a "
              "tick over budget returns the prediction, flagged 'overrun', and is counted");
DEFINE_int32(max_iterations, 4, "window: Levenberg-Marquardt iterations per tick (>= 1)");
DEFINE_double(loss_scale_m, 0.005, "window: scale of the robust (Huber) loss on the marker "
              "observations, m");
DEFINE_string(loss, "huber", "window: robust loss on the marker observations: huber or cauchy");
DEFINE_string(input, "", "capture to read: .c3d or marker .csv (default with no arguments: the "
              "bundled data/truck_markers.csv); live: udp://HOST:PORT (one JSON frame per "
              "datagram), natnet://SERVER[:PORT] (OptiTrack Motive's NatNet 2.x/3.x stream; "
              "docs/live_input.md), qtm://HOST[:PORT][?udp=N] (Qualisys QTM's RT protocol, "
              "labelled 3D, port 22223 by default; docs/live_input.md) or - (one per line on "
              "stdin), see docs/wire_format.md; live without --layout_from or --body_def calibrates "
              "the layout online (--layout_from=online); with "
              "--output_dir: several C3D captures, A.c3d,B.c3d or a FOLDER (its *.c3d)");
DEFINE_string(output, "", "estimate CSV to write, or - for stdout; empty: only the summary; "
              "FILE.c3d (C3D input only): a copy of the input with every selected body's missing "
              "samples filled by the estimate, residual word 0, all else bit-identical (README "
              "'Gap-filled C3D'); live: FILE.csv, - (one JSON estimate per tick and line) or "
              "udp://HOST:PORT");
DEFINE_string(output_dir, "", "many files: gap-fill every capture that --input names (A.c3d,B.c3d "
              "or a FOLDER: its *.c3d, sorted by name) as --output=FILE.c3d would, into "
              "DIR/<name>.c3d, and write DIR/report.csv (one line per input: input, output, status "
              "ok|failed, frames, bodies, filled and missing samples, seconds, error); a file that "
              "fails is reported and skipped (no output for it), the others still run; DIR is "
              "created when its parent exists; exit status 1 when any file failed; not with "
              "--output or live input (README 'Many files')");
DEFINE_int32(jobs, 1, "with --output_dir: files filled at once, 1..64 (the outputs do not depend on "
             "it); --threads then defaults to the cores / jobs");
DEFINE_double(lost_after_s, 1.0, "live: status lost after this long without a frame, s");
DEFINE_double(stats_every_s, 0.0, "live: also print the statistics to stderr this often, s "
              "(0: only at exit)");
DEFINE_string(body_prefix, "", "body selection: the markers labelled NAME:* (file order); "
              "several bodies: A,B (offline only), one estimator each; with --markers: the body names");
DEFINE_string(bodies, "", "all: every body of the input, the markers grouped by the text before "
              "':' in their labels (labels without ':' are left out, with a note); a body that "
              "cannot be calibrated is skipped with a warning; offline only");
DEFINE_string(markers, "", "body selection: comma-separated marker labels, in this order; "
              "several bodies separated by '/' (A1,A2,A3/B1,B2,B3), named by --body_prefix=A,B "
              "(else body1, body2, ...)");
DEFINE_string(origin_weights, "", "the body point the estimators track, P = a M1 + b M2 + c M3 as "
              "a,b,c: one weight per marker in the body's order, summing to 1 (the paper's P; default "
              "the layout's centroid); the truck model's kinematics hold at the rear axle");
DEFINE_string(model, "truck", "process model: truck (the paper's; needs u_throttle,u_steering in "
              "the input), unicycle (planar, control-free: x, y, yaw, v, w), "
              "constant_velocity_3d (spatial bodies: position, orientation, linear and angular "
              "velocity; white-noise acceleration) or constant_acceleration_3d (the same with "
              "linear and angular acceleration; white-noise jerk)");
DEFINE_double(rate_hz, 10.0, "tick rate, Hz (the paper's 10; 0 = every frame); the newest frame "
              "of each tick is used; --output=*.c3d defaults to 0 (every frame filled) unless "
              "given");
DEFINE_string(layout_from, "", "capture to calibrate the marker layout from (default: the input; "
              "frames where every body marker is seen, else frames where enough are); online: "
              "learned while running from the first frames (50 complete ones, or 0.5 s of frames "
              "where enough markers are seen; status 'calibrating' until then), then refined by the "
              "window; not with the truck model or --smooth. Live input with neither --layout_from "
              "nor --body_def calibrates online by default: the body's markers come from the stream "
              "(--body_prefix=NAME: the labels NAME:*, or --markers=A,B,C), the progress goes to "
              "stderr, and --save_body_def writes the layout once learned");
DEFINE_string(body_def, "", "FILE.json: the body's layout (name, marker labels, body-frame "
              "coordinates in m) instead of a calibration; for live input, tracking then starts at "
              "the first frame (docs/live_input.md)");
DEFINE_string(save_body_def, "", "FILE.json: write the body's layout (from any calibration, "
              "--layout_from=online included, once learned, or --body_def) there, for --body_def "
              "later; one body");
DEFINE_string(actuator_from, "", "truck: capture with controls to fit h, m, k, n from (default: "
              "the input's frames with >= 2 markers seen)");
DEFINE_string(actuator_hmkn, "", "truck: the actuator models as 'h,m,k,n' (v = h u_throttle + m "
              "m/s, w = k u_steering + n rad/s) instead of a fit");
DEFINE_int32(throttle_delay_ticks, 4, "truck: throttle transport delay, 10 Hz ticks");
DEFINE_int32(steering_delay_ticks, 2, "truck: steering transport delay, 10 Hz ticks");
DEFINE_double(marker_noise_m, 0.001, "marker noise, standard deviation per axis, m");
DEFINE_double(gate_chi2, 13.8, "ekf and window: gate, the squared Mahalanobis distance of a "
              "marker's innovation above which it is rejected (planar: 2 dof, default 13.8; "
              "spatial: 3 dof, default 16.27 unless given; docs/formulation.md, \"Gate\")");
DEFINE_bool(adapt_process_noise, false, "ekf and window: fit the process noise's level online on "
            "the estimator's own dead reckoning while markers are seen (its covariance then "
            "follows how well the model predicts this capture; "
            "mocap/estimation/dead_reckoning_level.h)");
DEFINE_bool(ekf_estimate_actuator, false, "--mode=ekf --model=truck: the actuator model (h, m, k, "
            "n) in the filter's state, with the window's prior and random walk, as the window "
            "estimates it (off: the paper's filter, the model fixed at its calibration; "
            "mocap/estimation/ekf.h)");
DEFINE_double(lost_timeout_s, 5.0, "status lost after this long without a fused marker, s");
DEFINE_bool(smooth, false, "offline: smooth the whole capture (the estimator run forward and over "
            "the time-reversed capture, fused frame by frame: docs/smoothing.md); uses frames after "
            "each one, one estimate per frame; not with --model=truck or live input");
DEFINE_string(serve, "", "serve a live view of the run in a browser at http://HOST:PORT/ "
              "(GET / the page, /events Server-Sent Events of every estimate, /stats the "
              "statistics so far): HOST:PORT, or PORT alone for 127.0.0.1:PORT (loopback; give "
              "0.0.0.0:PORT to let other machines watch); port 0 picks a free one (printed); off "
              "when empty. With a file input the file is replayed at --speed");
DEFINE_double(speed, 0.0, "file input: replay the capture at this multiple of its own rate (1: "
              "real time, 2: twice as fast), one tick after another over every body, so that "
              "--serve can be watched; 0: as fast as it goes (default; 1 with --serve); the "
              "estimates do not depend on it; refused for live input");
DEFINE_int32(threads, mocap::DefaultThreadCount(), "several bodies (offline): how many are "
             "estimated in parallel, >= 1 (default: the number of cores); the files are written in "
             "body order as with one thread");

namespace {

int Fail(int code, const std::string& message) {
  std::fprintf(stderr, "mocap_estimator: %s\n", message.c_str());
  return code;
}

bool FlagGiven(const char* name) { return !gflags::GetCommandLineFlagInfoOrDie(name).is_default; }

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "tracks rigid bodies through a capture and writes one estimate per tick and body\n"
      "  mocap_estimator --mode=ekf --input=CAPTURE.c3d|.csv --output=ESTIMATES.csv|-\n"
      "                  [--body_prefix=NAME[,NAME...] | --markers=A,B,C[/D,E,F...] | --bodies=all]\n"
      "                  [--model=truck|unicycle|constant_velocity_3d|constant_acceleration_3d]\n"
      "                  [--rate_hz=10]\n"
      "  mocap_estimator --input=CAPTURE.c3d --output=FILLED.c3d --model=constant_velocity_3d ...\n"
      "                  (gap-filled copy of the capture; one tick per frame unless --rate_hz)\n"
      "  mocap_estimator      (no arguments: the main job on the bundled data/truck_markers.csv)\n"
      "output columns: time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz, the pose covariance\n"
      "cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,cov_yawyaw (m^2, m*rad, rad^2), then per marker\n"
      "<label>_x_m,<label>_y_m,<label>_z_m,<label>_source (measured|predicted)\n"
      "several bodies (offline): each body has its own layout calibration and estimator; one CSV\n"
      "with the marker columns of every body, body after body; each row is one body's estimate\n"
      "(body column) with the other bodies' marker cells empty; per tick one row per body, in\n"
      "body order. Live input (udp://, natnet://, qtm://, -) tracks one body; natnet://SERVER:1510\n"
      "labels the markers SET:MARKER after Motive's marker sets; qtm://HOST:22223 takes QTM's\n"
      "own labels (GetParameters 3D), millimetres to metres (docs/live_input.md). With neither\n"
      "--body_def nor --layout_from, live input learns the layout online from the first frames of\n"
      "the body that --body_prefix or --markers names (status calibrating until then).\n"
      "gap-filled C3D (--output=*.c3d, C3D input): the selected bodies' missing samples get the\n"
      "estimated marker (residual word 0: computed, not measured) from the first initialised\n"
      "tick on; every other byte is copied unchanged. With --rate_hz > 0 only the newest frame\n"
      "of each tick is filled. The filled samples come from --mode=batch (the whole capture as\n"
      "one Ceres problem, one state per frame; docs/formulation_batch.md) unless --mode or\n"
      "--smooth (the two-filter smoother, docs/smoothing.md) is given.\n"
      "batch (--mode=batch, offline input only): one estimate per frame from every frame before\n"
      "and after it; long captures in chunks of --batch_chunk_s overlapping by --batch_overlap_s,\n"
      "progress (pass, chunk) on stderr; the pose covariance of each frame (the cov_* columns).\n"
      "live view (--serve=127.0.0.1:8080, then open http://127.0.0.1:8080/): the bodies in 3D with\n"
      "measured and predicted markers, axes, the 95% position ellipse and a trail, a panel per body\n"
      "(status, markers, tick-time histogram) and the frame counters; a file input is replayed at\n"
      "--speed (default 1 with --serve). README 'Live view in a browser'.\n"
      "many files (--input=A.c3d,B.c3d|FOLDER --output_dir=DIR [--jobs=N]): each capture gap-filled\n"
      "as above into DIR/<name>.c3d, one line per input in DIR/report.csv, the files and frames done\n"
      "on stderr; a file that fails is reported and skipped, and the exit status is then 1.\n"
      "exit status: 0 done, 1 input or output failed (with --output_dir: any file failed), 2 bad flags");
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-help") == 0) {
      gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_estimator.cc");
      return 0;
    }
  }
  const bool no_arguments = argc == 1;
  if (!mocap::AllFlagsKnown("mocap_estimator", argc, argv)) return mocap::kExitUsage;
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  if (argc > 1) return Fail(mocap::kExitUsage, std::string("unexpected argument '") + argv[1] + "' (see --help)");

  std::string error;
  mocap::TrackingJobOptions job;
  job.keep_estimates = false;  // the tool writes them out; a batch to C3D streams them
  mocap::EstimatorConfig& config = job.config;
  // A gap-filled C3D is filled by the batch smoother unless a mode (or --smooth) is asked for.
  const bool many_files = FlagGiven("output_dir");
  if (!many_files && mocap::IsManyFilesInput(FLAGS_input)) {
    return Fail(mocap::kExitUsage, "--input=" + FLAGS_input + " names several captures (a list or a folder): "
                                   "give --output_dir=DIR for their gap-filled copies");
  }
  if (!many_files && FlagGiven("jobs")) {
    return Fail(mocap::kExitUsage, "--jobs fills the files of --output_dir in parallel: give --output_dir "
                                   "(the bodies of one file: --threads)");
  }
  if (many_files && FLAGS_input.empty()) {
    return Fail(mocap::kExitUsage, "--output_dir needs --input=A.c3d,B.c3d or a folder (see --help)");
  }
  const bool to_c3d = mocap::IsC3dPath(FLAGS_output) || many_files;
  config.mode = to_c3d && !FlagGiven("mode") && !FLAGS_smooth ? "batch" : FLAGS_mode;
  const bool batch = config.mode == "batch";
  // The batch's Ceres solves reuse megabyte-sized arrays every iteration:
  // keep them in the heap (measured in bench/README.md, BM_BatchSmoothCapture).
  if (batch) mocap::KeepLargeAllocationsInHeap();
  // A gap-filled C3D fills every frame: one tick per frame unless --rate_hz is given.
  config.rate_hz = (to_c3d || FLAGS_smooth || batch) && !FlagGiven("rate_hz") ? 0.0 : FLAGS_rate_hz;
  config.batch.chunk_s = FLAGS_batch_chunk_s;
  config.batch.overlap_s = FLAGS_batch_overlap_s;
  config.batch.noise_passes = FLAGS_batch_noise_passes;
  config.batch.intensity_bandwidth_s = FLAGS_batch_intensity_bandwidth_s;
  if (!config.batch.IsValid(&error)) {
    return Fail(mocap::kExitUsage, error + " (--batch_chunk_s, --batch_overlap_s, --batch_noise_passes, "
                                           "--batch_intensity_bandwidth_s)");
  }
  if (FLAGS_smooth && config.rate_hz != 0.0) {
    return Fail(mocap::kExitUsage, "--smooth gives one estimate per frame: leave --rate_hz out (or 0)");
  }
  config.marker_noise_stddev_m = FLAGS_marker_noise_m;
  // --gate_chi2 and --lost_timeout_s reach every model (the factory copies them);
  // an unset gate keeps each estimator's own (2 dof planar, 3 dof spatial).
  if (FlagGiven("gate_chi2")) {
    if (config.mode == "batch") {
      return Fail(mocap::kExitUsage, "--gate_chi2 is the gate of --mode=ekf and --mode=window; "
                                     "the batch rejects markers by its robust loss");
    }
    config.gate_chi2 = FLAGS_gate_chi2;
  }
  config.lost_timeout_s = FLAGS_lost_timeout_s;
  if (FLAGS_lag_ticks < 0) {
    return Fail(mocap::kExitUsage, "--lag_ticks=" + std::to_string(FLAGS_lag_ticks) + ": must be >= 0");
  }
  if (FLAGS_lag_ticks > 0 && FLAGS_smooth) {
    return Fail(mocap::kExitUsage, "--lag_ticks and --smooth: the two-filter smoother already uses "
                                   "the whole capture; give one of them");
  }
  config.lag_ticks = FLAGS_lag_ticks;
  if (FLAGS_adapt_process_noise && config.mode == "batch") {
    return Fail(mocap::kExitUsage, "--adapt_process_noise is for --mode=ekf and --mode=window; the "
                                   "batch fits its motion prior's level itself "
                                   "(--batch_intensity_bandwidth_s)");
  }
  mocap::SetProcessNoiseLevelEnabled(FLAGS_adapt_process_noise, &config);
  if (FlagGiven("frames")) {
    bool newest_frame_only = false;
    if (!mocap::ParseFramesOption(FLAGS_frames, &newest_frame_only, &error)) {
      return Fail(mocap::kExitUsage, "--frames=" + FLAGS_frames + ": " + error);
    }
    if (config.mode == "batch") {
      return Fail(mocap::kExitUsage, "--frames and --mode=batch: the batch smoother has a state "
                                     "per frame; leave --frames out");
    }
    config.newest_frame_only = newest_frame_only;
  }
  // The window flags over each model family's own defaults (the planar ones
  // are the flags' defaults; spatial bodies keep theirs unless a flag is given).
  mocap::RobustLossType loss_type;
  if (!mocap::ParseRobustLossType(FLAGS_loss, &loss_type, &error)) {
    return Fail(mocap::kExitUsage, "--loss: " + error);
  }
  mocap::WindowSolve window_solve;
  if (!mocap::ParseWindowSolve(FLAGS_window_solve, &window_solve, &error)) {
    return Fail(mocap::kExitUsage, "--window_solve: " + error);
  }
  if ((FlagGiven("window_solve") || FlagGiven("active_ticks")) && config.mode != "window") {
    return Fail(mocap::kExitUsage, "--window_solve and --active_ticks apply to --mode=window only");
  }
  if (FlagGiven("active_ticks") && window_solve != mocap::WindowSolve::kIncremental) {
    return Fail(mocap::kExitUsage, "--active_ticks is the active part of --window_solve=incremental");
  }
  for (mocap::WindowOptions* window : {&config.window, &config.window_3d}) {
    window->window_solve = window_solve;
    window->active_ticks = FLAGS_active_ticks;  // (grown to hold --lag_ticks: ActiveTicks)
    if (FlagGiven("window")) window->window_ticks = FLAGS_window;
    if (FlagGiven("active_ticks") && FLAGS_active_ticks > window->window_ticks) {
      return Fail(mocap::kExitUsage, "--active_ticks must be at most the window (" +
                                         std::to_string(window->window_ticks) + " ticks), got " +
                                         std::to_string(FLAGS_active_ticks));
    }
    if (FlagGiven("max_solve_ms")) window->max_solve_ms = FLAGS_max_solve_ms;
    if (FlagGiven("max_iterations")) window->max_iterations = FLAGS_max_iterations;
    window->loss_scale_m = FLAGS_loss_scale_m;
    window->loss_type = loss_type;
  }
  config.batch.loss_scale_m = FLAGS_loss_scale_m;
  config.batch.loss_type = loss_type;
  if (config.mode != "ekf" && config.mode != "window" && !batch) {
    return Fail(mocap::kExitUsage, "--mode='" + FLAGS_mode + "': expected ekf, window or batch");
  }
  if (!mocap::SetModelByName(FLAGS_model, &config, &error)) {
    return Fail(mocap::kExitUsage, "--model: " + error);
  }
  if (FLAGS_ekf_estimate_actuator &&
      (config.mode != "ekf" || mocap::ModelName(config) != "truck")) {
    return Fail(mocap::kExitUsage, "--ekf_estimate_actuator is for --mode=ekf --model=truck (the "
                                   "only model with an actuator; the window estimates it always), "
                                   "got --mode=" + config.mode + " --model=" +
                                   mocap::ModelName(config));
  }
  config.ekf.estimate_model_params = FLAGS_ekf_estimate_actuator;
  if (!std::isfinite(FLAGS_rate_hz) || FLAGS_rate_hz < 0.0) {
    return Fail(mocap::kExitUsage, "--rate_hz=" + std::to_string(FLAGS_rate_hz) + ": must be >= 0 (0 = every frame)");
  }
  if (!(FLAGS_marker_noise_m > 0.0)) return Fail(mocap::kExitUsage, "--marker_noise_m must be > 0");
  if (!(FLAGS_gate_chi2 > 0.0)) return Fail(mocap::kExitUsage, "--gate_chi2 must be > 0");
  if (!(FLAGS_lost_timeout_s > 0.0)) return Fail(mocap::kExitUsage, "--lost_timeout_s must be > 0");
  if (FLAGS_throttle_delay_ticks < 0 || FLAGS_steering_delay_ticks < 0) {
    return Fail(mocap::kExitUsage, "--throttle_delay_ticks and --steering_delay_ticks must be >= 0");
  }
  job.input = FLAGS_input;
  job.actuator_from = FLAGS_actuator_from;
  if (job.input.empty()) {
    if (!no_arguments) return Fail(mocap::kExitUsage, "--input is required (see --help)");
    job.input = mocap::FindBundledDataset(argv[0], "truck_markers.csv");
    // The actuator models are fitted on the bundled calibration drive (varied
    // commands), as the paper fitted them once on separate data.
    job.actuator_from = mocap::FindBundledDataset(argv[0], "truck_calibration_markers.csv");
    if (job.input.empty() || job.actuator_from.empty()) {
      return Fail(mocap::kExitFailure, "no arguments: the bundled data/truck_markers.csv and "
                                       "data/truck_calibration_markers.csv were not found in ./data, "
                                       "../data or beside the executable; give --input");
    }
  }
  job.output = FLAGS_output;
  job.model_name = FLAGS_model;
  job.selection.body_prefix = FLAGS_body_prefix;
  job.selection.markers = FLAGS_markers;
  job.selection.bodies = FLAGS_bodies;
  job.selection.origin_weights = FLAGS_origin_weights;
  job.layout_from = FLAGS_layout_from;
  job.body_def = FLAGS_body_def;
  job.save_body_def = FLAGS_save_body_def;
  job.actuator_hmkn = FLAGS_actuator_hmkn;
  job.throttle_delay_ticks = FLAGS_throttle_delay_ticks;
  job.steering_delay_ticks = FLAGS_steering_delay_ticks;
  job.smooth = FLAGS_smooth;
  job.live_rate_hz = FLAGS_rate_hz;
  job.lost_after_s = FLAGS_lost_after_s;
  job.stats_every_s = FLAGS_stats_every_s;
  job.threads = FLAGS_threads;
  job.serve = !FLAGS_serve.empty();
  if (job.serve && !mocap::ParseServeAddress(FLAGS_serve, &job.view, &error)) {
    return Fail(mocap::kExitUsage, "--serve: " + error + " (expected HOST:PORT or PORT, e.g. 127.0.0.1:8080)");
  }
  // A file served to a browser is replayed at its own rate unless --speed says otherwise.
  job.speed = FlagGiven("speed") || !job.serve || mocap::IsLiveInput(job.input) ? FLAGS_speed : 1.0;
  if (many_files) {
    mocap::BatchFilesOptions batch;
    batch.input = FLAGS_input;
    batch.output_dir = FLAGS_output_dir;
    batch.jobs = FLAGS_jobs;
    // The files share the cores: the bodies of each file get its share unless --threads says.
    if (!FlagGiven("threads")) job.threads = std::max(1, mocap::DefaultThreadCount() / std::max(1, FLAGS_jobs));
    batch.job = job;
    batch.progress = stderr;
    batch.progress_in_place = ::isatty(::fileno(stderr)) != 0;
    const int status = mocap::RunBatchFiles(batch, /*result=*/nullptr, &error);
    return status == 0 ? 0 : Fail(status, error);
  }
  const int status = mocap::RunTrackingJob(job, /*result=*/nullptr, &error);
  return status == 0 ? 0 : Fail(status, error);
}
