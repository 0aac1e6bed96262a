// The estimate CSV of several bodies: writer and reader agree on the shape
// (every body's marker columns, a row per body with the others' cells empty).
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "mocap/io/estimate_csv.h"

namespace mocap {
namespace {

Estimate BodyEstimate(double time_s, int num_markers, double x_m) {
  Estimate e;
  e.time_s = time_s;
  e.status = EstimateStatus::kTracking;
  e.position_world_m = Eigen::Vector3d(x_m, 0.5, 0.25);
  for (int m = 0; m < num_markers; ++m) {
    e.marker_world_m.push_back(Eigen::Vector3d(x_m + m, 1.0, 2.0));
    e.marker_source.push_back(m == 0 ? MarkerSource::kPredicted : MarkerSource::kMeasured);
  }
  return e;
}

TEST(EstimateCsvMultiBodyTest, RowsOfSeveralBodiesRoundTrip) {
  const std::string path = ::testing::TempDir() + "/estimates_two_bodies.csv";
  EstimateCsvWriter writer;
  std::string error;
  ASSERT_TRUE(writer.Open(path, {{"head", {"head:a", "head:b", "head:c"}}, {"arm", {"arm:x", "arm:y"}}},
                          "window", &error))
      << error;
  ASSERT_TRUE(writer.Write(0, BodyEstimate(0.1, 3, 1.0), &error)) << error;
  Estimate arm = BodyEstimate(0.1, 2, 5.0);
  arm.marker_world_m[1] = Eigen::Vector3d::Constant(NAN);  // no position yet
  ASSERT_TRUE(writer.Write(1, arm, &error)) << error;
  // A body's estimate must have that body's marker count.
  EXPECT_FALSE(writer.Write(1, BodyEstimate(0.2, 3, 1.0), &error));
  EXPECT_NE(error.find("body 'arm'"), std::string::npos) << error;
  ASSERT_TRUE(writer.Close(&error)) << error;

  std::vector<std::string> labels;
  std::vector<EstimateCsvRow> rows;
  ASSERT_TRUE(ReadEstimateCsv(path, &labels, &rows, &error)) << error;
  EXPECT_EQ(labels, (std::vector<std::string>{"head:a", "head:b", "head:c", "arm:x", "arm:y"}));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].body, "head");
  EXPECT_EQ(rows[1].body, "arm");
  EXPECT_EQ(rows[0].mode, "window");
  EXPECT_DOUBLE_EQ(rows[1].x_m, 5.0);
  EXPECT_EQ(rows[0].marker_source,
            (std::vector<std::string>{"predicted", "measured", "measured", "", ""}));
  EXPECT_EQ(rows[1].marker_source, (std::vector<std::string>{"", "", "", "predicted", "measured"}));
  EXPECT_DOUBLE_EQ(rows[0].marker_world_m[2].x(), 3.0);
  EXPECT_TRUE(std::isnan(rows[0].marker_world_m[3].x()));
  EXPECT_DOUBLE_EQ(rows[1].marker_world_m[3].x(), 5.0);
  EXPECT_TRUE(std::isnan(rows[1].marker_world_m[4].y()));  // own marker without a position
  EXPECT_TRUE(std::isnan(rows[1].marker_world_m[0].z()));
}

TEST(EstimateCsvMultiBodyTest, BodiesMustBeDistinct) {
  const std::string path = ::testing::TempDir() + "/estimates_bad_bodies.csv";
  std::string error;
  {
    EstimateCsvWriter writer;
    EXPECT_FALSE(writer.Open(path, {{"a", {"a:1"}}, {"a", {"a:2"}}}, "ekf", &error));
    EXPECT_NE(error.find("body 'a' is given twice"), std::string::npos) << error;
  }
  {
    EstimateCsvWriter writer;
    EXPECT_FALSE(writer.Open(path, {{"a", {"m"}}, {"b", {"m"}}}, "ekf", &error));
    EXPECT_NE(error.find("marker 'm' is in two bodies"), std::string::npos) << error;
  }
}

TEST(EstimateCsvMultiBodyTest, AnEmptySourceNeedsEmptyCoordinates) {
  const std::string path = ::testing::TempDir() + "/estimates_empty_source.csv";
  {
    std::ofstream out(path);
    out << "time_s,body,mode,status,x_m,y_m,z_m,yaw_rad,solve_us,qw,qx,qy,qz,cov_xx,cov_xy,cov_xyaw,cov_yy,"
           "cov_yyaw,cov_yawyaw,a_x_m,a_y_m,a_z_m,a_source\n"
        << "0.1,b,ekf,tracking,1,2,0,0.5,3,1,0,0,0,,,,,,,1,2,0,\n";
  }
  std::vector<std::string> labels;
  std::vector<EstimateCsvRow> rows;
  std::string error;
  EXPECT_FALSE(ReadEstimateCsv(path, &labels, &rows, &error));
  EXPECT_NE(error.find(path + ":2: column 23 ('a_source')"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
