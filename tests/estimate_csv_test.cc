#include "mocap/io/estimate_csv.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

namespace mocap {
namespace {

Estimate MakeEstimate(double time_s) {
  Estimate e;
  e.time_s = time_s;
  e.status = EstimateStatus::kTracking;
  e.position_world_m = Eigen::Vector3d(1.25, -0.5, 0.0);
  e.yaw_rad = 0.75;
  e.q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(0.75, Eigen::Vector3d::UnitZ()));
  e.solve_us = 12.5;
  e.pose_covariance = Eigen::Matrix3d::Identity() * 1e-6;
  e.pose_covariance(0, 2) = e.pose_covariance(2, 0) = 2e-7;
  e.covariance_valid = true;
  e.marker_world_m = {Eigen::Vector3d(1.0, 2.0, 0.0), Eigen::Vector3d(3.0, 4.0, 0.0)};
  e.marker_source = {MarkerSource::kMeasured, MarkerSource::kPredicted};
  return e;
}

TEST(EstimateCsvTest, HeaderAndRowsRoundTrip) {
  const std::string path = ::testing::TempDir() + "/estimates.csv";
  EstimateCsvWriter writer;
  std::string error;
  ASSERT_TRUE(writer.Open(path, "truck", "ekf", {"truck:M1", "truck:M2"}, &error)) << error;
  ASSERT_TRUE(writer.Write(MakeEstimate(0.1), &error)) << error;
  Estimate no_covariance = MakeEstimate(0.2);
  no_covariance.covariance_valid = false;
  no_covariance.status = EstimateStatus::kUninitialized;
  ASSERT_TRUE(writer.Write(no_covariance, &error)) << error;
  ASSERT_TRUE(writer.Close(&error)) << error;

  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header,
            "time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz,cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,"
            "cov_yawyaw,truck:M1_x_m,truck:M1_y_m,truck:M1_z_m,truck:M1_source,truck:M2_x_m,truck:M2_y_m,"
            "truck:M2_z_m,truck:M2_source");
  std::vector<std::string> labels;
  std::vector<EstimateCsvRow> rows;
  ASSERT_TRUE(ReadEstimateCsv(path, &labels, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(labels, (std::vector<std::string>{"truck:M1", "truck:M2"}));
  EXPECT_DOUBLE_EQ(rows[0].x_m, 1.25);
  EXPECT_DOUBLE_EQ(rows[0].yaw_rad, 0.75);
  // The quaternion columns carry q_world_body (here the rotation about z by yaw).
  EXPECT_NEAR(rows[0].qw, std::cos(0.375), 1e-9);
  EXPECT_NEAR(rows[0].qz, std::sin(0.375), 1e-9);
  EXPECT_EQ(rows[0].status, "tracking");
  EXPECT_EQ(rows[0].mode, "ekf");
  ASSERT_EQ(rows[0].covariance.size(), 6u);
  EXPECT_DOUBLE_EQ(rows[0].covariance[2], 2e-7);
  EXPECT_EQ(rows[0].marker_source[1], "predicted");
  EXPECT_DOUBLE_EQ(rows[0].marker_world_m[1].y(), 4.0);
  EXPECT_TRUE(rows[1].covariance.empty());
  EXPECT_EQ(rows[1].status, "uninitialized");
}

TEST(EstimateCsvTest, ErrorsNameTheFileLineAndColumn) {
  const std::string path = ::testing::TempDir() + "/bad_estimates.csv";
  {
    std::ofstream out(path);
    out << "time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz,cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,"
           "cov_yawyaw,a_x_m,a_y_m,a_z_m,a_source\n"
        << "0.1,b,ekf,tracking,1,2,0,0.5,3,1,0,0,0,,,,,,,1,2,0,measured\n"
        << "0.2,b,ekf,tracking,1,oops,0,0.5,3,1,0,0,0,,,,,,,1,2,0,measured\n";
  }
  std::vector<std::string> labels;
  std::vector<EstimateCsvRow> rows;
  std::string error;
  EXPECT_FALSE(ReadEstimateCsv(path, &labels, &rows, &error));
  EXPECT_NE(error.find(path + ":3: column 6 ('y_m')"), std::string::npos) << error;
  EstimateCsvWriter writer;
  EXPECT_FALSE(writer.Open("/nonexistent_dir/e.csv", "b", "ekf", {"a"}, &error));
  ASSERT_TRUE(writer.Open(path, "b", "ekf", {"a"}, &error)) << error;
  EXPECT_FALSE(writer.Write(MakeEstimate(0.0), &error));  // 2 markers, header has 1
  EXPECT_NE(error.find("has 2 markers"), std::string::npos) << error;
}

TEST(EstimateCsvTest, UncommittedFileLeavesNoOutput) {
  const std::string path = ::testing::TempDir() + "/never_written.csv";
  std::remove(path.c_str());
  {
    EstimateCsvWriter writer;
    std::string error;
    ASSERT_TRUE(writer.Open(path, "b", "ekf", {"a"}, &error)) << error;
  }  // destroyed without Close
  EXPECT_FALSE(std::ifstream(path).good());
}

}  // namespace
}  // namespace mocap
