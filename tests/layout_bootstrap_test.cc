#include "mocap/estimation/layout_bootstrap.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "layout_test_util.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/io/c3d.h"
#include "mocap/model/rigid_fit.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

SimulatedBody3d Simulate(const RigidBodySimulator3dOptions& options) {
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

LayoutBootstrapOptions Spatial(const std::string& mode, double noise_m) {
  LayoutBootstrapOptions options;
  options.config.mode = mode;
  options.config.spatial = true;
  options.config.rate_hz = 0.0;
  options.config.marker_noise_stddev_m = noise_m;
  options.config.window_3d.window_ticks = 10;
  options.config.window_3d.max_iterations = 10;
  options.config.window_3d.max_solve_ms = 1000.0;  // tests check accuracy, not the machine's load
  return options;
}

std::vector<Estimate> RunFrames(Estimator* estimator, const Recording& recording) {
  std::vector<Estimate> estimates;
  for (int f = 0; f < recording.num_frames(); ++f) {
    estimates.push_back(estimator->Update({recording.FrameAt(f)}, recording.time_s(f)));
  }
  return estimates;
}

// First estimate index after the calibration.
int FirstCalibrated(const std::vector<Estimate>& estimates) {
  for (size_t f = 0; f < estimates.size(); ++f) {
    if (estimates[f].status != EstimateStatus::kCalibrating) return static_cast<int>(f);
  }
  return -1;
}

TEST(LayoutBootstrapTest, ValidatesOptions) {
  std::string error;
  LayoutBootstrapOptions options = Spatial("ekf", 0.0005);
  options.complete_frames = 0;
  EXPECT_EQ(LayoutBootstrapEstimator::Create(options, {"a", "b", "c"}, &error), nullptr);
  EXPECT_NE(error.find("complete_frames"), std::string::npos) << error;
  options = Spatial("ekf", 0.0005);
  EXPECT_EQ(LayoutBootstrapEstimator::Create(options, {"a", "b"}, &error), nullptr);
  EXPECT_NE(error.find("at least 3 markers"), std::string::npos) << error;
  options.config.marker_noise_stddev_m = -1.0;
  EXPECT_EQ(LayoutBootstrapEstimator::Create(options, {"a", "b", "c"}, &error), nullptr);
  EXPECT_NE(error.find("marker noise"), std::string::npos) << error;
}

// (c) Uninitialized until the calibration, then tracking; 3D, EKF and window.
TEST(LayoutBootstrapTest, UninitializedUntilCalibratedThenTracks3d) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 41;
  sim_options.num_markers = 5;
  sim_options.duration_s = 3.0;
  sim_options.occlusions = {{{1}, 1.5, 0.5}};
  const SimulatedBody3d sim = Simulate(sim_options);
  for (const char* mode : {"ekf", "window"}) {
    LayoutBootstrapOptions options = Spatial(mode, 0.0005);
    std::string error;
    auto bootstrap = LayoutBootstrapEstimator::Create(options, sim.body.labels(), &error);
    ASSERT_NE(bootstrap, nullptr) << error;
    const std::vector<Estimate> estimates = RunFrames(bootstrap.get(), sim.recording);
    ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
    const int first = FirstCalibrated(estimates);
    // Every marker is seen from the start: calibrated at the 50th complete frame.
    EXPECT_EQ(first, options.complete_frames - 1) << mode;
    EXPECT_EQ(bootstrap->calibration_frames(), options.complete_frames);
    for (int f = 0; f < first; ++f) {
      EXPECT_EQ(estimates[f].status, EstimateStatus::kCalibrating) << mode << " frame " << f;
      EXPECT_FALSE(estimates[f].covariance_valid);
      EXPECT_EQ(estimates[f].marker_source[0], MarkerSource::kMeasured);  // seen markers pass through
    }
    // After it: every marker (the hidden one included) within 3 mm, the seen
    // ones measured. 50 frames of 0.5 mm noise fix the layout to ~0.15 mm and
    // the window/EKF hidden-marker error in a 0.5 s one-marker gap is ~1 mm.
    double worst_m = 0.0;
    for (int f = first + 20; f < sim.recording.num_frames(); ++f) {
      EXPECT_EQ(estimates[f].status, EstimateStatus::kTracking) << mode << " frame " << f;
      for (int i = 0; i < 5; ++i) {
        worst_m = std::max(worst_m, (estimates[f].marker_world_m[i] - sim.truth[f].marker_world_m[i]).norm());
      }
    }
    EXPECT_LT(worst_m, 0.003) << mode;
    EXPECT_EQ(bootstrap->name(), mode);
  }
}

// (b) A layout from a few noisy frames, refined online by the 3D window with
// layout blocks: the distance error at the end is lower than at the start.
TEST(LayoutBootstrapTest, WindowRefinesAnEarlyLayout3d) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 42;
  sim_options.num_markers = 5;
  sim_options.duration_s = 6.0;
  sim_options.marker_noise_stddev_m = 0.002;
  sim_options.occlusions = {{{0}, 2.0, 0.5}, {{2, 3}, 4.0, 0.4}};
  const SimulatedBody3d sim = Simulate(sim_options);
  LayoutBootstrapOptions options = Spatial("window", 0.002);
  options.complete_frames = 10;
  options.calibration.min_complete_frames = 10;
  ASSERT_TRUE(options.refine_layout);  // the default: the 3D window refines the early layout
  std::string error;
  auto bootstrap = LayoutBootstrapEstimator::Create(options, sim.body.labels(), &error);
  ASSERT_NE(bootstrap, nullptr) << error;
  const std::vector<Estimate> estimates = RunFrames(bootstrap.get(), sim.recording);
  ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
  auto* window = dynamic_cast<SpatialWindowSmoother*>(bootstrap->inner());
  ASSERT_NE(window, nullptr);
  const double start_m = testing_util::DistanceRmsErrorM(bootstrap->initial_body(), sim.body);
  const double end_m = testing_util::DistanceRmsErrorM(window->layout(), sim.body);
  RecordProperty("start_distance_rms_um", std::to_string(1e6 * start_m));
  RecordProperty("end_distance_rms_um", std::to_string(1e6 * end_m));
  // Start: 10 frames of 2 mm noise, ~2 * 2 / sqrt(10) = 1.3 mm per distance.
  // End: ~590 frames, ~0.16 mm. Ask for half the start error.
  EXPECT_LT(end_m, 0.5 * start_m) << "start " << start_m << " end " << end_m;
  EXPECT_EQ(window->total_overruns(), 0);
  EXPECT_EQ(estimates.back().status, EstimateStatus::kTracking);
}

// Partial start: during the first second each frame hides one marker in turn,
// so no frame is complete; the bootstrap waits max_wait_s and calibrates from
// the partial frames.
TEST(LayoutBootstrapTest, CalibratesFromPartialFramesAfterTheWait) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 43;
  sim_options.num_markers = 5;
  sim_options.duration_s = 2.0;
  SimulatedBody3d sim = Simulate(sim_options);
  for (int f = 0; f < 100; ++f) sim.recording.SetMissing(f, f % 5);
  LayoutBootstrapOptions options = Spatial("ekf", 0.0005);
  std::string error;
  auto bootstrap = LayoutBootstrapEstimator::Create(options, sim.body.labels(), &error);
  ASSERT_NE(bootstrap, nullptr) << error;
  const std::vector<Estimate> estimates = RunFrames(bootstrap.get(), sim.recording);
  ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
  // 0.5 s of frames at 100 Hz: calibrated at frame 50 (the span reaches 0.5 s).
  EXPECT_EQ(FirstCalibrated(estimates), 50);
  EXPECT_NEAR(bootstrap->calibration_time_s(), sim.recording.time_s(50), 1e-9);
  // 51 frames, each marker seen in ~40: distance error ~ 2 * 0.5 / sqrt(40) = 0.16 mm; bound 4x.
  EXPECT_LT(testing_util::DistanceRmsErrorM(bootstrap->initial_body(), sim.body), 4.0 * 2.0 * 0.0005 / std::sqrt(40.0));
  for (int f = 60; f < sim.recording.num_frames(); ++f) {
    EXPECT_LT((estimates[f].position_world_m - sim.truth[f].state.position_world_m).norm(), 0.002) << f;
  }
}

// Planar (unicycle model) on the simulated truck, EKF and window.
TEST(LayoutBootstrapTest, PlanarUnicycleStartsFromTheFirstFrames) {
  TruckSimulatorOptions truck;
  truck.seed = 44;
  truck.duration_s = 20.0;
  TruckSimulation drive;
  std::string error;
  ASSERT_TRUE(SimulateTruck(truck, &drive, &error)) << error;
  for (const char* mode : {"ekf", "window"}) {
    LayoutBootstrapOptions options;
    options.config.mode = mode;
    options.config.model.kind = ProcessModelKind::kUnicycle;
    options.config.rate_hz = 10.0;
    options.config.window.max_solve_ms = 1000.0;
    // The truck drives at ~0.3 m/s: 2 s of frames give the heading from motion.
    options.complete_frames = 200;
    options.max_wait_s = 5.0;
    auto bootstrap = LayoutBootstrapEstimator::Create(options, drive.markers.labels(), &error);
    ASSERT_NE(bootstrap, nullptr) << error;
    // 10 Hz ticks, each with the frames captured since the last.
    std::vector<Estimate> estimates;
    std::vector<int> tick_frame;
    for (int f0 = 0; f0 + 10 <= drive.markers.num_frames(); f0 += 10) {
      std::vector<Frame> frames;
      for (int f = f0; f < f0 + 10; ++f) frames.push_back(drive.markers.FrameAt(f));
      estimates.push_back(bootstrap->Update(frames, drive.markers.time_s(f0 + 9)));
      tick_frame.push_back(f0 + 9);
    }
    ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
    const int first = FirstCalibrated(estimates);
    EXPECT_EQ(first, 19) << mode;  // the tick that brings the 200th complete frame
    for (int k = 0; k < first; ++k) EXPECT_EQ(estimates[k].status, EstimateStatus::kCalibrating);
    // The layout from 2 s is the truth's within 2 mm (x along the heading).
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT((bootstrap->initial_body().marker_body_m(i).head<2>() - drive.body.marker_body_m(i).head<2>()).norm(),
                0.002) << mode << " marker " << i;
    }
    for (size_t k = first + 10; k < estimates.size(); ++k) {
      const PlanarPose& truth = drive.T_world_body[tick_frame[k]];
      EXPECT_LT(std::hypot(estimates[k].position_world_m.x() - truth.x_m,
                           estimates[k].position_world_m.y() - truth.y_m), 0.005) << mode << " tick " << k;
    }
  }
}

// The calibration is frame by frame: ticks of 7 frames (as a live run groups
// them by arrival) learn the same layout from the same 200 frames as ticks of
// one frame, calibrating in the middle of a tick; the inner estimator then
// takes that tick's later frames.
TEST(LayoutBootstrapTest, CalibrationDoesNotDependOnTheTicks) {
  TruckSimulatorOptions truck;
  truck.seed = 46;
  truck.duration_s = 4.0;
  TruckSimulation drive;
  std::string error;
  ASSERT_TRUE(SimulateTruck(truck, &drive, &error)) << error;
  LayoutBootstrapOptions options;
  options.config.mode = "ekf";
  options.config.model.kind = ProcessModelKind::kUnicycle;
  options.config.rate_hz = 0.0;
  options.complete_frames = 200;
  options.max_wait_s = 5.0;
  std::vector<std::unique_ptr<LayoutBootstrapEstimator>> runs;
  for (int frames_per_tick : {1, 7}) {
    auto bootstrap = LayoutBootstrapEstimator::Create(options, drive.markers.labels(), &error);
    ASSERT_NE(bootstrap, nullptr) << error;
    for (int f0 = 0; f0 < drive.markers.num_frames(); f0 += frames_per_tick) {
      std::vector<Frame> frames;
      for (int f = f0; f < std::min(f0 + frames_per_tick, drive.markers.num_frames()); ++f) {
        frames.push_back(drive.markers.FrameAt(f));
      }
      const bool before = bootstrap->calibrated();
      const Estimate e = bootstrap->Update(frames, frames.back().time_s);
      if (before) continue;
      EXPECT_EQ(e.status, bootstrap->calibrated() ? EstimateStatus::kTracking : EstimateStatus::kCalibrating)
          << frames_per_tick << " frames per tick, frame " << f0;
      if (bootstrap->calibrated()) {
        EXPECT_DOUBLE_EQ(e.time_s, frames.back().time_s);
      }
    }
    ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
    EXPECT_EQ(bootstrap->calibration_frames(), 200) << frames_per_tick;
    EXPECT_DOUBLE_EQ(bootstrap->calibration_time_s(), drive.markers.time_s(199)) << frames_per_tick;
    runs.push_back(std::move(bootstrap));
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT((runs[0]->initial_body().marker_body_m(i) - runs[1]->initial_body().marker_body_m(i)).norm(), 1e-12)
        << "marker " << i;
  }
}

// (d) The calibration errors reach the caller: a marker never seen keeps the
// estimator calibrating and the message names the marker.
TEST(LayoutBootstrapTest, MarkerNeverSeenStaysCalibratingWithAClearMessage) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 45;
  sim_options.duration_s = 1.5;
  SimulatedBody3d sim = Simulate(sim_options);
  for (int f = 0; f < sim.recording.num_frames(); ++f) sim.recording.SetMissing(f, 3);
  std::string error;
  auto bootstrap = LayoutBootstrapEstimator::Create(Spatial("ekf", 0.0005), sim.body.labels(), &error);
  ASSERT_NE(bootstrap, nullptr) << error;
  const std::vector<Estimate> estimates = RunFrames(bootstrap.get(), sim.recording);
  EXPECT_FALSE(bootstrap->calibrated());
  for (const Estimate& e : estimates) ASSERT_EQ(e.status, EstimateStatus::kCalibrating);
  EXPECT_NE(bootstrap->last_calibration_error().find("marker 'Sim3d:M4' is never seen"), std::string::npos)
      << bootstrap->last_calibration_error();
}

// Where the shared data exists: the layout of Vicon.c3d `boite` calibrated
// causally from its first second is within a few mm of the full-recording one.
TEST(LayoutBootstrapTest, ViconBoiteFirstSecondMatchesTheFullRecording) {
  std::string dir = MOCAP_SHARED_DATA_DIR;
  if (const char* env = std::getenv("MOCAP_SHARED_DATA_DIR")) dir = env;
  if (!std::ifstream(dir + "/Vicon.c3d")) {
    GTEST_SKIP() << dir << "/Vicon.c3d not found (set MOCAP_SHARED_DATA_DIR to the shared data)";
  }
  Recording all;
  std::string error;
  ASSERT_TRUE(ReadC3d(dir + "/Vicon.c3d", &all, &error)) << error;
  std::vector<int> markers;
  ASSERT_TRUE(SelectMarkersByPrefix(all.labels(), "boite", &markers, &error)) << error;
  const Recording boite = all.SelectMarkers(markers);
  RigidBodyCalibrationOptions calibration;
  calibration.planar = false;
  calibration.align_x_with_motion = false;
  RigidBody full;
  ASSERT_TRUE(RigidBody::Calibrate(boite, calibration, &full, &error)) << error;

  LayoutBootstrapOptions options = Spatial("ekf", 0.001);
  options.complete_frames = 1000000;  // wait the whole max_wait_s
  options.max_buffer_frames = 1000000;
  options.max_wait_s = 1.0;
  auto bootstrap = LayoutBootstrapEstimator::Create(options, boite.labels(), &error);
  ASSERT_NE(bootstrap, nullptr) << error;
  for (int f = 0; f < boite.num_frames() && !bootstrap->calibrated(); ++f) {
    bootstrap->Update({boite.FrameAt(f)}, boite.time_s(f));
  }
  ASSERT_TRUE(bootstrap->calibrated()) << bootstrap->last_calibration_error();
  EXPECT_LE(bootstrap->calibration_time_s() - boite.time_s(0), 1.0 + 1.5 / boite.rate_hz());
  RigidFit3d fit;
  ASSERT_TRUE(FitRigidTransform(bootstrap->initial_body().markers_body_m(), full.markers_body_m(), {}, &fit));
  RecordProperty("aligned_rms_mm", std::to_string(1e3 * fit.rms_residual_m));
  RecordProperty("distance_rms_mm", std::to_string(1e3 * testing_util::DistanceRmsErrorM(bootstrap->initial_body(), full)));
  // "Within a few mm" in the issue; measured 0.17 mm aligned, 0.13 mm on the distances.
  EXPECT_LT(fit.rms_residual_m, 0.001);
  EXPECT_LT(testing_util::DistanceRmsErrorM(bootstrap->initial_body(), full), 0.001);
}

}  // namespace
}  // namespace mocap
