// End-to-end checks of the mocap_simulate and mocap_estimator executables.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/io/c3d.h"
#include "mocap/io/estimate_csv.h"
#include "two_body_capture.h"

namespace {

const std::string kToolsDir = MOCAP_TOOLS_DIR;

int RunCommand(const std::string& command) {
  const int status = std::system((command + " >/dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// The same, with stdout and stderr in *output.
// ctest runs the tests of this file as parallel processes: each keeps its files
// in a folder of its own.
std::string PrivateDir() {
  const std::string dir = ::testing::TempDir() + "/mocap_tool_test_" + std::to_string(::getpid());
  ::mkdir(dir.c_str(), 0700);
  return dir;
}

int RunCapture(const std::string& command, std::string* output) {
  const std::string log = PrivateDir() + "/tool_command_output.txt";
  const int status = std::system((command + " >" + log + " 2>&1").c_str());
  std::ifstream in(log);
  output->assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string Estimator() { return kToolsDir + "/mocap_estimator"; }
std::string Simulate() { return kToolsDir + "/mocap_simulate"; }

class ToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = PrivateDir();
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

TEST_F(ToolTest, BadServeAndSpeedFlagsExitWithTwoAndSayWhy) {
  std::string output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --serve=localhost", &output), 2);
  EXPECT_NE(output.find("--serve: 'localhost': missing ':PORT'"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --serve=127.0.0.1:70000", &output), 2);
  EXPECT_NE(output.find("larger than 65535"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --speed=-1", &output), 2);
  EXPECT_NE(output.find("--speed=-1"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=udp://127.0.0.1:9 --layout_from=" + markers_ + " --speed=2",
                       &output), 2);
  EXPECT_NE(output.find("--speed paces the replay of a capture file"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --help", &output), 0);
  EXPECT_NE(output.find("-serve"), std::string::npos) << output;
  EXPECT_NE(output.find("-speed"), std::string::npos) << output;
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
  // The actuator model in the filter's state: the same rows; the flag is the
  // truck EKF's only.
  ASSERT_EQ(RunCommand(Estimator() + " --mode=ekf --input=" + markers_ + " --output=" + output +
                       " --body_prefix=truck --model=truck --rate_hz=10 --ekf_estimate_actuator"),
            0);
  const std::vector<mocap::EstimateCsvRow> fixed_rows = rows;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), 601u);
  double largest_difference_m = 0.0;
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].status, "tracking");
    largest_difference_m = std::max(largest_difference_m, std::hypot(rows[i].x_m - fixed_rows[i].x_m,
                                                                     rows[i].y_m - fixed_rows[i].y_m));
  }
  // The flag reaches the filter: its poses differ from the paper filter's, but
  // by no more than the marker noise here (the calibration is right).
  EXPECT_GT(largest_difference_m, 0.0);
  EXPECT_LT(largest_difference_m, 0.005);
  std::string log;
  EXPECT_EQ(RunCapture(Estimator() + " --mode=window --input=" + markers_ + " --ekf_estimate_actuator",
                       &log),
            2);
  EXPECT_NE(log.find("--ekf_estimate_actuator is for --mode=ekf --model=truck"), std::string::npos)
      << log;
  EXPECT_EQ(RunCapture(Estimator() + " --mode=ekf --model=unicycle --input=" + markers_ +
                           " --ekf_estimate_actuator",
                       &log),
            2);
  EXPECT_NE(log.find("--model=unicycle"), std::string::npos) << log;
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

// --lag_ticks: one row per tick as without a lag, at the same times (the
// lagged state's time is its tick's), for both modes; bad values refused.
TEST_F(ToolTest, LaggedOutputHasOneRowPerTickAtTheTicksTimes) {
  for (const std::string mode : {"window", "ekf"}) {
    std::vector<std::vector<mocap::EstimateCsvRow>> runs;
    for (int lag : {0, 7}) {
      const std::string output = dir_ + "/tool_lag_" + mode + std::to_string(lag) + ".csv";
      ASSERT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --output=" + output + " --model=unicycle" +
                           " --window=20 --mode=" + mode + " --lag_ticks=" + std::to_string(lag)),
                0) << mode << " lag " << lag;
      std::vector<std::string> labels;
      std::vector<mocap::EstimateCsvRow> rows;
      std::string error;
      ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
      runs.push_back(rows);
    }
    ASSERT_EQ(runs[0].size(), 601u) << mode;
    ASSERT_EQ(runs[1].size(), runs[0].size()) << mode;
    int differ = 0;
    for (size_t k = 0; k < runs[0].size(); ++k) {
      EXPECT_DOUBLE_EQ(runs[1][k].time_s, runs[0][k].time_s) << mode << " row " << k;
      differ += std::abs(runs[1][k].x_m - runs[0][k].x_m) > 1e-9 ? 1 : 0;
    }
    // The lagged rows are other estimates of the same states.
    EXPECT_GT(differ, 300) << mode;
  }
  std::string output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --lag_ticks=-1", &output), 2);
  EXPECT_NE(output.find("--lag_ticks=-1: must be >= 0"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --window=20 --lag_ticks=20", &output), 2);
  EXPECT_NE(output.find("lag_ticks must be in [0, window_ticks - 1] = [0, 19], got 20"), std::string::npos)
      << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --smooth --lag_ticks=3", &output), 2);
  EXPECT_NE(output.find("--lag_ticks and --smooth"), std::string::npos) << output;
}

// --window_solve=incremental: one row per tick as the full window, within a
// millimetre of it on the bundled drive; bad values and the wrong mode refused.
TEST_F(ToolTest, IncrementalWindowSolveFlag) {
  std::vector<std::vector<mocap::EstimateCsvRow>> runs;
  for (const std::string solve : {"full", "incremental"}) {
    const std::string output = dir_ + "/tool_window_solve_" + solve + ".csv";
    // A budget of 1 s: on a loaded machine the default 5 ms overruns the
    // full window of 60 ticks and returns predictions.
    ASSERT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --output=" + output +
                         " --model=unicycle --window=60 --max_solve_ms=1000 --window_solve=" + solve),
              0) << solve;
    std::vector<std::string> labels;
    std::vector<mocap::EstimateCsvRow> rows;
    std::string error;
    ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
    runs.push_back(rows);
  }
  ASSERT_EQ(runs[0].size(), 601u);
  ASSERT_EQ(runs[1].size(), runs[0].size());
  for (size_t k = 0; k < runs[0].size(); ++k) {
    EXPECT_DOUBLE_EQ(runs[1][k].time_s, runs[0][k].time_s) << k;
    EXPECT_NEAR(runs[1][k].x_m, runs[0][k].x_m, 1e-3) << k;
    EXPECT_NEAR(runs[1][k].y_m, runs[0][k].y_m, 1e-3) << k;
  }
  std::string output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --window_solve=partial", &output), 2);
  EXPECT_NE(output.find("--window_solve: unknown window solve 'partial' (expected full or incremental)"),
            std::string::npos)
      << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --mode=ekf --window_solve=incremental",
                       &output),
            2);
  EXPECT_NE(output.find("apply to --mode=window only"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ +
                           " --window_solve=incremental --window=20 --active_ticks=30",
                       &output),
            2);
  EXPECT_NE(output.find("--active_ticks must be at most the window (20 ticks), got 30"),
            std::string::npos)
      << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ +
                           " --window_solve=full --active_ticks=5",
                       &output),
            2);
  EXPECT_NE(output.find("--active_ticks is the active part of --window_solve=incremental"), std::string::npos)
      << output;
  // Without --active_ticks the active part grows to hold the lag.
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --model=unicycle --window=20 --lag_ticks=12" +
                       " --window_solve=incremental"),
            0);
}

// --frames=all|newest: the same ticks either way, other estimates with every
// frame (the nine earlier frames of each tick fused); bad values refused.
TEST_F(ToolTest, FramesFlagUsesEveryFrameOrTheNewest) {
  for (const std::string mode : {"window", "ekf"}) {
    std::vector<std::vector<mocap::EstimateCsvRow>> runs;
    for (const std::string frames : {"newest", "all"}) {
      const std::string output = dir_ + "/tool_frames_" + mode + frames + ".csv";
      ASSERT_EQ(RunCommand(Estimator() + " --input=" + markers_ + " --output=" + output +
                           " --model=unicycle --window=20 --max_solve_ms=1000 --mode=" + mode +
                           " --frames=" + frames),
                0) << mode << " " << frames;
      std::vector<std::string> labels;
      std::vector<mocap::EstimateCsvRow> rows;
      std::string error;
      ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
      runs.push_back(rows);
    }
    ASSERT_EQ(runs[1].size(), runs[0].size()) << mode;
    int differ = 0;
    for (size_t k = 0; k < runs[0].size(); ++k) {
      EXPECT_DOUBLE_EQ(runs[1][k].time_s, runs[0][k].time_s) << mode << " row " << k;
      differ += std::abs(runs[1][k].x_m - runs[0][k].x_m) > 1e-6 ? 1 : 0;
    }
    EXPECT_GT(differ, 300) << mode;
  }
  std::string output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --frames=some", &output), 2);
  EXPECT_NE(output.find("--frames=some: expected all or newest"), std::string::npos) << output;
  EXPECT_EQ(RunCapture(Estimator() + " --input=" + markers_ + " --mode=batch --frames=all", &output), 2);
  EXPECT_NE(output.find("--frames and --mode=batch"), std::string::npos) << output;
}

// Several bodies and gap-filled C3D output, on the simulated two-body capture
// of two_body_capture.h (A and B: 4 markers each, both with gaps).
class MultiBodyToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = PrivateDir();
    capture_ = mocap::testing_util::MakeTwoBodyCapture();
    two_bodies_ = dir_ + "/tool_two_bodies.c3d";
    std::string error;
    ASSERT_TRUE(mocap::WriteC3d(capture_.recording, two_bodies_, mocap::C3dWriteOptions(), &error)) << error;
    // The same with a body C that is never seen (cannot be calibrated) and a
    // label without a body prefix.
    std::vector<std::string> labels = capture_.recording.labels();
    labels.insert(labels.end(), {"C:M1", "C:M2", "C:M3", "loose"});
    mocap::Recording extended(labels, capture_.recording.rate_hz());
    for (int f = 0; f < capture_.recording.num_frames(); ++f) {
      extended.AddFrame(capture_.recording.time_s(f));
      for (int m = 0; m < capture_.recording.num_markers(); ++m) {
        if (capture_.recording.IsSeen(f, m)) extended.SetPosition(f, m, capture_.recording.Position(f, m));
      }
      extended.SetPosition(f, static_cast<int>(labels.size()) - 1, Eigen::Vector3d(0.5, 0.5, 0.5));
    }
    extended_ = dir_ + "/tool_extended.c3d";
    ASSERT_TRUE(mocap::WriteC3d(extended, extended_, mocap::C3dWriteOptions(), &error)) << error;
  }

  // The window's tick budget is wall time: under a sanitizer or on a loaded
  // machine the default 5 ms overruns and returns predictions. A budget of 1 s
  // lets the iteration count bound the ticks, so the results do not depend on
  // the machine (as in mocap_evaluate).
  std::string Spatial(const std::string& mode) const {
    return Estimator() + " --model=constant_velocity_3d --mode=" + mode + " --max_solve_ms=1000" +
           " --marker_noise_m=" + std::to_string(mocap::testing_util::kNoiseStddevM);
  }

  // Runs `command` (a gap fill of body A into `output`), checks that every
  // missing sample of A is filled, every seen one unchanged, and returns the
  // RMS error of the filled samples against the truth, m (*log: the output).
  double FilledRmsM(const std::string& command, const std::string& output, std::string* log,
                    mocap::testing_util::FillErrors* errors = nullptr) const {
    mocap::Recording original, filled;
    std::string error;
    EXPECT_TRUE(mocap::ReadC3d(two_bodies_, &original, &error)) << error;
    EXPECT_EQ(RunCapture(command + " --input=" + two_bodies_ + " --body_prefix=A --output=" + output, log), 0)
        << *log;
    EXPECT_NE(log->find("body 'A': 160 of 160 missing samples filled"), std::string::npos) << *log;
    if (!mocap::ReadC3d(output, &filled, &error)) {
      ADD_FAILURE() << error;
      return NAN;
    }
    double sum_sq = 0.0;
    int count = 0;
    for (int f = 0; f < original.num_frames(); ++f) {
      for (int p = 0; p < mocap::testing_util::kMarkersPerBody; ++p) {
        if (original.IsSeen(f, p)) {
          EXPECT_EQ(filled.Position(f, p), original.Position(f, p));
          continue;
        }
        EXPECT_TRUE(filled.IsSeen(f, p));
        if (errors != nullptr) errors->Add(original, f, p, filled.Position(f, p), capture_.truth_world_m[f][p]);
        sum_sq += (filled.Position(f, p) - capture_.truth_world_m[f][p]).squaredNorm();
        ++count;
      }
    }
    EXPECT_EQ(count, 160);
    return count > 0 ? std::sqrt(sum_sq / count) : NAN;
  }

  std::string dir_, two_bodies_, extended_;
  mocap::testing_util::TwoBodyCapture capture_;
};

TEST_F(MultiBodyToolTest, SeveralBodiesShareOneCsvThatReadsBack) {
  const std::vector<std::string> all_labels = capture_.recording.labels();
  for (const std::string mode : {"ekf", "window"}) {
    const std::string output = dir_ + "/tool_two_bodies_" + mode + ".csv";
    std::string log;
    ASSERT_EQ(RunCapture(Spatial(mode) + " --input=" + two_bodies_ + " --body_prefix=A,B --rate_hz=0 --output=" +
                             output,
                         &log),
              0)
        << log;
    EXPECT_NE(log.find("2 bodies"), std::string::npos) << log;
    EXPECT_NE(log.find("body 'A' (4 markers):"), std::string::npos) << log;
    EXPECT_NE(log.find("body 'B' (4 markers):"), std::string::npos) << log;
    std::vector<std::string> labels;
    std::vector<mocap::EstimateCsvRow> rows;
    std::string error;
    ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
    EXPECT_EQ(labels, all_labels);  // A's markers, then B's
    ASSERT_EQ(rows.size(), 2u * capture_.recording.num_frames());  // a tick per frame, a row per body
    mocap::testing_util::FillErrors errors;
    int predicted = 0;
    for (size_t r = 0; r < rows.size(); ++r) {
      const mocap::EstimateCsvRow& row = rows[r];
      const bool a = r % 2 == 0;
      EXPECT_EQ(row.body, a ? "A" : "B") << r;
      EXPECT_EQ(row.mode, mode);
      if (!a) {
        EXPECT_EQ(row.time_s, rows[r - 1].time_s) << r;
      }
      ASSERT_EQ(row.marker_source.size(), 8u);
      for (int m = 0; m < 8; ++m) {
        const bool own = a == (m < 4);
        EXPECT_EQ(row.marker_source[m].empty(), !own) << "row " << r << " marker " << m;
        if (!own) {
          EXPECT_TRUE(std::isnan(row.marker_world_m[m].x())) << r;
        }
        if (!own || row.marker_source[m] != "predicted" || row.status == "uninitialized") continue;
        // A hidden marker: near the truth at the row's frame.
        const int frame = static_cast<int>(std::lround(row.time_s * 100.0));
        errors.Add(capture_.recording, frame, m, row.marker_world_m[m], capture_.truth_world_m[frame][m]);
        ++predicted;
      }
    }
    // Hidden: A's M2 100 frames, A's M1 and M3 30 frames, B's M3 200 frames.
    EXPECT_EQ(predicted, 360) << mode;
    EXPECT_TRUE(errors.WithinBounds()) << mode;
  }
}

TEST_F(MultiBodyToolTest, BodiesAllSkipsWhatCannotBeCalibrated) {
  const std::string output = dir_ + "/tool_all_bodies.csv";
  std::string log;
  ASSERT_EQ(RunCapture(Spatial("ekf") + " --input=" + extended_ + " --bodies=all --output=" + output, &log), 0)
      << log;
  EXPECT_NE(log.find("leaves out 1 label(s) without a 'BODY:' prefix (loose)"), std::string::npos) << log;
  EXPECT_NE(log.find("warning: skipped (--bodies=all)"), std::string::npos) << log;
  EXPECT_NE(log.find("body 'C'"), std::string::npos) << log;
  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> rows;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  EXPECT_EQ(labels, capture_.recording.labels());  // A and B only
  // Named explicitly, a body that cannot be calibrated is an error naming it.
  EXPECT_EQ(RunCapture(Spatial("ekf") + " --input=" + extended_ + " --body_prefix=A,C", &log), 1);
  EXPECT_NE(log.find("body 'C'"), std::string::npos) << log;
  EXPECT_EQ(RunCommand(Spatial("ekf") + " --input=" + extended_ + " --bodies=some"), 2);
  EXPECT_EQ(RunCommand(Spatial("ekf") + " --input=" + extended_ + " --bodies=all --body_prefix=A"), 2);
  EXPECT_EQ(RunCommand(Spatial("ekf") + " --input=" + extended_ + " --body_prefix=A,A"), 2);
  EXPECT_EQ(RunCommand(Spatial("ekf") + " --input=" + extended_ + " --body_prefix=A,Z"), 2);
  // Live mode tracks one body.
  EXPECT_EQ(RunCommand(Spatial("ekf") + " --input=- --layout_from=" + two_bodies_ + " --body_prefix=A,B </dev/null"),
            2);
}

TEST_F(MultiBodyToolTest, GapFilledC3dFillsTheSelectedBodyOnly) {
  std::vector<uint8_t> in_bytes;
  {
    std::ifstream in(two_bodies_, std::ios::binary);
    in_bytes.assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  mocap::Recording original;
  mocap::C3dFileInfo info;
  std::string error;
  ASSERT_TRUE(mocap::ReadC3dFromMemory(in_bytes.data(), in_bytes.size(), two_bodies_, &original, &info, &error));
  for (const std::string mode : {"ekf", "window"}) {
    const std::string output = dir_ + "/tool_filled_" + mode + ".c3d";
    std::string log;
    ASSERT_EQ(RunCapture(Spatial(mode) + " --input=" + two_bodies_ + " --body_prefix=A --output=" + output, &log),
              0)
        << log;
    EXPECT_NE(log.find("body 'A': 160 of 160 missing samples filled"), std::string::npos) << log;
    std::ifstream in(output, std::ios::binary);
    const std::vector<uint8_t> out_bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    ASSERT_EQ(out_bytes.size(), in_bytes.size());
    EXPECT_EQ(std::memcmp(in_bytes.data(), out_bytes.data(), info.data_offset_bytes), 0);
    mocap::Recording filled;
    ASSERT_TRUE(mocap::ReadC3d(output, &filled, &error)) << error;
    mocap::testing_util::FillErrors errors;
    int filled_samples = 0, b_gaps = 0;
    for (int f = 0; f < original.num_frames(); ++f) {
      for (int p = 0; p < original.num_markers(); ++p) {
        if (original.IsSeen(f, p)) {
          ASSERT_TRUE(filled.IsSeen(f, p));
          EXPECT_EQ(filled.Position(f, p), original.Position(f, p));
        } else if (p < mocap::testing_util::kMarkersPerBody) {
          ASSERT_TRUE(filled.IsSeen(f, p)) << mode << " frame " << f << " point " << p;
          errors.Add(original, f, p, filled.Position(f, p), capture_.truth_world_m[f][p]);
          ++filled_samples;
        } else {
          EXPECT_FALSE(filled.IsSeen(f, p));  // body B was not selected
          ++b_gaps;
        }
      }
    }
    EXPECT_EQ(filled_samples, 160);
    EXPECT_EQ(b_gaps, 200);
    EXPECT_TRUE(errors.WithinBounds()) << mode;
  }
  // With ticks at 10 Hz only the newest frame of each tick is filled.
  std::string log;
  ASSERT_EQ(RunCapture(Spatial("ekf") + " --input=" + two_bodies_ + " --body_prefix=A --rate_hz=10 --output=" +
                           dir_ + "/tool_filled_10hz.c3d",
                       &log),
            0)
      << log;
  EXPECT_NE(log.find("body 'A': 16 of 160 missing samples filled"), std::string::npos) << log;
  // C3D output needs C3D input.
  EXPECT_EQ(RunCommand(Estimator() + " --input=" + dir_ + "/tool_markers.csv --model=unicycle --output=" + dir_ +
                       "/tool_never.c3d"),
            2);
}

// Without --mode the gap-filled C3D comes from the batch smoother: every missing
// sample of A filled within the fill bounds, the seen ones unchanged, the
// progress on stderr; more accurate than the two-filter smoother on A's gaps.
TEST_F(MultiBodyToolTest, BatchIsTheDefaultGapFillAndBeatsTheTwoFilterSmoother) {
  const std::string spatial = Estimator() + " --model=constant_velocity_3d --max_solve_ms=1000 --marker_noise_m=" +
                              std::to_string(mocap::testing_util::kNoiseStddevM);
  std::string log;
  mocap::testing_util::FillErrors errors;
  const double batch_rms_m = FilledRmsM(spatial, dir_ + "/tool_filled_batch.c3d", &log, &errors);
  EXPECT_NE(log.find("mode batch"), std::string::npos) << log;
  EXPECT_NE(log.find("batch: body 'A': pass 2 of 2, chunk 1 of 1"), std::string::npos) << log;
  EXPECT_TRUE(errors.WithinBounds());
  const double smoothed_rms_m = FilledRmsM(spatial + " --mode=window --smooth", dir_ + "/tool_filled_tf.c3d", &log);
  EXPECT_LT(batch_rms_m, smoothed_rms_m) << "batch " << batch_rms_m << " m, two-filter " << smoothed_rms_m << " m";
}

// --model=constant_acceleration_3d reaches the gap fill: every missing sample
// of A filled within the fill bounds by the batch with the jerk prior, and
// the summary names the model; an unknown model is refused with the names.
TEST_F(MultiBodyToolTest, ConstantAccelerationModelFillsTheGaps) {
  const std::string jerk = Estimator() + " --model=constant_acceleration_3d --marker_noise_m=" +
                           std::to_string(mocap::testing_util::kNoiseStddevM);
  std::string log;
  mocap::testing_util::FillErrors errors;
  const double rms_m = FilledRmsM(jerk, dir_ + "/tool_filled_jerk.c3d", &log, &errors);
  EXPECT_NE(log.find("mode batch"), std::string::npos) << log;
  EXPECT_NE(log.find("model constant_acceleration_3d"), std::string::npos) << log;
  EXPECT_TRUE(errors.WithinBounds());
  EXPECT_LT(rms_m, 0.005);
  EXPECT_EQ(RunCapture(Estimator() + " --model=constant_jerk_3d --input=" + two_bodies_, &log), 2);
  EXPECT_NE(log.find("--model: unknown model 'constant_jerk_3d' (expected truck, unicycle, constant_velocity_3d "
                     "or constant_acceleration_3d)"),
            std::string::npos)
      << log;
}

// --mode=batch: offline input only, one estimate per frame, flags in range.
TEST_F(MultiBodyToolTest, BatchRefusesLiveInputAndFlagsOutOfRange) {
  const std::string batch = Estimator() + " --model=constant_velocity_3d --mode=batch --body_prefix=A";
  std::string log;
  EXPECT_EQ(RunCapture(batch + " --input=udp://127.0.0.1:9 --layout_from=" + two_bodies_, &log), 2);
  EXPECT_NE(log.find("--mode=batch solves the whole capture as one problem: offline input only"),
            std::string::npos)
      << log;
  EXPECT_EQ(RunCapture(batch + " --input=- --layout_from=" + two_bodies_ + " </dev/null", &log), 2);
  EXPECT_NE(log.find("offline input only"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --batch_overlap_s=40", &log), 2);
  EXPECT_NE(log.find("0 <= overlap_s < chunk_s"), std::string::npos) << log;
  EXPECT_NE(log.find("--batch_overlap_s"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --batch_chunk_s=-1", &log), 2);
  EXPECT_NE(log.find("chunk_s must be > 0"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --batch_noise_passes=11", &log), 2);
  EXPECT_NE(log.find("noise_passes must be in 0..10"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --batch_intensity_bandwidth_s=-0.5", &log), 2);
  EXPECT_NE(log.find("intensity_bandwidth_s must be >= 0 s"), std::string::npos) << log;
  EXPECT_NE(log.find("--batch_intensity_bandwidth_s"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --rate_hz=10", &log), 2);
  EXPECT_NE(log.find("--mode=batch gives one estimate per frame"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --adapt_process_noise", &log), 2);
  EXPECT_NE(log.find("--adapt_process_noise is for --mode=ekf and --mode=window"), std::string::npos)
      << log;
  EXPECT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --smooth", &log), 2);
  EXPECT_NE(log.find("leave --smooth out"), std::string::npos) << log;
  // The estimate CSV: one row per frame, mode batch.
  const std::string output = dir_ + "/tool_batch.csv";
  ASSERT_EQ(RunCapture(batch + " --input=" + two_bodies_ + " --output=" + output, &log), 0) << log;
  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> rows;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  ASSERT_EQ(static_cast<int>(rows.size()), capture_.recording.num_frames());
  for (const mocap::EstimateCsvRow& row : rows) EXPECT_EQ(row.mode, "batch");
}

// --smooth fills the gaps from the two-filter smoother: the same samples, with a
// smaller error than the causal fill on A's two-marker gap; its usage errors.
TEST_F(MultiBodyToolTest, SmoothedGapFillIsMoreAccurateThanCausal) {
  double rms_m[2] = {0.0, 0.0};
  for (int smooth = 0; smooth < 2; ++smooth) {
    std::string log;
    rms_m[smooth] = FilledRmsM(Spatial("ekf") + (smooth ? " --smooth" : ""),
                               dir_ + "/tool_filled_smooth" + std::to_string(smooth) + ".c3d", &log);
    if (smooth) {
      EXPECT_NE(log.find("mode ekf_smoothed"), std::string::npos) << log;
    }
  }
  EXPECT_LT(rms_m[1], rms_m[0]) << "causal " << rms_m[0] << " m";
  // Smoothing: one estimate per frame, offline, not with the truck model.
  std::string log;
  EXPECT_EQ(RunCapture(Spatial("ekf") + " --input=" + two_bodies_ + " --body_prefix=A --smooth --rate_hz=10", &log), 2);
  EXPECT_NE(log.find("--smooth gives one estimate per frame"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(Estimator() + " --input=- --layout_from=" + two_bodies_ +
                           " --body_prefix=A --model=constant_velocity_3d --smooth </dev/null",
                       &log),
            2);
  EXPECT_NE(log.find("offline input only"), std::string::npos) << log;
}

// --layout_from=online: the layout is learned from the first 0.5 s (status
// calibrating until then), then the body is tracked; the combinations it cannot serve are refused.
TEST_F(MultiBodyToolTest, OnlineLayoutIsLearnedFromTheFirstFrames) {
  const std::string output = dir_ + "/tool_online.csv";
  std::string log;
  ASSERT_EQ(RunCapture(Spatial("window") + " --input=" + two_bodies_ + " --body_prefix=A --rate_hz=0" +
                           " --layout_from=online --output=" + output,
                       &log),
            0)
      << log;
  EXPECT_NE(log.find("body 'A': layout learned online from"), std::string::npos) << log;
  std::vector<std::string> labels;
  std::vector<mocap::EstimateCsvRow> rows;
  std::string error;
  ASSERT_TRUE(mocap::ReadEstimateCsv(output, &labels, &rows, &error)) << error;
  ASSERT_EQ(rows.size(), static_cast<size_t>(capture_.recording.num_frames()));
  int calibrating = 0;
  for (const mocap::EstimateCsvRow& row : rows) calibrating += row.status == "calibrating" ? 1 : 0;
  // The first 50 frames (all markers of A seen at the start) are buffered.
  EXPECT_GE(calibrating, 49);
  EXPECT_LE(calibrating, 51);
  EXPECT_EQ(rows.back().status, "tracking");
  // Live input calibrates online too (tests/live_integration_test.cc); a
  // stream that ends before the body's markers appear is an error.
  EXPECT_EQ(RunCapture(Estimator() + " --input=- --layout_from=online --body_prefix=A --model=constant_velocity_3d"
                       " </dev/null", &log), 1);
  EXPECT_NE(log.find("never named the markers of body 'A'"), std::string::npos) << log;
  EXPECT_EQ(RunCapture(Spatial("ekf") + " --input=" + two_bodies_ + " --body_prefix=A --layout_from=online --smooth",
                       &log), 2);
  EXPECT_NE(log.find("not with --smooth"), std::string::npos) << log;
}

TEST(ToolNoArgumentsTest, RunsTheBundledDataset) {
  // Run from the source folder, where ./data/truck_markers.csv is.
  EXPECT_EQ(RunCommand(std::string("cd ") + MOCAP_SOURCE_DIR + " && " + Estimator()), 0);
}

}  // namespace
