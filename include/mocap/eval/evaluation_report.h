// The work of mocap_evaluate, as a library call: parse the request, run the
// paper cases or the real-capture gap protocol, print the table or CSV and
// write the figures.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>

namespace mocap {

struct PaperSeedRuns;  // paper_cases.h
struct EstimatorConfig;  // estimator_factory.h
struct RigidBodyCalibrationOptions;  // rigid_body.h

struct EvaluationRequest {
  std::string cases;        // "paper" or "1,2,5"; empty: real capture
  std::string input;        // real capture
  std::string body_prefix;
  std::string markers;
  std::string methods;      // comma list; empty: the default set
  std::string format = "table";  // table | csv
  std::string plots_dir;    // empty: no figures
  uint64_t seed = 1;
  std::string path = "circle";
  std::string model;        // --input: unicycle | constant_velocity_3d (default) | constant_acceleration_3d
  std::string gaps_s = "0.25,0.5,1,2";
  int max_trials = 60;
  double history_s = 2.0;
  // Window settings; 0 keeps each mode's default (planar and spatial differ).
  int window_ticks = 0;
  // The window's solve (--window_solve: "full", "incremental"; empty: the
  // default, incremental) for the methods named window, and the active part
  // of the incremental ones (--active_ticks; 0: the default). window_full is
  // always full.
  std::string window_solve;
  int active_ticks = 0;
  double max_solve_ms = 0.0;
  int max_iterations = 0;
  // Both modes' process noise level fitted online (--adapt_process_noise,
  // SetProcessNoiseLevelEnabled).
  bool adapt_process_noise = false;
  // batch: BatchOptions::intensity_bandwidth_s (< 0: the library's default).
  double batch_intensity_bandwidth_s = -1.0;
  // Frames of a tick both estimators use (--frames): "all", "newest", or
  // empty for each estimator's default (estimator_factory.h).
  std::string frames;
  // Lag study (--lags=0,1,2,5,10,20): the estimators' lagged estimates
  // (--lag_ticks) at each lag instead of the methods; with --cases over
  // `seeds` drives (seeds seed .. seed + seeds - 1, mean and 95% interval).
  std::string lags;
  // --cases: drives per case (seeds seed .. seed + seeds - 1); above 1 the paper
  // table gives each cell as the mean and 95% interval over the drives.
  int seeds = 1;
  // --cases: the simulated truck: "model" (or empty; as the estimators assume
  // it) or "unlike" (TruthUnlikeTheModel() of paper_cases.h).
  std::string truth;
  // --cases: the estimators' body point P = a M1 + b M2 + c M3 as "a,b,c"
  // (ParseOriginWeights; empty: the centroid).
  std::string origin_weights;
  bool progress = true;     // progress on stderr
};

// Runs the request, printing results to `out`. On failure returns false with
// *error; *exit_code is 2 for a bad request (flags), 1 for a failure of the run.
bool RunEvaluation(const EvaluationRequest& request, std::FILE* out, int* exit_code,
                   std::string* error);

// The paper table over many drives (--seeds above 1) as "table" (fixed-width
// columns, each as wide as its widest cell) or "csv": each cell the mean and
// 95% interval over the drives, then per case the lowest RMSE_pos and
// hidden_RMSE and the methods tied with it.
void PrintPaperSeedTable(const PaperSeedRuns& runs, const std::string& format, std::FILE* out);

// The real-capture protocol's --model (unicycle or a spatial model; the truck
// needs controls a capture does not have) on config, and the layout
// calibration it needs (planar or not); false with *error naming --model.
bool SetRealCaptureModel(const std::string& model, EstimatorConfig* config,
                         RigidBodyCalibrationOptions* calibration, std::string* error);

}  // namespace mocap
