// The fault study (eval/fault_study.h) and the window's chi-square gate on
// fixed seeds: after each fault both modes recover, the gate rejects the ghost
// and the jump where the prediction is tight enough to tell them (the real
// 100 Hz capture), the smoother's revisit of its window rejects what the gate
// at the tick let through (the simulated 10 Hz truck), and the gate costs the
// paper cases no accuracy.
#include "mocap/eval/fault_study.h"

#include <cstdio>
#include <cstdlib>
#include <fstream>

#include <gtest/gtest.h>

#include "mocap/eval/paper_cases.h"
#include "mocap/io/recording_file.h"

namespace mocap {
namespace {

const FaultCell& Cell(const std::vector<FaultCell>& cells, const std::string& fault,
                      const std::string& method) {
  for (const FaultCell& cell : cells) {
    if (cell.fault == fault && cell.method == method) return cell;
  }
  ADD_FAILURE() << "no cell " << fault << " " << method;
  static const FaultCell kNone;
  return kNone;
}

void Print(const std::vector<FaultCell>& cells, const FaultStudyOptions& options) {
  std::printf("%s", FaultTableMarkdown(cells, options).c_str());
}

// Recovery is scored at 1 mm (the marker noise sigma) against each method's
// own unfaulted run. Both modes recover at the first tick after every fault
// on these seeds (measured: 0 ticks for every cell); the bound of 5 ticks
// (0.5 s, the scored "after" window) leaves room for a slower return without
// admitting one that never comes back (counted as not recovered).
constexpr int kMaxRecoveryTicks = 5;

TEST(FaultStudyTest, SimulatedTruckRecoversFromEveryFaultAndTheWindowRevisitRejectsTheGhost) {
  FaultStudyOptions options;
  options.trials = 2;
  options.seed = 1;
  std::vector<FaultCell> cells;
  std::string error;
  ASSERT_TRUE(RunSimulatedFaultStudy(options, 1, &cells, &error)) << error;
  Print(cells, options);
  ASSERT_EQ(cells.size(), options.faults.size() * options.methods.size());
  for (const FaultCell& cell : cells) {
    SCOPED_TRACE(cell.fault + " " + cell.method);
    EXPECT_EQ(cell.trials, 2);
    EXPECT_EQ(cell.recovered, cell.trials);
    EXPECT_LE(cell.recovery_ticks_max, kMaxRecoveryTicks);
    // After the fault the estimate is back on the unfaulted one (measured 0.0 mm).
    EXPECT_LT(cell.MarkerRmseAfterM(), 0.001);
  }
  // The 5 cm jump is rejected at its tick by both gates (one tick per trial at
  // 10 Hz: a 3-frame jump at 100 Hz is seen by one tick).
  for (const char* method : {"ekf", "window"}) {
    EXPECT_GE(Cell(cells, "jump", method).RejectedPerTrial(), 1.0) << method;
  }
  // The 2 cm ghost lies inside the predicted spread of a 10 Hz truck tick (the
  // process noise; about 1 chi-square unit per 2 cm, estimator_factory_test),
  // so neither gate rejects it at its tick. The window judged again with the
  // newer states (the revisit) does: its lagged output keeps the ghost out
  // (measured 1.2 mm against 11.5 mm for the EKF and its RTS smoother; the
  // bound of a half leaves a wide margin).
  EXPECT_GT(Cell(cells, "ghost", "window@10").RejectedPerTrial(), 0.0);
  EXPECT_LT(Cell(cells, "ghost", "window@10").MarkerRmseDuringM(),
            0.5 * Cell(cells, "ghost", "ekf@10").MarkerRmseDuringM());
}

std::string SharedDataDir() {
  if (const char* env = std::getenv("MOCAP_SHARED_DATA_DIR")) return env;
  return MOCAP_SHARED_DATA_DIR;
}

// The Vicon capture's box (8 markers, 100 Hz, every frame a tick): the
// prediction over 10 ms is tight, so both gates reject every frame of the
// ghost (2 cm, 20 noise sigmas) and of the jump, and the errors stay at the
// noise level.
TEST(FaultStudyTest, ViconBoxGatesRejectTheGhostAndTheJumpAndRecover) {
  const std::string input = SharedDataDir() + "/Vicon.c3d";
  if (!std::ifstream(input).good()) {
    GTEST_SKIP() << input << " not found (set MOCAP_SHARED_DATA_DIR to the folder with the shared "
                             "C3D files)";
  }
  Recording recording;
  std::string error;
  ASSERT_TRUE(ReadRecording(input, &recording, &error)) << error;
  std::vector<int> indices;
  ASSERT_TRUE(SelectMarkersByPrefix(recording.labels(), "boite", &indices, &error)) << error;
  const Recording body_recording = recording.SelectMarkers(indices);
  RigidBodyCalibrationOptions calibration;
  calibration.planar = false;
  calibration.align_x_with_motion = false;
  RigidBody body;
  ASSERT_TRUE(RigidBody::Calibrate(body_recording, calibration, &body, &error)) << error;
  EstimatorConfig config;
  config.rate_hz = 0.0;
  config.spatial = true;
  config.window_3d.max_solve_ms = 1000.0;  // offline: independent of the machine's load
  FaultStudyOptions options;
  options.faults = {FaultType::kGhost, FaultType::kJump, FaultType::kSwap};
  options.methods = {"ekf", "window"};
  options.trials = 2;
  std::vector<FaultCell> cells;
  ASSERT_TRUE(RunFaultStudyOnRecording(body_recording, body, config, options, &cells, &error))
      << error;
  Print(cells, options);
  for (const FaultCell& cell : cells) {
    SCOPED_TRACE(cell.fault + " " + cell.method);
    EXPECT_EQ(cell.recovered, cell.trials);
    EXPECT_LE(cell.recovery_ticks_max, kMaxRecoveryTicks);
    // Measured 0.1-0.2 mm during the faults: the faulted markers are out, the
    // others carry the pose; 1 mm is the noise sigma.
    EXPECT_LT(cell.MarkerRmseDuringM(), 0.001);
  }
  for (const char* method : {"ekf", "window"}) {
    // Every faulted sample rejected: 50 frames of ghost, 3 of jump, 2 x 100 of swap.
    EXPECT_GE(Cell(cells, "ghost", method).RejectedPerTrial(), 50.0) << method;
    EXPECT_GE(Cell(cells, "jump", method).RejectedPerTrial(), 3.0) << method;
    EXPECT_GE(Cell(cells, "swap", method).RejectedPerTrial(), 200.0) << method;
  }
}

// The gate costs the seven paper cases no accuracy (it is on by default):
// window position RMSE with the gate within 5% (plus 0.1 mm) of without.
TEST(FaultStudyTest, WindowGateKeepsThePaperCasesAccuracy) {
  PaperCaseOptions options;
  TruckActuatorModel actuator;
  std::string error;
  ASSERT_TRUE(FitPaperActuatorModel(options, &actuator, &error)) << error;
  options.estimator.window.max_solve_ms = 1000.0;
  for (int c = 1; c <= 7; ++c) {
    double rmse_m[2];
    double hidden_m[2];
    for (int gate = 0; gate < 2; ++gate) {
      options.estimator.window.use_gate = gate == 1;
      PaperCaseResult result;
      ASSERT_TRUE(RunPaperCase(c, options, actuator, {"window"}, &result, &error)) << error;
      rmse_m[gate] = result.runs[0].metrics.rmse_pos_m;
      hidden_m[gate] = result.runs[0].metrics.hidden_marker_rmse_m;
    }
    std::printf("case %d: window position RMSE %.3f mm without the gate, %.3f mm with; hidden "
                "markers %.3f / %.3f mm\n",
                c, 1e3 * rmse_m[0], 1e3 * rmse_m[1], 1e3 * hidden_m[0], 1e3 * hidden_m[1]);
    EXPECT_LE(rmse_m[1], 1.05 * rmse_m[0] + 1e-4) << "case " << c;
  }
}

TEST(FaultStudyTest, OptionsAndRequestsAreChecked) {
  FaultStudyOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.methods = {"spline"};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("spline"), std::string::npos) << error;
  options = FaultStudyOptions();
  options.trials = 0;
  EXPECT_FALSE(options.IsValid(&error));
  FaultStudyRequest request;
  request.faults = "swap,mirror";
  int exit_code = 0;
  EXPECT_FALSE(RunFaultStudyRequest(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);
  EXPECT_NE(error.find("mirror"), std::string::npos) << error;
  request.faults = "swap";
  request.input = "/nonexistent/capture.c3d";
  EXPECT_FALSE(RunFaultStudyRequest(request, stdout, &exit_code, &error));
  EXPECT_EQ(exit_code, 2);  // no body given
  EXPECT_NE(error.find("--body_prefix"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
