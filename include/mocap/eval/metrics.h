// Accuracy metrics of mocap_evaluate (issue 5): the paper-case table (per case
// and method: mean and mean absolute error of x, y and yaw, position RMSE,
// hidden-marker RMSE, p99 solve time) and the rows of the real-capture gap
// protocol, with their CSV headers.
//
// Conventions: an error is estimate - truth; the yaw error is wrapped to
// (-pi, pi]. A mean or RMSE over no samples is NaN (printed "nan").
// Percentiles use the nearest-rank definition: the p-th percentile of n sorted
// values v[1..n] is v[ceil(p/100 * n)] (1-based; p = 0 gives v[1]).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace mocap {

// CSV rows name a method by its plain name (`spline`, as --methods takes it) and
// give in the column `offline` 1 when the method uses frames after the one it
// fills (spline, the smoothers, batch), else 0; the tables write "spline (offline)".
// Header of `mocap_evaluate --cases=paper --format=csv`.
inline constexpr const char kPaperCaseCsvHeader[] =
    "case,method,offline,mean_err_x_m,mean_err_y_m,mean_err_yaw_rad,mean_abs_err_x_m,"
    "mean_abs_err_y_m,mean_abs_err_yaw_rad,rmse_pos_m,hidden_marker_rmse_m,p99_solve_us";
// Header of `mocap_evaluate --input=FILE --format=csv`.
inline constexpr const char kGapProtocolCsvHeader[] =
    "file,body,hidden,gap_s,method,offline,n,hidden_marker_rmse_m,trial_rmse_mean_m,"
    "trial_rmse_ci95_m";

// Nearest-rank percentile (see above) of the values, p in [0, 100]; NaN when empty.
double PercentileNearestRank(std::vector<double> values, double percentile);

// The mean of independent samples (one per seed) with the half-width of its
// two-sided 95% confidence interval, Student's t with n - 1 degrees of
// freedom times the standard error (NaN half-width for n < 2; NaN samples
// are left out). Two means whose intervals overlap are reported as a tie.
struct MeanInterval {
  double mean = 0.0;
  double half_width_95 = 0.0;
  int n = 0;
};
MeanInterval MeanWithInterval95(const std::vector<double>& samples);

struct PaperCaseMetrics {
  double mean_err_x_m = 0.0;
  double mean_err_y_m = 0.0;
  double mean_err_yaw_rad = 0.0;
  double mean_abs_err_x_m = 0.0;
  double mean_abs_err_y_m = 0.0;
  double mean_abs_err_yaw_rad = 0.0;
  double rmse_pos_m = 0.0;             // sqrt(mean(ex^2 + ey^2)) over the pose samples
  double hidden_marker_rmse_m = 0.0;   // sqrt(mean |marker error|^2) over the hidden samples
  // rmse_pos_m over the ticks where every marker is seen (NaN when none).
  double rmse_pos_seen_m = 0.0;
  double p99_solve_us = 0.0;
  int num_pose_samples = 0;
  int num_hidden_samples = 0;
  int num_solve_times = 0;
};

// Collects one (case, method) run tick by tick.
class PaperCaseAccumulator {
 public:
  // One tick's planar pose: estimate and truth (yaw error wrapped);
  // all_markers_seen: every marker of the body was seen in the tick's frame
  // (the sample then also counts in rmse_pos_seen_m).
  void AddPose(double est_x_m, double est_y_m, double est_yaw_rad, double true_x_m,
               double true_y_m, double true_yaw_rad, bool all_markers_seen);
  // One hidden marker sample: its estimated and true position (planar bodies: z = 0).
  void AddHiddenMarker(const Eigen::Vector3d& est_world_m, const Eigen::Vector3d& true_world_m);
  void AddSolveTime(double solve_us);
  PaperCaseMetrics Finish() const;

 private:
  double sum_x_ = 0.0, sum_y_ = 0.0, sum_yaw_ = 0.0;
  double sum_abs_x_ = 0.0, sum_abs_y_ = 0.0, sum_abs_yaw_ = 0.0;
  double sum_sq_pos_ = 0.0;
  int num_pose_ = 0;
  double sum_sq_pos_seen_ = 0.0;
  int num_pose_seen_ = 0;
  double sum_sq_hidden_ = 0.0;
  int num_hidden_ = 0;
  std::vector<double> solve_us_;
};

// "case,method,offline,..." row for kPaperCaseCsvHeader (no newline). Numbers
// with up to 9 significant digits; NaN as "nan"; offline as 1 or 0.
std::string FormatPaperCaseCsvRow(const std::string& case_name, const std::string& method,
                                  bool offline, const PaperCaseMetrics& metrics);

// One row of the real-capture gap protocol.
struct GapResultRow {
  std::string file;
  std::string body;
  int hidden = 0;       // markers hidden
  double gap_s = 0.0;   // nominal gap length
  std::string method;   // the plain name ("spline")
  bool offline = false; // the method uses frames after the gap
  int n = 0;            // trials (drawn gap windows)
  double hidden_marker_rmse_m = 0.0;  // over all hidden samples of all trials
  // Hidden samples the method left unfilled (not finite); they are excluded
  // from the RMSE and reported here so that a method cannot hide them.
  int unfilled_samples = 0;
  // The RMSE of each trial on its own: their mean and the half-width of its
  // normal 95 % interval (1.96 s / sqrt(n), s the sample standard deviation
  // over the trials; 0 with one trial), m.
  double trial_rmse_mean_m = 0.0;
  double trial_rmse_ci95_m = 0.0;
};

// Row for kGapProtocolCsvHeader (no newline). Fields containing a comma or a
// quote are quoted as in RFC 4180.
std::string FormatGapCsvRow(const GapResultRow& row);

// Accumulates squared errors for an RMSE.
class RmseAccumulator {
 public:
  void Add(const Eigen::Vector3d& est, const Eigen::Vector3d& truth) {
    sum_sq_ += (est - truth).squaredNorm();
    ++count_;
  }
  void AddSquared(double squared_error, int count) {
    sum_sq_ += squared_error;
    count_ += count;
  }
  int count() const { return count_; }
  double sum_sq() const { return sum_sq_; }
  double Rmse() const;  // NaN when empty

 private:
  double sum_sq_ = 0.0;
  int count_ = 0;
};

}  // namespace mocap
