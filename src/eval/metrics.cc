#include "mocap/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <glog/logging.h>

#include "mocap/model/planar_kinematics.h"

namespace mocap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double MeanOrNaN(double sum, int count) { return count > 0 ? sum / count : kNaN; }

std::string FormatNumber(double value) {
  if (std::isnan(value)) return "nan";
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  return quoted + "\"";
}

}  // namespace

double PercentileNearestRank(std::vector<double> values, double percentile) {
  CHECK(percentile >= 0.0 && percentile <= 100.0) << percentile;
  if (values.empty()) return kNaN;
  std::sort(values.begin(), values.end());
  const double n = static_cast<double>(values.size());
  // Tiny slack so that e.g. 99% of 100 values is rank 99, not 100 by rounding.
  int rank = static_cast<int>(std::ceil(percentile / 100.0 * n - 1e-9));
  rank = std::clamp(rank, 1, static_cast<int>(values.size()));
  return values[rank - 1];
}

void PaperCaseAccumulator::AddPose(double est_x_m, double est_y_m, double est_yaw_rad,
                                   double true_x_m, double true_y_m, double true_yaw_rad,
                                   bool all_markers_seen) {
  const double ex = est_x_m - true_x_m;
  const double ey = est_y_m - true_y_m;
  const double eyaw = WrapAngleRad(est_yaw_rad - true_yaw_rad);
  sum_x_ += ex;
  sum_y_ += ey;
  sum_yaw_ += eyaw;
  sum_abs_x_ += std::abs(ex);
  sum_abs_y_ += std::abs(ey);
  sum_abs_yaw_ += std::abs(eyaw);
  sum_sq_pos_ += ex * ex + ey * ey;
  ++num_pose_;
  if (all_markers_seen) {
    sum_sq_pos_seen_ += ex * ex + ey * ey;
    ++num_pose_seen_;
  }
}

void PaperCaseAccumulator::AddHiddenMarker(const Eigen::Vector3d& est_world_m,
                                           const Eigen::Vector3d& true_world_m) {
  sum_sq_hidden_ += (est_world_m - true_world_m).squaredNorm();
  ++num_hidden_;
}

void PaperCaseAccumulator::AddSolveTime(double solve_us) { solve_us_.push_back(solve_us); }

PaperCaseMetrics PaperCaseAccumulator::Finish() const {
  PaperCaseMetrics m;
  m.mean_err_x_m = MeanOrNaN(sum_x_, num_pose_);
  m.mean_err_y_m = MeanOrNaN(sum_y_, num_pose_);
  m.mean_err_yaw_rad = MeanOrNaN(sum_yaw_, num_pose_);
  m.mean_abs_err_x_m = MeanOrNaN(sum_abs_x_, num_pose_);
  m.mean_abs_err_y_m = MeanOrNaN(sum_abs_y_, num_pose_);
  m.mean_abs_err_yaw_rad = MeanOrNaN(sum_abs_yaw_, num_pose_);
  m.rmse_pos_m = std::sqrt(MeanOrNaN(sum_sq_pos_, num_pose_));
  m.hidden_marker_rmse_m = std::sqrt(MeanOrNaN(sum_sq_hidden_, num_hidden_));
  m.rmse_pos_seen_m = std::sqrt(MeanOrNaN(sum_sq_pos_seen_, num_pose_seen_));
  m.p99_solve_us = PercentileNearestRank(solve_us_, 99.0);
  m.num_pose_samples = num_pose_;
  m.num_hidden_samples = num_hidden_;
  m.num_solve_times = static_cast<int>(solve_us_.size());
  return m;
}

std::string FormatPaperCaseCsvRow(const std::string& case_name, const std::string& method,
                                  bool offline, const PaperCaseMetrics& m) {
  std::ostringstream out;
  out << CsvField(case_name) << ',' << CsvField(method) << ',' << (offline ? 1 : 0);
  for (double value : {m.mean_err_x_m, m.mean_err_y_m, m.mean_err_yaw_rad, m.mean_abs_err_x_m,
                       m.mean_abs_err_y_m, m.mean_abs_err_yaw_rad, m.rmse_pos_m,
                       m.hidden_marker_rmse_m, m.p99_solve_us}) {
    out << ',' << FormatNumber(value);
  }
  return out.str();
}

std::string FormatGapCsvRow(const GapResultRow& row) {
  std::ostringstream out;
  out << CsvField(row.file) << ',' << CsvField(row.body) << ',' << row.hidden << ','
      << FormatNumber(row.gap_s) << ',' << CsvField(row.method) << ',' << (row.offline ? 1 : 0)
      << ',' << row.n << ','
      << FormatNumber(row.hidden_marker_rmse_m) << ',' << FormatNumber(row.trial_rmse_mean_m) << ','
      << FormatNumber(row.trial_rmse_ci95_m);
  return out.str();
}

double RmseAccumulator::Rmse() const {
  return count_ > 0 ? std::sqrt(sum_sq_ / count_) : kNaN;
}

MeanInterval MeanWithInterval95(const std::vector<double>& samples) {
  // t_{0.975, dof} for dof = 1..30; beyond, the normal quantile is within 2%.
  static const double kT975[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                                 2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                                 2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  MeanInterval result;
  double sum = 0.0;
  for (double v : samples) {
    if (!std::isfinite(v)) continue;
    sum += v;
    ++result.n;
  }
  if (result.n == 0) {
    result.mean = std::numeric_limits<double>::quiet_NaN();
    result.half_width_95 = result.mean;
    return result;
  }
  result.mean = sum / result.n;
  if (result.n < 2) {
    result.half_width_95 = std::numeric_limits<double>::quiet_NaN();
    return result;
  }
  double sq = 0.0;
  for (double v : samples) {
    if (std::isfinite(v)) sq += (v - result.mean) * (v - result.mean);
  }
  const int dof = result.n - 1;
  const double t = dof <= 30 ? kT975[dof - 1] : 1.960;
  result.half_width_95 = t * std::sqrt(sq / dof / result.n);
  return result;
}

}  // namespace mocap
