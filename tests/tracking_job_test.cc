// The tracking job of mocap_estimator through the library (RunTrackingJob),
// without spawning the tool: several bodies in parallel give the estimates and
// the file of one thread; bad options and bodies get errors that name them.
#include "mocap/app/tracking_job.h"

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/io/body_definition.h"
#include "mocap/io/c3d.h"
#include "mocap/io/marker_csv.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "gap_fill_test_util.h"
#include "tmpfile_test_util.h"
#include "two_body_capture.h"

namespace mocap {
namespace {

using testing_util::ReadBack;

// The lines of an estimate CSV with the solve_us column (wall time, the one
// cell that differs between two runs of the same job) taken out.
std::vector<std::string> LinesWithoutSolveTime(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  int solve_column = -1;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::stringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    if (solve_column < 0) {
      for (size_t c = 0; c < cells.size(); ++c) {
        if (cells[c] == "solve_us") solve_column = static_cast<int>(c);
      }
      EXPECT_GE(solve_column, 0) << path << ": no solve_us column";
    }
    if (solve_column >= 0 && solve_column < static_cast<int>(cells.size())) {
      cells.erase(cells.begin() + solve_column);
    }
    std::string joined;
    for (const std::string& cell : cells) joined += cell + ',';
    lines.push_back(joined);
  }
  return lines;
}

// Field by field, values within tolerance (0: bit for bit); solve_us (wall
// time) is the only field left out.
void ExpectSameEstimate(const Estimate& a, const Estimate& b, double tolerance, const std::string& where) {
  auto near = [tolerance](const auto& x, const auto& y) {
    return x.rows() == y.rows() && x.cols() == y.cols() &&
           (tolerance == 0.0 ? x == y : ((x - y).array().abs() <= tolerance).all());
  };
  EXPECT_EQ(a.time_s, b.time_s) << where;
  EXPECT_EQ(a.status, b.status) << where;
  EXPECT_TRUE(near(a.position_world_m, b.position_world_m)) << where;
  EXPECT_LE(std::abs(a.yaw_rad - b.yaw_rad), tolerance) << where;
  EXPECT_TRUE(near(a.q_world_body.coeffs(), b.q_world_body.coeffs())) << where;
  EXPECT_TRUE(near(a.velocity_world_mps, b.velocity_world_mps)) << where;
  EXPECT_EQ(a.covariance_valid, b.covariance_valid) << where;
  EXPECT_TRUE(near(a.pose_covariance, b.pose_covariance)) << where;
  EXPECT_EQ(a.markers_rejected, b.markers_rejected) << where;
  ASSERT_EQ(a.marker_world_m.size(), b.marker_world_m.size()) << where;
  for (size_t m = 0; m < a.marker_world_m.size(); ++m) {
    // NaN marks a marker without a position: equal when both are NaN.
    EXPECT_TRUE(near(a.marker_world_m[m], b.marker_world_m[m]) ||
                (a.marker_world_m[m].hasNaN() && b.marker_world_m[m].hasNaN()))
        << where << " marker " << m;
  }
  EXPECT_EQ(a.marker_source, b.marker_source) << where;
}

// Two estimate CSV lines (solve_us taken out): the same text, cell by cell, or
// numbers within tolerance.
void ExpectSameLine(const std::string& a, const std::string& b, double tolerance, const std::string& where) {
  if (a == b) return;
  ASSERT_GT(tolerance, 0.0) << where << ":\n" << a << "\n" << b;
  std::stringstream row_a(a), row_b(b);
  std::string x, y;
  for (int c = 0; std::getline(row_a, x, ','); ++c) {
    ASSERT_TRUE(static_cast<bool>(std::getline(row_b, y, ','))) << where;
    if (x == y) continue;
    EXPECT_LE(std::abs(std::strtod(x.c_str(), nullptr) - std::strtod(y.c_str(), nullptr)), tolerance)
        << where << " cell " << c << ": " << x << " vs " << y;
  }
}

class TrackingJobTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/mocap_tracking_job_test_" + std::to_string(::getpid());
    ASSERT_TRUE(std::system(("mkdir -p " + dir_).c_str()) == 0);
    capture_ = testing_util::MakeTwoBodyCapture();
    // The two bodies, a body C that is never seen (cannot be calibrated) and a
    // label without a body prefix.
    std::vector<std::string> labels = capture_.recording.labels();
    labels.insert(labels.end(), {"C:M1", "C:M2", "C:M3", "loose"});
    Recording extended(labels, capture_.recording.rate_hz());
    for (int f = 0; f < capture_.recording.num_frames(); ++f) {
      extended.AddFrame(capture_.recording.time_s(f));
      for (int m = 0; m < capture_.recording.num_markers(); ++m) {
        if (capture_.recording.IsSeen(f, m)) extended.SetPosition(f, m, capture_.recording.Position(f, m));
      }
      extended.SetPosition(f, static_cast<int>(labels.size()) - 1, Eigen::Vector3d(0.5, 0.5, 0.5));
    }
    input_ = dir_ + "/capture.csv";
    std::string error;
    ASSERT_TRUE(WriteMarkerCsv(extended, input_, &error)) << error;
    log_ = std::tmpfile();
    summary_ = std::tmpfile();
    ASSERT_TRUE(log_ != nullptr && summary_ != nullptr);
  }
  void TearDown() override {
    if (log_ != nullptr) std::fclose(log_);
    if (summary_ != nullptr) std::fclose(summary_);
  }

  // Spatial bodies at 20 Hz ticks. The window's tick budget is wall time: a
  // budget of 1 s lets the iteration count bound every tick, so the results do
  // not depend on the machine's load (or on the other threads).
  TrackingJobOptions Options(const std::string& mode) const {
    TrackingJobOptions options;
    options.input = input_;
    options.model_name = "constant_velocity_3d";
    options.config.mode = mode;
    options.config.spatial = true;
    options.config.rate_hz = 20.0;
    options.config.marker_noise_stddev_m = testing_util::kNoiseStddevM;
    options.config.window_3d.max_solve_ms = 1000.0;
    options.selection.body_prefix = "A,B";
    options.log = log_;
    options.summary = summary_;
    return options;
  }

  std::string dir_, input_;
  testing_util::TwoBodyCapture capture_;
  FILE* log_ = nullptr;
  FILE* summary_ = nullptr;
};

// Both modes give the same bits with 1 and 4 threads: every estimate field and
// every cell of the file but the wall time. (The window's last bits once
// depended on the heap, through the order in which Ceres removed the oldest
// state's factors, and so on what the process ran before; WindowSmoother's
// RemoveOldest removes them in a fixed order.) The window runs in both solve
// modes: the incremental one (the default) also puts stored states back.
TEST_F(TrackingJobTest, FourThreadsGiveTheEstimatesAndTheFileOfOne) {
  for (const std::string variant : {"ekf", "window", "window_full"}) {
    const std::string mode = variant == "ekf" ? "ekf" : "window";
    const double tolerance = 0.0;
    TrackingJobResult results[2];
    std::vector<std::string> files[2];
    const int threads[2] = {1, 4};
    for (int r = 0; r < 2; ++r) {
      TrackingJobOptions options = Options(mode);
      if (variant == "window") options.config.window_3d.active_ticks = 5;
      if (variant == "window_full") options.config.window_3d.window_solve = WindowSolve::kFull;
      options.threads = threads[r];
      options.output = dir_ + "/estimates_" + variant + "_" + std::to_string(threads[r]) + ".csv";
      std::string error;
      ASSERT_EQ(RunTrackingJob(options, &results[r], &error), 0) << error;
      files[r] = LinesWithoutSolveTime(options.output);
    }
    std::vector<double> tick_time_s;
    const size_t num_ticks = GroupFramesIntoTicks(capture_.recording, 20.0, &tick_time_s).size();
    const TrackingJobResult& one = results[0];
    const TrackingJobResult& four = results[1];
    ASSERT_EQ(one.bodies.size(), 2u);
    ASSERT_EQ(four.bodies.size(), 2u);
    EXPECT_EQ(one.mode_name, mode);
    for (int b = 0; b < 2; ++b) {
      EXPECT_EQ(one.bodies[b].name, b == 0 ? "A" : "B");
      EXPECT_EQ(four.bodies[b].name, one.bodies[b].name);
      EXPECT_EQ(four.bodies[b].indices, one.bodies[b].indices);
      // A tick every 50 ms; the bodies were tracked, not left uninitialized.
      ASSERT_EQ(one.estimates[b].size(), num_ticks) << variant;
      ASSERT_EQ(four.estimates[b].size(), one.estimates[b].size()) << variant;
      int tracking = 0;
      for (size_t k = 0; k < one.estimates[b].size(); ++k) {
        tracking += one.estimates[b][k].status == EstimateStatus::kTracking ? 1 : 0;
        ExpectSameEstimate(one.estimates[b][k], four.estimates[b][k], tolerance,
                           variant + " body " + one.bodies[b].name + " tick " + std::to_string(k));
      }
      EXPECT_GT(tracking, static_cast<int>(num_ticks) - 5) << variant << " body " << b;
    }
    // The files: a header and a row per tick and body, in body order, the same
    // but for the wall time of each tick.
    ASSERT_EQ(files[0].size(), 1u + 2u * num_ticks) << variant;
    ASSERT_EQ(files[1].size(), files[0].size()) << variant;
    for (size_t line = 0; line < files[0].size(); ++line) {
      ExpectSameLine(files[0][line], files[1][line], tolerance, variant + " line " + std::to_string(line + 1));
    }
  }
  const std::string summary = ReadBack(summary_);
  // The window's summary names its solve (5 active ticks of the default 20; the full solve).
  for (const std::string window : {"incremental solve: 5 active of 20 ticks", "full solve of 20 ticks"}) {
    EXPECT_NE(summary.find(input_ + ", 2 bodies, mode window (" + window +
                           "), model constant_velocity_3d, 20 Hz ticks"),
              std::string::npos)
        << summary;
  }
  EXPECT_NE(summary.find(input_ + ", 2 bodies, mode ekf, model constant_velocity_3d, 20 Hz ticks"),
            std::string::npos)
      << summary;
}

// --mode=batch refines the layout when it comes from a body definition (not
// from the capture it smooths; docs/formulation_batch.md, "refine_layout"). A
// definition with one marker 3 mm off, that marker hidden twice for 0.6 s: the
// job's fill of it is within two marker sigmas of the truth. Held at the
// definition it would be about 2.9 mm off (BatchSmootherTest.
// RefinedLayoutUndoesABadCalibration, the same body, gaps and error).
TEST_F(TrackingJobTest, BatchRefinesALayoutGivenByABodyDefinition) {
  const SimulatedBody3d sim = testing_util::SeededBody3d(7, 8.0);
  HiddenMask hidden(sim.recording.num_frames(), 4);
  hidden.HideFrames(0, 200, 260);
  hidden.HideFrames(0, 600, 660);
  const Recording input = ApplyHiddenMask(sim.recording, hidden);
  std::string error;
  const std::string input_path = dir_ + "/refine_input.csv";
  ASSERT_TRUE(WriteMarkerCsv(input, input_path, &error)) << error;
  BodyDefinition definition;
  definition.name = "Sim3d";
  definition.labels = sim.body.labels();
  definition.markers_body_m = sim.body.markers_body_m();
  definition.markers_body_m[0] += Eigen::Vector3d(0.002, -0.002, 0.001);
  const std::string definition_path = dir_ + "/refine_body.json";
  ASSERT_TRUE(WriteBodyDefinition(definition_path, definition, &error)) << error;

  const double noise_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  TrackingJobOptions options;
  options.input = input_path;
  options.output = dir_ + "/refined.csv";
  options.model_name = "constant_velocity_3d";
  options.config.mode = "batch";
  options.config.spatial = true;
  options.config.rate_hz = 0.0;  // the batch's one state per frame
  options.config.marker_noise_stddev_m = noise_m;
  options.selection.body_prefix = "Sim3d";
  options.body_def = definition_path;
  options.threads = 1;
  options.log = log_;
  options.summary = summary_;
  TrackingJobResult result;
  ASSERT_EQ(RunTrackingJob(options, &result, &error), 0) << error;
  ASSERT_EQ(result.estimates.size(), 1u);
  ASSERT_EQ(static_cast<int>(result.estimates[0].size()), input.num_frames());
  const double rmse_m = testing_util::HiddenRmseM(FillFromEstimates(input, hidden, result.estimates[0]),
                                                  hidden, testing_util::TruthMarkers(sim), 3);
  std::printf("body definition 3 mm off, refined by the job's batch: hidden marker %.3f mm\n", 1e3 * rmse_m);
  EXPECT_LT(rmse_m, 2.0 * noise_m);
}

// --mode=batch to a gap-filled C3D with keep_estimates false (as the tools run
// it) turns each estimate into its fills as the batch hands it over, chunk by
// chunk, and keeps none: the same file, bit for bit, the same per-body counts
// and the same summary as the run that keeps every estimate and fills from
// them afterwards. Chunks of 2 s over the 6 s capture, so that the stream
// crosses seams; two threads, so that both bodies stream at once.
TEST_F(TrackingJobTest, StreamedBatchFillWritesTheFileOfTheKeptEstimates) {
  const std::string input = dir_ + "/capture.c3d";
  std::string error;
  ASSERT_TRUE(WriteC3d(capture_.recording, input, C3dWriteOptions(), &error)) << error;
  TrackingJobResult results[2];
  std::string summaries[2];
  std::vector<uint8_t> files[2];
  for (int r = 0; r < 2; ++r) {
    TrackingJobOptions options = Options("batch");
    options.input = input;
    options.config.rate_hz = 0.0;
    options.config.batch.chunk_s = 2.0;
    options.config.batch.overlap_s = 0.5;
    options.output = dir_ + "/filled_" + std::to_string(r) + ".c3d";
    options.threads = 2;
    options.keep_estimates = r == 0;
    ASSERT_EQ(std::fseek(summary_, 0, SEEK_END), 0);
    const long summary_start = std::ftell(summary_);
    ASSERT_EQ(RunTrackingJob(options, &results[r], &error), 0) << error;
    summaries[r] = ReadBack(summary_).substr(static_cast<size_t>(summary_start));
    std::ifstream in(options.output, std::ios::binary);
    files[r].assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const TrackingJobResult& kept = results[0];
  const TrackingJobResult& streamed = results[1];
  ASSERT_EQ(kept.estimates.size(), 2u);
  ASSERT_EQ(streamed.estimates.size(), 2u);
  for (int b = 0; b < 2; ++b) {
    EXPECT_EQ(static_cast<int>(kept.estimates[b].size()), capture_.recording.num_frames()) << b;
    EXPECT_TRUE(streamed.estimates[b].empty()) << b;
  }
  EXPECT_EQ(streamed.frames, kept.frames);
  EXPECT_GT(kept.gap_fill.file.filled, 0);
  EXPECT_EQ(streamed.gap_fill.file.filled, kept.gap_fill.file.filled);
  EXPECT_EQ(streamed.gap_fill.filled_per_body, kept.gap_fill.filled_per_body);
  EXPECT_EQ(streamed.gap_fill.missing_per_body, kept.gap_fill.missing_per_body);
  // Every missing sample of the two bodies is filled (the batch has a pose for
  // every frame).
  EXPECT_EQ(kept.gap_fill.filled_per_body, kept.gap_fill.missing_per_body);
  ASSERT_FALSE(files[0].empty());
  EXPECT_TRUE(files[0] == files[1]) << "the streamed run's file differs";
  // The summaries agree but for the solve times (wall time) and the output's name.
  auto without_solve_times = [](std::string text) {
    const size_t name = text.find("filled_1.c3d");
    if (name != std::string::npos) text.replace(name, 12, "filled_0.c3d");
    std::stringstream in(text);
    std::string kept_lines;
    for (std::string line; std::getline(in, line);) {
      if (line.find("solve time per tick") == std::string::npos) kept_lines += line + "\n";
    }
    return kept_lines;
  };
  EXPECT_NE(summaries[0].find("2 bodies, mode batch"), std::string::npos) << summaries[0];
  EXPECT_EQ(without_solve_times(summaries[1]), without_solve_times(summaries[0]));
}

TEST_F(TrackingJobTest, ThreadsBelowOneAreRefused) {
  for (int threads : {0, -3}) {
    TrackingJobOptions options = Options("ekf");
    options.threads = threads;
    std::string error;
    EXPECT_EQ(RunTrackingJob(options, nullptr, &error), kExitUsage);
    EXPECT_NE(error.find("--threads=" + std::to_string(threads) + ": must be >= 1"), std::string::npos)
        << error;
  }
}

TEST_F(TrackingJobTest, BodiesAllSkipsTheBodyThatCannotBeCalibratedAndNamesIt) {
  TrackingJobOptions options = Options("ekf");
  options.selection.body_prefix.clear();
  options.selection.bodies = "all";
  options.threads = 2;
  TrackingJobResult result;
  std::string error;
  ASSERT_EQ(RunTrackingJob(options, &result, &error), 0) << error;
  ASSERT_EQ(result.bodies.size(), 2u);
  EXPECT_EQ(result.bodies[0].name, "A");
  EXPECT_EQ(result.bodies[1].name, "B");
  const std::string log = ReadBack(log_);
  EXPECT_NE(log.find("note: --bodies=all leaves out 1 label(s) without a 'BODY:' prefix (loose)"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("warning: skipped (--bodies=all): " + input_ + ": body 'C'"), std::string::npos) << log;
}

TEST_F(TrackingJobTest, NamedBodyThatCannotBeCalibratedIsAnError) {
  TrackingJobOptions options = Options("ekf");
  options.selection.body_prefix = "A,C";
  std::string error;
  EXPECT_EQ(RunTrackingJob(options, nullptr, &error), kExitFailure);
  EXPECT_NE(error.find(input_ + ": body 'C'"), std::string::npos) << error;

  options.selection.body_prefix = "A,D";
  EXPECT_EQ(RunTrackingJob(options, nullptr, &error), kExitUsage);
  EXPECT_NE(error.find("'D:'"), std::string::npos) << error;
}

// What the C3D reader recovered from is printed on the log: a capture with two
// points labelled C:M2 tracks A and B and names the renamed point.
TEST_F(TrackingJobTest, ReaderWarningsGoToTheLog) {
  Recording capture;
  std::string error;
  ASSERT_TRUE(ReadMarkerCsv(input_, &capture, &error)) << error;
  const std::string c3d = dir_ + "/repeated_label.c3d";
  ASSERT_TRUE(WriteC3d(capture, c3d, C3dWriteOptions(), &error)) << error;
  std::fstream file(c3d, std::ios::in | std::ios::out | std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  const size_t label = bytes.find("C:M1");
  ASSERT_NE(label, std::string::npos);
  file.seekp(static_cast<std::streamoff>(label));
  file.write("C:M2", 4);
  file.close();
  TrackingJobOptions options = Options("ekf");
  options.input = c3d;
  ASSERT_EQ(RunTrackingJob(options, nullptr, &error), 0) << error;
  const std::string log = ReadBack(log_);
  EXPECT_NE(log.find("mocap_estimator: warning: " + c3d + ": point " +
                     std::to_string(capture.FindLabel("C:M2") + 1) +
                     " repeats the label 'C:M2'"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("read as 'C:M2_2'"), std::string::npos) << log;
}

TEST_F(TrackingJobTest, LiveInputTracksOneBody) {
  TrackingJobOptions options = Options("ekf");
  options.input = "udp://127.0.0.1:9";
  options.layout_from = input_;
  std::string error;
  EXPECT_EQ(RunTrackingJob(options, nullptr, &error), kExitUsage);
  EXPECT_NE(error.find("live mode tracks one body; 2 are selected"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
