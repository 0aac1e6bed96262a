// Consistency of the estimators' reported pose covariance on the paper cases
// (mocap_evaluate --nees): the pose NEES of every tick,
//   nees = e^T P^-1 e,  e = (x - x_true, y - y_true, wrap(yaw - yaw_true)),
// P the estimate's 3x3 pose_covariance, over N seeds of each case. Per tick
// the ANEES is the average over the seeds; a consistent estimator's N * ANEES
// is chi-square with 3N dof, so its ANEES lies in the 95% band
// [chi2_3N(0.025), chi2_3N(0.975)] / N at 95% of the ticks. The ticks are split
// by the truth frame: every marker seen, or at least one hidden (case 4: all
// three; case 6: two). Each split also gets the mean NEES (each seed's mean
// over its ticks, then mean and 95% interval over the seeds).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "mocap/eval/metrics.h"
#include "mocap/eval/paper_cases.h"
#include "mocap/model/process_noise_fit.h"

namespace mocap {

// The p-quantile of the chi-square distribution with dof degrees of freedom
// (p in (0, 1), dof >= 1): bisection on the regularised lower incomplete gamma.
double ChiSquareQuantile(double p, int dof);

// The 95% band of the ANEES of num_runs runs of a dof-dimensional error:
// chi2_{dof * num_runs}(0.025, 0.975) / num_runs.
void AneesBand95(int dof, int num_runs, double* low, double* high);

struct NeesStudyOptions {
  std::vector<int> cases = {1, 4, 6};
  int seeds = 20;
  uint64_t first_seed = 1;  // seeds first_seed .. first_seed + seeds - 1
  // Estimator methods of the paper cases, optionally lagged ("ekf@5").
  std::vector<std::string> methods = {"ekf", "ekf_actuator", "window"};
  // Base options (calibration drive, estimator configuration); its seed is
  // replaced by each study seed.
  PaperCaseOptions paper;
  bool progress = false;  // per case and seed on stderr
  // true: the estimators run with the process noise fitted on the calibration
  // drive (calibration_fit below) instead of their own.
  bool use_fitted_process_noise = false;
  // true: both modes fit their process noise's level online on their own dead
  // reckoning (SetProcessNoiseLevelEnabled, dead_reckoning_level.h).
  bool adapt_process_noise = false;

  bool IsValid(std::string* error) const;
};

// One split (markers seen / hidden) of one case and method.
struct NeesSplit {
  int ticks = 0;            // ticks with a NEES in every seed
  double mean_anees = 0.0;  // mean over those ticks of the per-tick ANEES
  double fraction_in_band = 0.0;  // of those ticks, ANEES inside the 95% band
  MeanInterval mean_nees;   // per-seed mean NEES over the split, over the seeds
  double position_rmse_m = 0.0;  // RMSE of the position over the split's ticks and seeds
};

struct NeesStudyRow {
  int case_number = 0;
  std::string method;
  NeesSplit seen;    // every marker seen
  NeesSplit hidden;  // at least one marker hidden
  // Per tick (ticks with a NEES in every seed), for plots and tests.
  std::vector<double> time_s, anees;
  std::vector<bool> all_seen;
};

struct NeesStudyResult {
  int seeds = 0;
  bool fitted_process_noise = false;
  bool adapt_process_noise = false;
  // On the calibration drive (process_noise_fit.h): the dead-reckoning NEES
  // per horizon of the estimators' process noise, and the fitted intensities.
  ProcessNoiseFitResult calibration_model, calibration_fit;
  std::vector<double> calibration_horizons_s;
  double band_low = 0.0, band_high = 0.0;  // ANEES band of `seeds` runs, 3 dof
  std::vector<NeesStudyRow> rows;          // per case, per method
};

// Fits the actuator model on the calibration drive of options.paper, then runs
// every case x seed x method.
bool RunNeesStudy(const NeesStudyOptions& options, NeesStudyResult* result, std::string* error);

// The table: per case and method, seen and hidden: ticks, mean ANEES, the
// fraction of ticks in the band, the mean NEES +- its 95% interval.
void PrintNeesStudy(const NeesStudyResult& result, std::FILE* out);

// mocap_evaluate --nees: cases "paper" (1..7), a comma list or empty (the
// default 1,4,6); methods a comma list or empty (ekf, window); the window
// bounded by its iterations, not by wall time (as every offline evaluation).
// Runs the study and prints the table; false with *error on a bad request.
// noise: "model" (the estimators' own process noise) or "fitted".
bool RunNeesStudyFlags(const std::string& noise, const std::string& cases,
                       const std::string& methods, uint64_t first_seed, int seeds, bool progress,
                       std::FILE* out, std::string* error);

}  // namespace mocap
