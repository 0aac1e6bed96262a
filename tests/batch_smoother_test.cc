// The batch smoother (--mode=batch): gap filling on a simulated 3D body and a
// simulated planar truck against the two-filter smoother and the cubic spline,
// the chunk seams against one unchunked solve, and its refusals.
#include "mocap/estimation/batch_smoother.h"

#include <cmath>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/estimator_factory.h"
#include "mocap/estimation/two_filter_smoother.h"
#include "mocap/eval/nees_study.h"
#include "mocap/eval/reference_fill.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/model/constant_velocity_3d_model.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"
#include "gap_fill_test_util.h"
#include "model_drawn_capture.h"

namespace mocap {
namespace {

using testing_util::HiddenRmseM;
using testing_util::TruthMarkers;
using testing_util::DrawFromTheModel;
using testing_util::FourMarkerBody;
using testing_util::ModelDrawnCapture;
using testing_util::PoseNees;

// The batch on a simulated 3D body (SeededBody3d), with the simulator's marker noise.
EstimatorConfig SpatialBatchConfig() {
  EstimatorConfig config;
  config.mode = "batch";
  config.spatial = true;
  config.marker_noise_stddev_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  return config;
}

// Seen samples are passed through unchanged, as measured; every frame has an estimate.
void ExpectSeenSamplesUnchanged(const Recording& input, const std::vector<Estimate>& estimates) {
  ASSERT_EQ(static_cast<int>(estimates.size()), input.num_frames());
  for (int f = 0; f < input.num_frames(); ++f) {
    EXPECT_NE(estimates[f].status, EstimateStatus::kUninitialized);
    ASSERT_TRUE(estimates[f].covariance_valid) << "frame " << f;
    const Eigen::MatrixXd& P = estimates[f].pose_covariance;
    ASSERT_EQ(P.rows(), P.cols());
    EXPECT_TRUE(P.allFinite());
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(P).info(), Eigen::Success) << "frame " << f;
    for (int m = 0; m < input.num_markers(); ++m) {
      if (!input.IsSeen(f, m)) {
        EXPECT_EQ(estimates[f].marker_source[m], MarkerSource::kPredicted);
        continue;
      }
      EXPECT_EQ(estimates[f].marker_source[m], MarkerSource::kMeasured);
      EXPECT_EQ(estimates[f].marker_world_m[m], input.Position(f, m));
    }
  }
}

// The batch's hidden-marker RMSE below the two-filter smoother's and the
// spline's, and (the seen markers hold the body) within twice the marker noise.
void ExpectBatchBeats(double batch_rmse_m, double smoothed_rmse_m, double spline_rmse_m, double noise_m) {
  EXPECT_LT(batch_rmse_m, smoothed_rmse_m);
  EXPECT_LT(batch_rmse_m, spline_rmse_m);
  EXPECT_LT(batch_rmse_m, 2.0 * noise_m);
}

// The covariance is the solve's linearised posterior. Bodies are drawn from
// the model the batch smooths with (constant_velocity_3d: each step is
// Step(x) [+] w with w ~ N(0, Q), the markers carry the assumed noise) and
// the noise is held (no re-estimation), so the pose NEES of a frame is
// chi-square with 6 dof: over 40 seeds its mean lies in the 95 % band, at a
// seen frame and in the middle of a 0.3 s gap with every marker hidden, whose
// covariance is far larger. (Truth unlike the model is the evaluation's: this
// checks the computation.)
TEST(BatchSmootherTest, CovarianceIsConsistentOnBodiesDrawnFromTheModel) {
  using Model = ConstantVelocity3dModel;
  constexpr int kSeeds = 40, kFrames = 240, kGapFirst = 120, kGapEnd = 150;
  constexpr int kSeenFrame = 60, kGapFrame = 135;
  constexpr double kNoiseM = 0.0005;
  std::vector<Eigen::Vector3d> layout_m;
  const RigidBody body = FourMarkerBody(&layout_m);
  std::string error;
  BatchSmootherOptions<Model> options;
  options.noise_passes = 0;
  options.marker_noise_stddev_m = kNoiseM;
  auto smoother = BatchSmoother<Model>::Create(options, body, &error);
  ASSERT_NE(smoother, nullptr) << error;

  double nees_sum[2] = {0.0, 0.0};
  double position_variance_m2[2] = {0.0, 0.0};
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const ModelDrawnCapture capture = DrawFromTheModel(
        body, layout_m, options.model, kFrames, kNoiseM, seed, [](int) { return 1.0; },
        [](int f, int) { return f >= kGapFirst && f < kGapEnd; });
    std::vector<Estimate> estimates;
    ASSERT_TRUE(smoother->Smooth(capture.recording, &estimates, &error)) << error;
    ASSERT_EQ(smoother->summary().covariance_failures, 0);
    int k = 0;
    for (int f : {kSeenFrame, kGapFrame}) {
      const Estimate& e = estimates[f];
      ASSERT_TRUE(e.covariance_valid) << "seed " << seed << " frame " << f;
      nees_sum[k] += PoseNees(e, capture.truth[f]);
      position_variance_m2[k] += e.pose_covariance.topLeftCorner<3, 3>().trace() / kSeeds;
      ++k;
    }
  }
  const double low = ChiSquareQuantile(0.025, 6 * kSeeds) / kSeeds;
  const double high = ChiSquareQuantile(0.975, 6 * kSeeds) / kSeeds;
  const char* names[2] = {"seen frame", "gap middle"};
  for (int k = 0; k < 2; ++k) {
    const double mean_nees = nees_sum[k] / kSeeds;
    std::printf("%s: mean pose NEES %.2f (band [%.2f, %.2f]), position stddev %.2f mm\n", names[k], mean_nees,
                low, high, 1e3 * std::sqrt(position_variance_m2[k] / 3.0));
    EXPECT_GE(mean_nees, low) << names[k];
    EXPECT_LE(mean_nees, high) << names[k];
  }
  // The gap's covariance is the grown one, not the seen frames' (measured:
  // about 11000 times the variance).
  EXPECT_GT(position_variance_m2[1], 1000.0 * position_variance_m2[0]);
}

// The covariance can be turned off; the estimates are otherwise the same.
TEST(BatchSmootherTest, CovarianceOffLeavesTheEstimates) {
  const SimulatedBody3d sim = testing_util::SeededBody3d(3, 2.0);
  BatchSmootherOptions<ConstantVelocity3dModel> options;
  options.marker_noise_stddev_m = RigidBodySimulator3dOptions().marker_noise_stddev_m;
  std::string error;
  std::vector<Estimate> with, without;
  auto smoother = BatchSmoother<ConstantVelocity3dModel>::Create(options, sim.body, &error);
  ASSERT_NE(smoother, nullptr) << error;
  ASSERT_TRUE(smoother->Smooth(sim.recording, &with, &error)) << error;
  std::printf("%d frames: solves %.1f ms, covariance %.1f ms\n", smoother->summary().frames,
              smoother->summary().solve_ms, smoother->summary().covariance_ms);
  options.compute_covariance = false;
  smoother = BatchSmoother<ConstantVelocity3dModel>::Create(options, sim.body, &error);
  ASSERT_NE(smoother, nullptr) << error;
  ASSERT_TRUE(smoother->Smooth(sim.recording, &without, &error)) << error;
  ASSERT_EQ(with.size(), without.size());
  for (size_t f = 0; f < with.size(); ++f) {
    EXPECT_TRUE(with[f].covariance_valid);
    EXPECT_FALSE(without[f].covariance_valid);
    EXPECT_EQ(with[f].position_world_m, without[f].position_world_m);
    EXPECT_EQ(with[f].marker_world_m, without[f].marker_world_m);
  }
}

// A 4-marker body, one and then two markers hidden for 0.6 s: the batch beats
// the two-filter smoother and the offline spline on the hidden markers.
TEST(BatchSmootherTest, SpatialBodyBeatsTwoFilterSmootherAndSpline) {
  const RigidBodySimulator3dOptions options;  // the noise of SeededBody3d
  const SimulatedBody3d sim = testing_util::SeededBody3d(7, 4.0);
  std::string error;
  for (const std::vector<int>& hidden_markers : {std::vector<int>{0}, std::vector<int>{0, 1}}) {
    SCOPED_TRACE(std::to_string(hidden_markers.size()) + " hidden");
    HiddenMask hidden(sim.recording.num_frames(), 4);
    for (int m : hidden_markers) hidden.HideFrames(m, 200, 260);
    const Recording input = ApplyHiddenMask(sim.recording, hidden);
    EstimatorConfig config;
    config.mode = "window";
    config.spatial = true;
    config.rate_hz = 0.0;
    config.marker_noise_stddev_m = options.marker_noise_stddev_m;
    config.window_3d.max_solve_ms = 1000.0;  // iterations bound the ticks, not the load
    std::vector<Estimate> smoothed, batch;
    ASSERT_TRUE(SmoothOffline(input, config, sim.body, &smoothed, &error)) << error;
    config.mode = "batch";
    BatchSummary summary;
    ASSERT_TRUE(SmoothBatch(input, config, sim.body, &batch, &error, nullptr, &summary)) << error;
    ExpectSeenSamplesUnchanged(input, batch);
    EXPECT_EQ(summary.chunks, 1);
    EXPECT_EQ(summary.solves, 2);  // the configured noise, then the estimated one
    EXPECT_GT(summary.noise_steps, 300);
    // The estimated marker noise is the simulated one (0.5 mm) within 20 %.
    EXPECT_NEAR(summary.marker_noise_m, options.marker_noise_stddev_m, 0.2 * options.marker_noise_stddev_m);

    const auto truth = TruthMarkers(sim);
    const double batch_rmse = HiddenRmseM(FillFromEstimates(input, hidden, batch), hidden, truth, 3);
    const double smoothed_rmse = HiddenRmseM(FillFromEstimates(input, hidden, smoothed), hidden, truth, 3);
    const double spline_rmse = HiddenRmseM(FillSpline(input, hidden, ReferenceFillOptions()), hidden, truth, 3);
    std::printf("3D, %zu hidden: batch %.3f mm, two-filter %.3f mm, spline %.3f mm\n", hidden_markers.size(),
                1e3 * batch_rmse, 1e3 * smoothed_rmse, 1e3 * spline_rmse);
    ExpectBatchBeats(batch_rmse, smoothed_rmse, spline_rmse, options.marker_noise_stddev_m);
  }
}

// The simulated truck with one marker hidden for 2 s: the batch (unicycle
// model, and the truck model with its fitted actuators) beats the two-filter
// smoother (unicycle) and the spline.
TEST(BatchSmootherTest, PlanarTruckBeatsTwoFilterSmootherAndSpline) {
  const TruckSimulation truck = testing_util::SeededTruckDrive();
  const double noise_m = TruckSimulatorOptions().marker_noise_m;
  std::string error;
  HiddenMask hidden(truck.markers.num_frames(), 3);
  hidden.HideFrames(0, 500, 700);
  const Recording input = ApplyHiddenMask(truck.markers, hidden);

  EstimatorConfig config = testing_util::OfflineUnicycleConfig("window");
  config.marker_noise_stddev_m = noise_m;
  std::vector<Estimate> smoothed, batch_unicycle, batch_truck;
  ASSERT_TRUE(SmoothOffline(input, config, truck.body, &smoothed, &error)) << error;
  config.mode = "batch";
  ASSERT_TRUE(SmoothBatch(input, config, truck.body, &batch_unicycle, &error)) << error;
  ExpectSeenSamplesUnchanged(input, batch_unicycle);

  ActuatorFitOptions fit_options;
  fit_options.allow_constant_command = true;
  ActuatorFitResult fit;
  ASSERT_TRUE(FitTruckActuatorModel(input, truck.body, fit_options, &fit, &error)) << error;
  config.model.kind = ProcessModelKind::kTruck;
  config.model.truck.actuator = fit.model;
  ASSERT_TRUE(SmoothBatch(input, config, truck.body, &batch_truck, &error)) << error;
  ExpectSeenSamplesUnchanged(input, batch_truck);

  const double unicycle_rmse =
      HiddenRmseM(FillFromEstimates(input, hidden, batch_unicycle), hidden, truck.marker_world_true_m, 2);
  const double truck_rmse =
      HiddenRmseM(FillFromEstimates(input, hidden, batch_truck), hidden, truck.marker_world_true_m, 2);
  const double smoothed_rmse =
      HiddenRmseM(FillFromEstimates(input, hidden, smoothed), hidden, truck.marker_world_true_m, 2);
  const double spline_rmse =
      HiddenRmseM(FillSpline(input, hidden, ReferenceFillOptions()), hidden, truck.marker_world_true_m, 2);
  std::printf("planar, 1 hidden 2 s: batch unicycle %.3f mm, batch truck %.3f mm, two-filter %.3f mm, "
              "spline %.3f mm\n",
              1e3 * unicycle_rmse, 1e3 * truck_rmse, 1e3 * smoothed_rmse, 1e3 * spline_rmse);
  ExpectBatchBeats(unicycle_rmse, smoothed_rmse, spline_rmse, noise_m);
  ExpectBatchBeats(truck_rmse, smoothed_rmse, spline_rmse, noise_m);
}

// Chunks of 3 s overlapping by 2 s (the default overlap) on a 10 s capture,
// with a gap of two markers across the first seam: every frame equals the
// unchunked solve within 0.05 mm (markers) and 0.6 mrad (orientation; the
// rotation about the line through the two seen markers, which only the prior
// holds, see below). With the layout held, the chunking alone is compared;
// with it refined the unchunked solve refines it jointly in both passes and the
// chunked one holds the mean of its chunks' layouts in the last pass, so the
// two differ by that estimate too.
class BatchSeamTest : public ::testing::TestWithParam<bool> {};

TEST_P(BatchSeamTest, ChunkSeamsMatchOneUnchunkedSolve) {
  const bool refine_layout = GetParam();
  const RigidBodySimulator3dOptions options;  // the noise of SeededBody3d
  const SimulatedBody3d sim = testing_util::SeededBody3d(11, 10.0, {{{0, 1}, 1.8, 0.5}});
  std::string error;
  EstimatorConfig config = SpatialBatchConfig();
  config.batch.refine_layout = refine_layout;
  config.batch.chunk_s = 100.0;
  std::vector<Estimate> whole, chunked;
  BatchSummary whole_summary, chunked_summary;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &whole, &error, nullptr, &whole_summary)) << error;
  config.batch.chunk_s = 3.0;
  int progress_calls = 0;
  const BatchProgress progress = [&progress_calls](int, int, int, int) { ++progress_calls; };
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &chunked, &error, progress, &chunked_summary))
      << error;
  EXPECT_EQ(whole_summary.chunks, 1);
  ASSERT_GE(chunked_summary.chunks, 5);
  EXPECT_EQ(progress_calls, 2 * chunked_summary.chunks);
  ASSERT_EQ(whole.size(), chunked.size());
  // Seen markers are copied from the input in both: compare the poses of every
  // frame, and the markers they place (seen or not).
  double max_position_m = 0.0, max_marker_m = 0.0, max_rotation_rad = 0.0, max_covariance_change = 0.0;
  for (size_t f = 0; f < whole.size(); ++f) {
    max_position_m = std::max(max_position_m, (whole[f].position_world_m - chunked[f].position_world_m).norm());
    for (int m = 0; m < 4; ++m) {
      const Eigen::Vector3d& l = sim.body.marker_body_m(m);
      const Eigen::Vector3d a = whole[f].q_world_body * l + whole[f].position_world_m;
      const Eigen::Vector3d b = chunked[f].q_world_body * l + chunked[f].position_world_m;
      max_marker_m = std::max(max_marker_m, (a - b).norm());
    }
    max_rotation_rad =
        std::max(max_rotation_rad, whole[f].q_world_body.angularDistance(chunked[f].q_world_body));
    // The covariance, from the chunk whose estimate the frame takes, is the
    // unchunked solve's too.
    ASSERT_TRUE(whole[f].covariance_valid && chunked[f].covariance_valid) << "frame " << f;
    max_covariance_change = std::max(
        max_covariance_change, (whole[f].pose_covariance - chunked[f].pose_covariance).norm() /
                                   whole[f].pose_covariance.norm());
  }
  std::printf("chunk seams: max relative pose covariance difference %.2e\n", max_covariance_change);
  EXPECT_LT(max_covariance_change, 0.02);
  std::printf("chunk seams: max position difference %.2e m, marker %.2e m, rotation %.2e rad\n", max_position_m,
              max_marker_m, max_rotation_rad);
  EXPECT_LT(max_position_m, 5e-5);
  EXPECT_LT(max_marker_m, 5e-5);
  // The rotation differs most in the two-marker gap at the seam, about the
  // line through the two seen markers: there only the motion prior holds it,
  // and a free chunk end 1 s away still reaches it (0.43 mrad held, 0.46
  // refined, with the intensity the likelihood sets; 0.03 mm at the markers).
  EXPECT_LT(max_rotation_rad, 6e-4);
  // One prior for every chunk, from the same frames (the refined layouts of
  // the first pass differ a little: the chunks' mean against the joint one).
  EXPECT_NEAR(chunked_summary.likelihood_factor, whole_summary.likelihood_factor,
              0.01 * whole_summary.likelihood_factor);
  EXPECT_EQ(chunked_summary.likelihood_frames, whole_summary.likelihood_frames);
  EXPECT_EQ(whole_summary.layout_refined, refine_layout);
  EXPECT_EQ(chunked_summary.layout_refined, refine_layout);
  // The gap across the seam is filled as well as without chunks: at the noise.
  double sum = 0.0;
  int n = 0;
  for (int f = 0; f < sim.recording.num_frames(); ++f) {
    for (int m : {0, 1}) {
      if (sim.recording.IsSeen(f, m)) continue;
      sum += (chunked[f].marker_world_m[m] - sim.truth[f].marker_world_m[m]).squaredNorm();
      ++n;
    }
  }
  ASSERT_EQ(n, 100);
  EXPECT_LT(std::sqrt(sum / n), 2.0 * options.marker_noise_stddev_m);
}

// A calibration with one marker 3 mm off (as from few or noisy frames): held,
// the batch places that marker 3 mm off wherever it is hidden; refined with
// the markers of every frame (refine_layout, the default), the layout returns
// to the truth and the fill to the noise. In one chunk and in several.

INSTANTIATE_TEST_SUITE_P(LayoutHeldAndRefined, BatchSeamTest, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return std::string(info.param ? "Refined" : "Held");
                         });

TEST(BatchSmootherTest, RefinedLayoutUndoesABadCalibration) {
  const RigidBodySimulator3dOptions options;  // the noise of SeededBody3d
  const SimulatedBody3d sim = testing_util::SeededBody3d(7, 8.0);
  std::vector<Eigen::Vector3d> layout = sim.body.markers_body_m();
  const Eigen::Vector3d offset_m(0.002, -0.002, 0.001);  // 3 mm
  layout[0] += offset_m;
  RigidBody miscalibrated;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout(sim.body.labels(), layout, &miscalibrated, &error)) << error;
  HiddenMask hidden(sim.recording.num_frames(), 4);
  hidden.HideFrames(0, 200, 260);
  hidden.HideFrames(0, 600, 660);
  const Recording input = ApplyHiddenMask(sim.recording, hidden);
  const auto truth = TruthMarkers(sim);
  EstimatorConfig config = SpatialBatchConfig();
  for (const double chunk_s : {100.0, 3.0}) {
    SCOPED_TRACE("chunk " + std::to_string(chunk_s) + " s");
    config.batch.chunk_s = chunk_s;
    std::vector<Estimate> held, refined;
    BatchSummary held_summary, refined_summary;
    config.batch.refine_layout = false;
    ASSERT_TRUE(SmoothBatch(input, config, miscalibrated, &held, &error, nullptr, &held_summary)) << error;
    config.batch.refine_layout = true;
    ASSERT_TRUE(SmoothBatch(input, config, miscalibrated, &refined, &error, nullptr, &refined_summary)) << error;
    EXPECT_FALSE(held_summary.layout_refined);
    EXPECT_EQ(held_summary.layout_change_m, 0.0);
    EXPECT_TRUE(refined_summary.layout_refined);
    ExpectSeenSamplesUnchanged(input, refined);
    const double held_rmse = HiddenRmseM(FillFromEstimates(input, hidden, held), hidden, truth, 3);
    const double refined_rmse = HiddenRmseM(FillFromEstimates(input, hidden, refined), hidden, truth, 3);
    std::printf("chunk %.0f s (%d chunks): hidden marker held %.3f mm, refined %.3f mm, layout moved %.3f mm\n",
                chunk_s, refined_summary.chunks, 1e3 * held_rmse, 1e3 * refined_rmse,
                1e3 * refined_summary.layout_change_m);
    // Held: the 3 mm calibration error, less what the pose absorbs (the other
    // three markers hold the pose; the gauge shares the error over the body).
    EXPECT_GT(held_rmse, 1.5e-3);
    EXPECT_LT(refined_rmse, 2.0 * options.marker_noise_stddev_m);
    // The refined layout has the true shape: every inter-marker distance within
    // 0.1 mm of the truth (the calibration was 3 mm off in some). The gauge
    // shares the correction over the markers, so each moves by less than 3 mm.
    ASSERT_EQ(refined_summary.layout_body_m.size(), 4u);
    double held_distance_error_m = 0.0, refined_distance_error_m = 0.0;
    for (int i = 0; i < 4; ++i) {
      for (int j = i + 1; j < 4; ++j) {
        const double truth_m = sim.body.distance_m(i, j);
        held_distance_error_m = std::max(held_distance_error_m, std::abs(miscalibrated.distance_m(i, j) - truth_m));
        refined_distance_error_m = std::max(
            refined_distance_error_m,
            std::abs((refined_summary.layout_body_m[i] - refined_summary.layout_body_m[j]).norm() - truth_m));
      }
    }
    std::printf("largest distance error: calibration %.3f mm, refined %.3f mm\n", 1e3 * held_distance_error_m,
                1e3 * refined_distance_error_m);
    EXPECT_GT(held_distance_error_m, 2e-3);
    EXPECT_LT(refined_distance_error_m, 1e-4);
    EXPECT_GT(refined_summary.layout_change_m, 0.0);
    EXPECT_LT(refined_summary.layout_change_m, offset_m.norm());
    // The marker noise re-estimated between passes, under the refined layout
    // (with several chunks: each chunk's residuals under the layout it was
    // solved with), is what the true layout gives; held, the calibration
    // error inflates it. (Even with the true layout it reads about 18 % above
    // the simulated noise, a bias not examined here; a likely cause: the
    // residuals are taken at the smoothed poses, which the motion prior holds
    // off the per-frame fits, while the poses' degrees of freedom are
    // subtracted as if each frame were fitted alone.)
    std::vector<Estimate> exact;
    BatchSummary exact_summary;
    config.batch.refine_layout = false;
    ASSERT_TRUE(SmoothBatch(input, config, sim.body, &exact, &error, nullptr, &exact_summary)) << error;
    std::printf("marker noise: simulated %.3f mm; true layout %.3f mm, held %.3f mm, refined %.3f mm\n",
                1e3 * options.marker_noise_stddev_m, 1e3 * exact_summary.marker_noise_m,
                1e3 * held_summary.marker_noise_m, 1e3 * refined_summary.marker_noise_m);
    EXPECT_NEAR(exact_summary.marker_noise_m, options.marker_noise_stddev_m, 0.2 * options.marker_noise_stddev_m);
    EXPECT_NEAR(refined_summary.marker_noise_m, exact_summary.marker_noise_m, 0.05 * exact_summary.marker_noise_m);
    EXPECT_GT(held_summary.marker_noise_m, 1.5 * exact_summary.marker_noise_m);
  }
}

// The per-component moments of smoothed process residuals set the shape of
// the intensity but not its level: they are biased (low where dense markers
// explain most of a step's noise away; on these simulated bodies, high). The
// likelihood of the seen markers sets the level. Every marker hidden for
// 0.25 s, three times, on three seeds: the factor is inside its search range,
// and the bridged gaps are filled better than with the moments alone and no
// worse than by the spline.
TEST(BatchSmootherTest, LikelihoodSetsTheIntensityLevel) {
  const RigidBodySimulator3dOptions options;  // the noise of SeededBody3d
  double moments_sum_m2 = 0.0, likelihood_sum_m2 = 0.0, spline_sum_m2 = 0.0;
  for (const uint64_t seed : {3u, 7u, 11u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const SimulatedBody3d sim = testing_util::SeededBody3d(seed, 6.0);
    HiddenMask hidden(sim.recording.num_frames(), 4);
    for (const int first : {150, 300, 450}) {
      for (int m = 0; m < 4; ++m) hidden.HideFrames(m, first, first + 25);
    }
    const Recording input = ApplyHiddenMask(sim.recording, hidden);
    const auto truth = TruthMarkers(sim);
    EstimatorConfig config = SpatialBatchConfig();
    std::string error;
    std::vector<Estimate> moments, likelihood;
    BatchSummary moments_summary, likelihood_summary;
    config.batch.intensity_by_likelihood = false;
    ASSERT_TRUE(SmoothBatch(input, config, sim.body, &moments, &error, nullptr, &moments_summary)) << error;
    config.batch.intensity_by_likelihood = true;
    ASSERT_TRUE(SmoothBatch(input, config, sim.body, &likelihood, &error, nullptr, &likelihood_summary))
        << error;
    ExpectSeenSamplesUnchanged(input, likelihood);
    EXPECT_EQ(moments_summary.likelihood_factor, 1.0);
    EXPECT_EQ(moments_summary.likelihood_frames, 0);
    EXPECT_EQ(likelihood_summary.likelihood_frames, input.num_frames());  // 6 s < likelihood_s
    EXPECT_GT(likelihood_summary.likelihood_factor, 0.03);  // not at the edges of [1e-2, 1e4]
    EXPECT_LT(likelihood_summary.likelihood_factor, 3e3);
    EXPECT_NEAR(likelihood_summary.process_noise_scale.norm(),
                likelihood_summary.likelihood_factor * moments_summary.process_noise_scale.norm(),
                1e-9 * likelihood_summary.process_noise_scale.norm());
    const double moments_rmse = HiddenRmseM(FillFromEstimates(input, hidden, moments), hidden, truth, 3);
    const double likelihood_rmse = HiddenRmseM(FillFromEstimates(input, hidden, likelihood), hidden, truth, 3);
    const double spline_rmse = HiddenRmseM(FillSpline(input, hidden, ReferenceFillOptions()), hidden, truth, 3);
    std::printf("seed %d: factor %.2f, all hidden 0.25 s: moments %.3f mm, likelihood %.3f mm, spline %.3f mm\n",
                static_cast<int>(seed), likelihood_summary.likelihood_factor, 1e3 * moments_rmse,
                1e3 * likelihood_rmse, 1e3 * spline_rmse);
    moments_sum_m2 += moments_rmse * moments_rmse;
    likelihood_sum_m2 += likelihood_rmse * likelihood_rmse;
    spline_sum_m2 += spline_rmse * spline_rmse;
  }
  EXPECT_LT(likelihood_sum_m2, 0.8 * 0.8 * moments_sum_m2);  // 20 % lower RMSE
  EXPECT_LT(likelihood_sum_m2, 1.05 * 1.05 * spline_sum_m2);
}

// Every chunk starts from the same initialisation, frame by frame, whatever
// its bounds: the pose fits, interpolated on the manifold through a gap where
// every marker is hidden, held before the first and after the last fit. Each
// chunk makes its own from the fits of its frames (no state per frame of the
// capture is kept), so ranges that start or end in a gap, on a fitted frame or
// at the capture's ends must give bit for bit the whole capture's values.
TEST(BatchSmootherTest, EveryChunkStartsFromTheWholeCapturesInitialisation) {
  using Model = ConstantVelocity3dModel;
  using Smoother = BatchSmoother<Model>;
  const SimulatedBody3d sim = testing_util::SeededBody3d(8, 4.0);
  const int n = sim.recording.num_frames();
  HiddenMask hidden(n, sim.recording.num_markers());
  for (int m = 0; m < sim.recording.num_markers(); ++m) {
    hidden.HideFrames(m, 0, 30);         // no fit before frame 30
    hidden.HideFrames(m, 150, 200);      // a gap: frames 150..199
    hidden.HideFrames(m, n - 20, n);     // none after frame n - 21
  }
  const Recording input = ApplyHiddenMask(sim.recording, hidden);
  BatchSmootherOptions<Model> options;
  std::string error;
  std::unique_ptr<Smoother> smoother = Smoother::Create(options, sim.body, &error);
  ASSERT_TRUE(smoother != nullptr) << error;
  const std::vector<Smoother::StateVector> whole = smoother->Initialization(input, 0, n);
  ASSERT_EQ(static_cast<int>(whole.size()), n);
  // The fits at the gap's ends, and the values the interpolation and the holds must give.
  auto fit = [&](int f) {
    Smoother::StateVector x = Smoother::StateVector::Zero();
    double rms_m = 0.0;
    EXPECT_TRUE(Model::FitPose(sim.body, input.FrameAt(f), x.data(), &rms_m, &error)) << error;
    return x;
  };
  const Smoother::StateVector before = fit(149), after = fit(200);
  EXPECT_EQ(whole[149], before);
  EXPECT_EQ(whole[200], after);
  EXPECT_EQ(whole[0], fit(30));
  EXPECT_EQ(whole[n - 1], fit(n - 21));
  Smoother::TangentVector d;
  Model::Minus(after.data(), before.data(), d.data());
  const double alpha = (input.time_s(175) - input.time_s(149)) / (input.time_s(200) - input.time_s(149));
  const Smoother::TangentVector step = alpha * d;
  Smoother::StateVector middle;
  Model::Plus(before.data(), step.data(), middle.data());
  EXPECT_EQ(whole[175], middle);
  EXPECT_GT((whole[175] - before).norm(), 1e-3) << "the gap's middle is interpolated, not held";
  for (const auto& [first, end] : std::vector<std::pair<int, int>>{
           {0, 40}, {10, 160}, {149, 201}, {150, 200}, {160, 190}, {175, 176}, {199, n}, {n - 25, n}, {0, n}}) {
    SCOPED_TRACE("frames " + std::to_string(first) + ".." + std::to_string(end));
    const std::vector<Smoother::StateVector> chunk = smoother->Initialization(input, first, end);
    ASSERT_EQ(static_cast<int>(chunk.size()), end - first);
    for (int f = first; f < end; ++f) ASSERT_EQ(chunk[f - first], whole[f]) << "frame " << f;
  }
}

// A capture longer than likelihood_s (30 s): the likelihood is taken over ten
// spans of 3 s spread over it, whatever the chunks.
TEST(BatchSmootherTest, LikelihoodSpansSpreadOverALongCapture) {
  const SimulatedBody3d sim = testing_util::SeededBody3d(5, 40.0);
  EstimatorConfig config = SpatialBatchConfig();
  std::string error;
  std::vector<Estimate> whole, chunked;
  BatchSummary whole_summary, chunked_summary;
  config.batch.chunk_s = 100.0;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &whole, &error, nullptr, &whole_summary)) << error;
  config.batch.chunk_s = 10.0;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &chunked, &error, nullptr, &chunked_summary)) << error;
  EXPECT_EQ(whole_summary.chunks, 1);
  EXPECT_GT(chunked_summary.chunks, 3);
  // 10 spans of 3 s at 100 Hz.
  EXPECT_EQ(whole_summary.likelihood_frames, 3000);
  EXPECT_EQ(chunked_summary.likelihood_frames, whole_summary.likelihood_frames);
  EXPECT_NEAR(chunked_summary.likelihood_factor, whole_summary.likelihood_factor,
              1e-3 * whole_summary.likelihood_factor);
  EXPECT_GT(whole_summary.likelihood_factor, 0.03);  // not at the edges of [1e-2, 1e4]
  EXPECT_LT(whole_summary.likelihood_factor, 3e3);
  // The spans are spread: with likelihood_s 3 s (one span of 0.3 s every 4 s)
  // the factor is taken over 10 x 30 frames.
  config.batch.likelihood_s = 3.0;
  BatchSummary short_summary;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &chunked, &error, nullptr, &short_summary)) << error;
  EXPECT_EQ(short_summary.likelihood_frames, 300);
  config.batch.likelihood_s = 0.0;
  EXPECT_FALSE(SmoothBatch(sim.recording, config, sim.body, &whole, &error)) << "likelihood_s 0 accepted";
  EXPECT_NE(error.find("likelihood_s"), std::string::npos) << error;
}

// Local levels (intensity_bandwidth_s): a body drawn from constant_velocity_3d
// whose intensity (the variance of its process noise) is 0.01 times the
// model's in the first 2 s and the model's own in the last 2 s, every marker
// hidden for 0.3 s in the middle of each half, the noise re-estimated (one
// pass). One level for the capture sits between the halves: too rough a
// bridge in the slow gap and too large a covariance there, too small a
// covariance in the fast gap. The local levels follow the halves (their range
// spans more than a factor 20), fill the slow gap better over 20 seeds (by
// more than 10 %) and the fast one no worse (a tie, within 2 %);
// their pose NEES in the fast gap is inside the 95 % band, where the one
// level's is above it, and in the slow gap (below the band with either) more
// than twice the one level's.
TEST(BatchSmootherTest, LocalLevelsFollowAnIntensityThatChanges) {
  using Model = ConstantVelocity3dModel;
  constexpr int kSeeds = 20, kFrames = 400, kHalf = 200, kGapFrames = 30;
  constexpr int kGapFirst[2] = {85, 285};
  constexpr double kNoiseM = 0.0005;
  constexpr double kIntensity[2] = {0.01, 1.0};
  std::vector<Eigen::Vector3d> layout_m;
  const RigidBody body = FourMarkerBody(&layout_m);
  std::string error;
  BatchSmootherOptions<Model> options;
  options.marker_noise_stddev_m = kNoiseM;
  std::unique_ptr<BatchSmoother<Model>> smoothers[2];
  for (int local = 0; local < 2; ++local) {
    options.intensity_bandwidth_s = local == 1 ? 0.5 : 0.0;
    smoothers[local] = BatchSmoother<Model>::Create(options, body, &error);
    ASSERT_NE(smoothers[local], nullptr) << error;
  }
  // [one level, local levels][slow gap, fast gap]
  double squared_m2[2][2] = {{0.0, 0.0}, {0.0, 0.0}};
  int samples[2] = {0, 0};
  double nees_sum[2][2] = {{0.0, 0.0}, {0.0, 0.0}};
  double range_log10[2] = {0.0, 0.0};  // of the local levels: mean and largest, decades
  const auto in_gap = [&kGapFirst](int f, int) {
    for (int g = 0; g < 2; ++g) {
      if (f >= kGapFirst[g] && f < kGapFirst[g] + kGapFrames) return true;
    }
    return false;
  };
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const ModelDrawnCapture capture = DrawFromTheModel(
        body, layout_m, options.model, kFrames, kNoiseM, 100 + seed,
        [&kIntensity](int f) { return kIntensity[f >= kHalf]; }, in_gap);
    for (int local = 0; local < 2; ++local) {
      std::vector<Estimate> estimates;
      ASSERT_TRUE(smoothers[local]->Smooth(capture.recording, &estimates, &error)) << error;
      const BatchSummary& summary = smoothers[local]->summary();
      if (local == 1) {
        EXPECT_GT(summary.local_factor_max, 20.0 * summary.local_factor_min) << "seed " << seed;
        const double decades = std::log10(summary.local_factor_max / summary.local_factor_min);
        range_log10[0] += decades / kSeeds;
        range_log10[1] = std::max(range_log10[1], decades);
      }
      for (int g = 0; g < 2; ++g) {
        for (int f = kGapFirst[g]; f < kGapFirst[g] + kGapFrames; ++f) {
          for (int i = 0; i < body.num_markers(); ++i) {
            squared_m2[local][g] += (estimates[f].marker_world_m[i] - capture.truth_m[f][i]).squaredNorm();
          }
          if (local == 0) ++samples[g];
        }
        const int middle = kGapFirst[g] + kGapFrames / 2;
        ASSERT_TRUE(estimates[middle].covariance_valid);
        nees_sum[local][g] += PoseNees(estimates[middle], capture.truth[middle]) / kSeeds;
      }
    }
  }
  const char* names[2] = {"one level", "local levels"};
  double rmse_m[2][2];
  for (int local = 0; local < 2; ++local) {
    for (int g = 0; g < 2; ++g) {
      rmse_m[local][g] = std::sqrt(squared_m2[local][g] / (samples[g] * body.num_markers()));
    }
    std::printf("%s: hidden RMSE slow gap %.3f mm, fast gap %.3f mm; mean pose NEES %.2f, %.2f\n", names[local],
                1e3 * rmse_m[local][0], 1e3 * rmse_m[local][1], nees_sum[local][0], nees_sum[local][1]);
  }
  // Measured: one level 4.86 / 30.48 mm, NEES 0.53 / 14.05; local levels
  // 4.03 / 30.28 mm, NEES 3.50 / 6.53 (the slow half's level is still pulled
  // up by the fast half's frames within the kernel: its covariance too large).
  const double low = ChiSquareQuantile(0.025, 6 * kSeeds) / kSeeds;
  const double high = ChiSquareQuantile(0.975, 6 * kSeeds) / kSeeds;
  std::printf("95 %% band of the mean NEES: [%.2f, %.2f]; local levels' range: mean %.2f, largest %.2f decades\n",
              low, high, range_log10[0], range_log10[1]);
  EXPECT_LT(rmse_m[1][0], 0.9 * rmse_m[0][0]) << "slow gap";
  EXPECT_LT(rmse_m[1][1], 1.02 * rmse_m[0][1]) << "fast gap";
  EXPECT_GT(nees_sum[0][1], high) << "one level: too small a covariance in the fast gap";
  EXPECT_GE(nees_sum[1][1], low) << "local levels, fast gap";
  EXPECT_LE(nees_sum[1][1], high) << "local levels, fast gap";
  EXPECT_LT(nees_sum[0][0], low) << "one level: too large a covariance in the slow gap";
  EXPECT_GT(nees_sum[1][0], 2.0 * nees_sum[0][0]) << "local levels, slow gap";
}

// Where the likelihood cannot tell the intensities apart, the factor stays 1
// (the moments as they are), not the edge of its search range: spans of one
// frame each (likelihood_s 0.1 s on a 40 s capture: ten spans of 10 ms at
// 100 Hz) have no prediction step, so lambda changes nothing.
TEST(BatchSmootherTest, LikelihoodFactorIsOneWhereTheMarkersCannotTellIt) {
  const SimulatedBody3d sim = testing_util::SeededBody3d(5, 40.0);
  EstimatorConfig config = SpatialBatchConfig();
  config.batch.likelihood_s = 0.1;  // ten spans of one frame each
  std::string error;
  std::vector<Estimate> estimates;
  BatchSummary summary;
  ASSERT_TRUE(SmoothBatch(sim.recording, config, sim.body, &estimates, &error, nullptr, &summary)) << error;
  EXPECT_EQ(summary.likelihood_frames, 0);  // not used
  EXPECT_EQ(summary.likelihood_factor, 1.0);
  EXPECT_GT(summary.noise_steps, 3000);
}

TEST(BatchSmootherTest, RefusesBadOptionsAndInput) {
  const SimulatedBody3d sim = testing_util::SeededBody3d(1, 1.0);
  std::string error;
  EstimatorConfig config;
  config.mode = "batch";
  config.spatial = true;
  std::vector<Estimate> estimates;
  config.batch.overlap_s = 30.0;  // not below chunk_s
  EXPECT_FALSE(SmoothBatch(sim.recording, config, sim.body, &estimates, &error));
  EXPECT_NE(error.find("overlap_s < chunk_s"), std::string::npos) << error;
  config.batch = BatchOptions();
  config.batch.noise_passes = -1;
  EXPECT_FALSE(config.IsValid(&error));
  EXPECT_NE(error.find("noise_passes"), std::string::npos) << error;
  config.batch = BatchOptions();
  config.batch.intensity_bandwidth_s = -0.5;
  EXPECT_FALSE(config.IsValid(&error));
  EXPECT_NE(error.find("intensity_bandwidth_s"), std::string::npos) << error;
  config.batch = BatchOptions();
  config.batch.distance_stddev_m = 0.0;
  EXPECT_FALSE(config.IsValid(&error));
  EXPECT_NE(error.find("distance_stddev_m"), std::string::npos) << error;
  config.batch = BatchOptions();
  // The recording of another body.
  EXPECT_FALSE(SmoothBatch(sim.recording.SelectMarkers({0, 1, 2}), config, sim.body, &estimates, &error));
  EXPECT_NE(error.find("markers"), std::string::npos) << error;
  // No frame with the three markers a spatial fit needs.
  HiddenMask hidden(sim.recording.num_frames(), 4);
  for (int m : {0, 1}) hidden.HideFrames(m, 0, sim.recording.num_frames());
  EXPECT_FALSE(SmoothBatch(ApplyHiddenMask(sim.recording, hidden), config, sim.body, &estimates, &error));
  EXPECT_NE(error.find("no frame has the 3 markers"), std::string::npos) << error;
  // Batch is not a per-tick estimator.
  EXPECT_EQ(CreateEstimator(config, sim.body, &error), nullptr);
  EXPECT_NE(error.find("not tick by tick"), std::string::npos) << error;
  // The truck model without controls.
  config.spatial = false;
  config.model.kind = ProcessModelKind::kTruck;
  const RigidBody truck_body = SimulatedTruckBody();
  Recording planar({"truck:M1", "truck:M2", "truck:M3"}, 100.0);
  for (int f = 0; f < 10; ++f) {
    planar.AddFrame(0.01 * f);
    for (int m = 0; m < 3; ++m) planar.SetPosition(f, m, truck_body.marker_body_m(m));
  }
  EXPECT_FALSE(SmoothBatch(planar, config, truck_body, &estimates, &error));
  EXPECT_NE(error.find("controls"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
