// End-to-end checks of the mocap_simulate and mocap_estimator executables.
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "mocap/io/estimate_csv.h"

namespace {

const std::string kToolsDir = MOCAP_TOOLS_DIR;

int RunCommand(const std::string& command) {
  const int status = std::system((command + " >/dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string Estimator() { return kToolsDir + "/mocap_estimator"; }
std::string Simulate() { return kToolsDir + "/mocap_simulate"; }

class ToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir();
    markers_ = dir_ + "/tool_markers.csv";
    ASSERT_EQ(RunCommand(Simulate() + " --case=6 --seed=2 --output=" + markers_ + " --truth=" + dir_ +
                         "/tool_truth.csv"),
              0);
  }
  std::string dir_, markers_;
};

TEST_F(ToolTest, BadFlagsExitWithTwo) {
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --rate_hz=-1"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --mode=kalman"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --model=bicycle"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --no_such_flag=1"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --body_prefix=car"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --actuator_hmkn=1,2"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + dir_ + "/does_not_exist.csv"), 1);
  EXPECT_EQ(RunCommand(Simulate() + " --case=8 --output=" + dir_ + "/x.csv"), 2);
  EXPECT_EQ(RunCommand(Simulate() + " --occlusions=1:100 --output=" + dir_ + "/x.csv"), 2);
  EXPECT_EQ(RunCommand(Simulate() + " --case=1"), 2);  // no --output
  EXPECT_EQ(RunCommand(Estimator() + " --help"), 0);
}

TEST_F(ToolTest, TruckModelNeedsControls) {
  // The same markers without the control columns.
  const std::string no_controls = dir_ + "/tool_no_controls.csv";
  {
    std::ifstream in(markers_);
    std::ofstream out(no_controls);
    for (std::string line; std::getline(in, line);) {
      for (int i = 0; i < 2; ++i) line = line.substr(0, line.find_last_of(','));
      out << line << '\n';
    }
  }
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + no_controls + " --model=truck"), 2);
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + no_controls + " --model=unicycle --output=" + dir_ +
                       "/tool_uni.csv"),
            0);
}

TEST_F(ToolTest, WritesOneRowPerTickWithEveryMarkerTagged) {
  const std::string output = dir_ + "/tool_estimates.csv";
  ASSERT_EQ(RunCommand(Estimator() + " --mode=ekf --input=" + markers_ + " --output=" + output +
                       " --body_prefix=truck --model=truck --rate_hz=10"),
            0);
  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> rows;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  EXPECT_EQ(labels, (std::vector<std::string>{"truck:M1", "truck:M2", "truck:M3"}));
  ASSERT_EQ(rows.size(), 601u);  // 60 s at 10 Hz
  int two_predicted = 0;
  for (const mocap::EstimateCsvRow& row : rows) {
    EXPECT_EQ(row.mode, "ekf");
    EXPECT_EQ(row.status, "tracking");
    two_predicted += row.marker_source[0] == "predicted" && row.marker_source[1] == "predicted" ? 1 : 0;
  }
  EXPECT_EQ(two_predicted, 60);  // case 6: M1 and M2 hidden 20 ticks, three times
  // Every frame: 6001 rows.
  ASSERT_EQ(RunCommand(Estimator() + " --mode=ekf --input=" + markers_ + " --output=" + output +
                       " --rate_hz=0"),
            0);
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  EXPECT_EQ(rows.size(), 6001u);
}

TEST_F(ToolTest, WindowModeIsTheDefaultAndTagsEveryMarker) {
  // The circle drive holds its commands constant, so the actuator gains are
  // fitted on the bundled calibration drive, as the paper fitted them once.
  const std::string output = dir_ + "/tool_window_estimates.csv";
  ASSERT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --output=" + output +
                       " --actuator_from=" + MOCAP_SOURCE_DIR +
                       "/data/truck_calibration_markers.csv --window=50"),
            0);
  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> rows;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), 601u);
  int two_predicted = 0;
  for (const mocap::EstimateCsvRow& row : rows) {
    EXPECT_EQ(row.mode, "window");
    two_predicted += row.marker_source[0] == "predicted" && row.marker_source[1] == "predicted" ? 1 : 0;
  }
  EXPECT_EQ(two_predicted, 60);
  // A window of one tick cannot hold a process factor.
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --window=1"), 2);
}

TEST(ToolNoArgumentsTest, RunsTheBundledDataset) {
  // Run from the source folder, where ./data/truck_markers.csv is.
  EXPECT_EQ(RunCommand(std::string("cd ") + MOCAP_SOURCE_DIR + " && " + Estimator()), 0);
}

}  // namespace
