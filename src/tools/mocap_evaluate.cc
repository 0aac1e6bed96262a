// mocap_evaluate: compares the estimators with the reference fill methods on
// occlusion cases, as tables, CSV and SVG figures.
//
//   mocap_evaluate --cases=paper [--methods=...] [--format=table|csv] [--plots=DIR]
//   mocap_evaluate --input=FILE --body_prefix=NAME|--markers=A,B,C [--methods=...]
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "flag_check.h"
#include "mocap/eval/evaluation_report.h"
#include "mocap/eval/fault_study.h"
#include "mocap/eval/nees_study.h"

DEFINE_string(cases, "", "simulated truck cases: 'paper' (the seven cases of the paper's Table "
              "IV) or a comma-separated list of case numbers 1..7");
DEFINE_string(input, "", "real capture (.c3d or marker .csv) for the gap protocol of "
              "REFERENCE.md; needs --body_prefix or --markers");
DEFINE_string(body_prefix, "", "body selection: the markers labelled NAME:*");
DEFINE_string(markers, "", "body selection: comma-separated marker labels");
DEFINE_string(methods, "", "comma-separated methods (default: all for --cases; the references "
              "plus ekf, window, ekf_smoothed, window_smoothed and batch for --input). Known: ekf, "
              "ekf_actuator (--cases and --nees: the EKF with the truck's actuator model in its "
              "state, as the window has it), window, window_full (--window_solve=full), window_no_distance, window_no_prior (a "
              "full window), window_no_robust, hold, cv, rigid, spline (offline); --input only: "
              "ekf_smoothed, window_smoothed, batch (offline)");
DEFINE_string(format, "table", "output: table (aligned text) or csv (the method's plain name and a "
              "column offline, 1 or 0)");
DEFINE_string(plots, "", "folder to write SVG figures to (created if absent)");
DEFINE_uint64(seed, 1, "seed of the simulated drives and of the random gap draw");
DEFINE_string(path, "circle", "simulated drive: circle (the paper's), figure8 or random");
DEFINE_string(model, "", "process model for --input: unicycle (planar ground vehicles), "
              "constant_velocity_3d (spatial bodies; default for --input) or "
              "constant_acceleration_3d (spatial, white-noise jerk)");
DEFINE_string(gaps_s, "0.25,0.5,1,2", "--input: gap lengths, s");
DEFINE_int32(max_trials, 60, "--input: gap windows drawn per (hidden count, gap length)");
DEFINE_double(history_s, 2.0, "--input: seconds of capture before each gap given to every "
              "method when estimators are compared (bounds their run time)");
DEFINE_int32(window, 0, "window: length, ticks (0: the default, 20)");
DEFINE_string(window_solve, "", "window: full or incremental solving (--mode=window's "
              "--window_solve) for the methods named window; window_full is always "
              "full (default: incremental)");
DEFINE_int32(active_ticks, 0, "incremental window: ticks kept in the problem (0: the default, "
             "10; grown to the lag + 1, at most the window)");
DEFINE_double(max_solve_ms, 0.0, "window: tick budget, ms (0: 1000 ms, so that offline results "
              "do not depend on the machine's load; the iterations bound each tick)");
DEFINE_int32(max_iterations, 0, "window: iterations per tick (0: the mode's default)");
DEFINE_bool(adapt_process_noise, false, "ekf and window: the process noise's level fitted online "
            "on each estimator's own dead reckoning (mocap/estimation/dead_reckoning_level.h); "
            "--nees=adaptive does the same for the NEES study");
DEFINE_double(batch_intensity_bandwidth_s, -1.0, "batch: the motion prior's local level, the "
              "standard deviation of its likelihood's kernel in time, s (0: one level per capture; < 0: "
              "the default of mocap_estimator --batch_intensity_bandwidth_s)");
DEFINE_string(frames, "", "--cases: frames of a tick both estimators use: all or newest "
              "(default: each estimator's: the newest, every frame for the spatial ekf); with "
              "--lags, the frames study of RESULTS.md");
DEFINE_string(lags, "", "lag study: comma-separated lags in ticks (for example 0,1,2,5,10,20): both "
              "estimators' lagged estimates (--lag_ticks) at each lag, instead of --methods; on "
              "--input a tick is a frame and each trial gets as many frames after its window as "
              "the longest lag");
DEFINE_int32(seeds, 1, "--cases: drives per case (seeds --seed .. --seed + N - 1); above 1 every "
             "cell of the paper table (and of --lags) is the mean and 95% interval over the drives, "
             "and the table ends with the best method per case and the methods tied with it; --faults: "
             "the simulated drives; --nees: the drives per case, default 20");
DEFINE_string(truth, "model", "--cases: the simulated truck: model (as the estimators assume it) or "
              "unlike (transport delays 0.37 s and 0.23 s instead of whole ticks, marker noise 1.5 mm "
              "while the estimators assume 1 mm, the marker centroid 3 cm ahead of and 1 cm left of "
              "the rear axle)");
DEFINE_string(origin_weights, "", "--cases: the estimators' body point P = a M1 + b M2 + c M3 as "
              "a,b,c (summing to 1; default the marker centroid, 1/3 each); scored against the truth "
              "of that point");
DEFINE_string(nees, "", "model, fitted or adaptive: pose NEES study (mocap/eval/nees_study.h): ekf, ekf_actuator and window (or --methods, "
            "lags as ekf@5) on --cases (paper: 1..7; default 1,4,6) over --seeds drives (default 20 "
            "with --nees) from --seed: ANEES, fraction of ticks in the chi-square 95% band, mean NEES; "
              "the estimators with their own process noise (model), with the one fitted on the "
              "calibration drive (fitted), or with its level fitted online on each estimator's own "
              "dead reckoning (adaptive, --adapt_process_noise)");
DEFINE_bool(quiet, false, "no progress on stderr");
DEFINE_string(faults, "", "fault study (src/eval/fault_study.h): comma-separated faults among "
              "swap, ghost, jump, reacquire, injected at seeded random times into the simulated "
              "paper drive (--seeds drives) or into --input's body; per fault and method (default "
              "ekf, window, ekf@10, window@10) the marker and position error against the "
              "unfaulted run during and after the fault, the recovery time and the rejected "
              "markers");
DEFINE_int32(fault_trials, 6, "--faults: faults of each kind per drive or capture");

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "compares methods of predicting hidden markers on occlusion cases.\n\n"
      "  mocap_evaluate --cases=paper [--format=csv] [--plots=DIR]\n"
      "      the seven cases of the paper's Table IV on the simulated truck (seeded): per case\n"
      "      and method the mean error and mean absolute error of x, y and yaw, position RMSE,\n"
      "      hidden-marker RMSE and the p99 per-tick solve time. The actuator models are fitted\n"
      "      once on a separate calibration drive, as the paper did.\n"
      "  mocap_evaluate --input=FILE --body_prefix=NAME|--markers=A,B,C [--format=csv]\n"
      "      the protocol of ../shared/data/REFERENCE.md on a real capture: for k = 1..n hidden\n"
      "      markers and gaps of 0.25, 0.5, 1 and 2 s, gap windows where the body moves faster\n"
      "      than 0.2 m/s and k markers are seen throughout (so the truth is known) are drawn at\n"
      "      random (seeded), k markers are hidden over the gap, the others keep their natural\n"
      "      gaps; the hidden-marker RMSE over all hidden samples is reported.\n"
      "  mocap_evaluate --cases=paper --lags=0,1,2,5,10,20 --seeds=10 [--plots=DIR]\n"
      "      accuracy against lag: position and hidden-marker RMSE of ekf and window at each\n"
      "      lag (mean and 95% interval over the seeds; figures lag_*_rmse.svg).\n"
      "  mocap_evaluate --cases=paper --seeds=20 [--truth=unlike] [--methods=ekf,window]\n"
      "      the paper table over 20 drives per case, each cell mean +- 95% interval; with\n"
      "      --truth=unlike on a truck that differs from the estimators' model.\n"
      "  mocap_evaluate --faults=swap,ghost,jump,reacquire [--seeds=3] [--fault_trials=6]\n"
      "  mocap_evaluate --faults=... --input=FILE --body_prefix=NAME|--markers=A,B,C\n"
      "      marker faults injected at seeded random times (src/eval/fault_study.h): per fault\n"
      "      and method the error against the method's unfaulted run during the fault and in\n"
      "      the 0.5 s after it, the ticks to recover and the markers rejected.\n"
      "spline uses frames after the gap (offline) and is marked so in every table, as are\n"
      "ekf_smoothed and window_smoothed: the estimator run forward and over the time-reversed\n"
      "capture, fused frame by frame (two-filter smoother), given the same frames as spline,\n"
      "and batch: the whole capture as one Ceres problem (docs/formulation_batch.md). The CSV\n"
      "names each method plainly (spline) and gives the column offline, 1 or 0.");
  gflags::SetVersionString("0.1.0");
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-help") == 0) {
      gflags::ShowUsageWithFlagsRestrict(argv[0], "mocap_evaluate.cc");
      return 0;
    }
  }
  if (!mocap::AllFlagsKnown("mocap_evaluate", argc, argv)) return 2;
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  if (argc > 1) {
    std::fprintf(stderr, "mocap_evaluate: unexpected argument '%s' (see --help)\n", argv[1]);
    return 2;
  }
  if (!FLAGS_faults.empty() && !FLAGS_nees.empty()) {
    std::fprintf(stderr, "mocap_evaluate: --faults and --nees are two studies: give one of them\n");
    return 2;
  }
  if ((!FLAGS_faults.empty() || !FLAGS_nees.empty()) &&
      (FLAGS_truth != "model" || !FLAGS_origin_weights.empty())) {
    std::fprintf(stderr, "mocap_evaluate: --truth and --origin_weights are options of the paper table "
                         "(--cases), not of --faults or --nees (their drives use the model's truck)\n");
    return 2;
  }
  if ((!FLAGS_faults.empty() || !FLAGS_nees.empty()) &&
      (!FLAGS_window_solve.empty() || FLAGS_active_ticks != 0)) {
    std::fprintf(stderr, "mocap_evaluate: --window_solve and --active_ticks are options of the paper "
                         "table and the real-capture protocol; the NEES study takes "
                         "--methods=window_full\n");
    return 2;
  }
  if (!FLAGS_faults.empty() && FLAGS_adapt_process_noise) {
    std::fprintf(stderr, "mocap_evaluate: --adapt_process_noise is an option of the paper table, "
                         "the real-capture protocol and (as --nees=adaptive) the NEES study, not "
                         "of --faults\n");
    return 2;
  }
  if (!FLAGS_faults.empty()) {
    mocap::FaultStudyRequest faults;
    faults.faults = FLAGS_faults;
    faults.input = FLAGS_input;
    faults.body_prefix = FLAGS_body_prefix;
    faults.markers = FLAGS_markers;
    faults.model = FLAGS_model;
    faults.methods = FLAGS_methods;
    faults.seed = FLAGS_seed;
    faults.seeds = FLAGS_seeds;
    faults.trials = FLAGS_fault_trials;
    faults.progress = !FLAGS_quiet;
    std::string error;
    int exit_code = 0;
    if (!mocap::RunFaultStudyRequest(faults, stdout, &exit_code, &error)) {
      std::fprintf(stderr, "mocap_evaluate: %s\n", error.c_str());
    }
    return exit_code;
  }
  if (!FLAGS_nees.empty()) {
    std::string error;
    if (FLAGS_adapt_process_noise) {
      std::fprintf(stderr, "mocap_evaluate: --nees: give --nees=adaptive for the study with the "
                           "level fitted online, not --adapt_process_noise\n");
      return 2;
    }
    const bool seeds_default = gflags::GetCommandLineFlagInfoOrDie("seeds").is_default;
    if (!mocap::RunNeesStudyFlags(FLAGS_nees, FLAGS_cases, FLAGS_methods, FLAGS_seed,
                                  seeds_default ? 20 : FLAGS_seeds, !FLAGS_quiet, stdout,
                                  &error)) {
      std::fprintf(stderr, "mocap_evaluate: --nees: %s\n", error.c_str());
      return 2;
    }
    return 0;
  }
  mocap::EvaluationRequest request;
  request.cases = FLAGS_cases;
  request.input = FLAGS_input;
  request.body_prefix = FLAGS_body_prefix;
  request.markers = FLAGS_markers;
  request.methods = FLAGS_methods;
  request.format = FLAGS_format;
  request.plots_dir = FLAGS_plots;
  request.seed = FLAGS_seed;
  request.path = FLAGS_path;
  request.model = FLAGS_model;
  request.gaps_s = FLAGS_gaps_s;
  request.max_trials = FLAGS_max_trials;
  request.history_s = FLAGS_history_s;
  request.window_ticks = FLAGS_window;
  request.window_solve = FLAGS_window_solve;
  request.active_ticks = FLAGS_active_ticks;
  request.max_solve_ms = FLAGS_max_solve_ms;
  request.max_iterations = FLAGS_max_iterations;
  request.batch_intensity_bandwidth_s = FLAGS_batch_intensity_bandwidth_s;
  request.adapt_process_noise = FLAGS_adapt_process_noise;
  request.frames = FLAGS_frames;
  request.lags = FLAGS_lags;
  request.seeds = FLAGS_seeds;
  request.truth = FLAGS_truth;
  request.origin_weights = FLAGS_origin_weights;
  request.progress = !FLAGS_quiet;
  std::string error;
  int exit_code = 0;
  if (!mocap::RunEvaluation(request, stdout, &exit_code, &error)) {
    std::fprintf(stderr, "mocap_evaluate: %s\n", error.c_str());
  }
  return exit_code;
}
