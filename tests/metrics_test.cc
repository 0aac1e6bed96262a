#include "mocap/eval/metrics.h"

#include <cmath>

#include <gtest/gtest.h>

namespace mocap {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Issue 5's columns, with the column offline after the method (issue 15).
TEST(MetricsTest, CsvHeadersAreThoseOfIssue5) {
  EXPECT_STREQ(kPaperCaseCsvHeader,
               "case,method,offline,mean_err_x_m,mean_err_y_m,mean_err_yaw_rad,mean_abs_err_x_m,"
               "mean_abs_err_y_m,mean_abs_err_yaw_rad,rmse_pos_m,hidden_marker_rmse_m,"
               "p99_solve_us");
  EXPECT_STREQ(kGapProtocolCsvHeader,
               "file,body,hidden,gap_s,method,offline,n,hidden_marker_rmse_m,trial_rmse_mean_m,"
               "trial_rmse_ci95_m");
}

TEST(MetricsTest, PercentileNearestRankHandExamples) {
  // Wikipedia's nearest-rank examples.
  const std::vector<double> five = {15, 20, 35, 40, 50};
  EXPECT_EQ(PercentileNearestRank(five, 5), 15);
  EXPECT_EQ(PercentileNearestRank(five, 30), 20);
  EXPECT_EQ(PercentileNearestRank(five, 40), 20);
  EXPECT_EQ(PercentileNearestRank(five, 50), 35);
  EXPECT_EQ(PercentileNearestRank(five, 100), 50);
  EXPECT_EQ(PercentileNearestRank({3, 6, 7, 8, 8, 10, 13, 15, 16, 20}, 25), 7);
  EXPECT_EQ(PercentileNearestRank({20, 3, 16, 6, 7, 8, 15, 8, 10, 13}, 75), 15);  // unsorted
  // 100 values 1..100: p99 is the 99th value, not the maximum.
  std::vector<double> hundred;
  for (int i = 100; i >= 1; --i) hundred.push_back(i);
  EXPECT_EQ(PercentileNearestRank(hundred, 99), 99);
  EXPECT_EQ(PercentileNearestRank(hundred, 0), 1);
  EXPECT_TRUE(std::isnan(PercentileNearestRank({}, 99)));
}

TEST(MetricsTest, PaperCaseHandComputed) {
  PaperCaseAccumulator acc;
  // Errors (est - truth): (+1, -2, +0.1), (-3, +2, -0.3), yaw across the wrap.
  acc.AddPose(11.0, 18.0, 0.6, 10.0, 20.0, 0.5, /*all_markers_seen=*/true);
  acc.AddPose(7.0, 2.0, -0.1, 10.0, 0.0, 0.2, /*all_markers_seen=*/false);
  acc.AddPose(0.0, 0.0, kPi - 0.05, 0.0, 0.0, -kPi + 0.05, /*all_markers_seen=*/true);  // yaw error -0.1, not 2pi-0.1
  acc.AddHiddenMarker({1, 2, 2}, {0, 0, 0});   // |e| = 3
  acc.AddHiddenMarker({0, 4, 0}, {0, 0, 0});   // |e| = 4
  for (int i = 1; i <= 200; ++i) acc.AddSolveTime(i);
  const PaperCaseMetrics m = acc.Finish();
  EXPECT_NEAR(m.mean_err_x_m, (1.0 - 3.0 + 0.0) / 3.0, 1e-12);
  EXPECT_NEAR(m.mean_err_y_m, (-2.0 + 2.0 + 0.0) / 3.0, 1e-12);
  EXPECT_NEAR(m.mean_err_yaw_rad, (0.1 - 0.3 - 0.1) / 3.0, 1e-12);
  EXPECT_NEAR(m.mean_abs_err_x_m, 4.0 / 3.0, 1e-12);
  EXPECT_NEAR(m.mean_abs_err_y_m, 4.0 / 3.0, 1e-12);
  EXPECT_NEAR(m.mean_abs_err_yaw_rad, 0.5 / 3.0, 1e-12);
  EXPECT_NEAR(m.rmse_pos_m, std::sqrt((1 + 4 + 9 + 4 + 0) / 3.0), 1e-12);
  EXPECT_NEAR(m.hidden_marker_rmse_m, std::sqrt((9.0 + 16.0) / 2.0), 1e-12);
  // Only the first and third samples had every marker seen.
  EXPECT_NEAR(m.rmse_pos_seen_m, std::sqrt((1 + 4 + 0) / 2.0), 1e-12);
  EXPECT_EQ(m.p99_solve_us, 198);
  EXPECT_EQ(m.num_pose_samples, 3);
  EXPECT_EQ(m.num_hidden_samples, 2);
}

TEST(MetricsTest, EmptyAccumulatorGivesNaNAndCsvSaysNan) {
  const PaperCaseMetrics m = PaperCaseAccumulator().Finish();
  EXPECT_TRUE(std::isnan(m.mean_err_x_m));
  EXPECT_TRUE(std::isnan(m.hidden_marker_rmse_m));
  EXPECT_TRUE(std::isnan(m.rmse_pos_seen_m));
  EXPECT_TRUE(std::isnan(m.p99_solve_us));
  EXPECT_EQ(FormatPaperCaseCsvRow("1", "ekf", false, m),
            "1,ekf,0,nan,nan,nan,nan,nan,nan,nan,nan,nan");
}

TEST(MetricsTest, CsvRowsHaveTheHeaderColumns) {
  PaperCaseAccumulator acc;
  acc.AddPose(1.5, 0.0, 0.0, 1.0, 0.0, 0.0, /*all_markers_seen=*/true);
  acc.AddSolveTime(250.0);
  EXPECT_EQ(FormatPaperCaseCsvRow("4", "window", false, acc.Finish()),
            "4,window,0,0.5,0,0,0.5,0,0,0.5,nan,250");
  // An offline method: its plain name, offline = 1.
  EXPECT_EQ(FormatPaperCaseCsvRow("4", "spline", true, acc.Finish()),
            "4,spline,1,0.5,0,0,0.5,0,0,0.5,nan,250");
  GapResultRow row;
  row.file = "Vicon.c3d";
  row.body = "boite";
  row.hidden = 2;
  row.gap_s = 0.25;
  row.method = "spline";
  row.offline = true;
  row.n = 60;
  row.hidden_marker_rmse_m = 0.0014;
  row.trial_rmse_mean_m = 0.0012;
  row.trial_rmse_ci95_m = 0.0002;
  EXPECT_EQ(FormatGapCsvRow(row), "Vicon.c3d,boite,2,0.25,spline,1,60,0.0014,0.0012,0.0002");
  row.body = "L_HDF,L_HDB";
  EXPECT_EQ(FormatGapCsvRow(row),
            "Vicon.c3d,\"L_HDF,L_HDB\",2,0.25,spline,1,60,0.0014,0.0012,0.0002");
  row.method = "rigid";
  row.offline = false;
  EXPECT_EQ(FormatGapCsvRow(row),
            "Vicon.c3d,\"L_HDF,L_HDB\",2,0.25,rigid,0,60,0.0014,0.0012,0.0002");
  RmseAccumulator rmse;
  EXPECT_TRUE(std::isnan(rmse.Rmse()));
  rmse.Add({3, 0, 0}, {0, 0, 0});
  rmse.Add({0, 0, 0}, {0, 0, 1});
  EXPECT_NEAR(rmse.Rmse(), std::sqrt(5.0), 1e-12);
}

}  // namespace
}  // namespace mocap
