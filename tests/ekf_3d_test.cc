#include "mocap/estimation/ekf.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace {

// Wilson-Hilferty approximation of the chi-square quantile (dof k, normal quantile z).
double Chi2Quantile(double k, double z) {
  const double a = 2.0 / (9.0 * k);
  return k * std::pow(1.0 - a + z * std::sqrt(a), 3);
}

// The pose error (position m, rotation rad in the estimate's body frame) of an estimate.
Eigen::Matrix<double, 6, 1> PoseError(const Estimate& e, const SpatialState& truth) {
  Eigen::Matrix<double, 6, 1> error;
  error.head<3>() = truth.position_world_m - e.position_world_m;
  error.tail<3>() = QuaternionLog(Eigen::Quaterniond(e.q_world_body.conjugate() * truth.q_world_body));
  return error;
}

SimulatedBody3d Simulate(const RigidBodySimulator3dOptions& options) {
  SimulatedBody3d sim;
  std::string error;
  EXPECT_TRUE(SimulateRigidBody3d(options, &sim, &error)) << error;
  return sim;
}

SpatialEkf::Options TestOptions() {
  SpatialEkf::Options options;
  options.marker_noise_stddev_m = 0.0005;
  return options;
}

std::vector<Estimate> RunEstimator(Estimator* estimator, const SimulatedBody3d& sim) {
  std::vector<Estimate> estimates;
  for (int f = 0; f < sim.recording.num_frames(); ++f) {
    estimates.push_back(estimator->Update({sim.recording.FrameAt(f)}, sim.recording.time_s(f)));
  }
  return estimates;
}

TEST(Ekf3dTest, CreateValidatesOptionsAndBody) {
  std::string error;
  RigidBody body;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"},
                                    {Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(0, 0.1, 0),
                                     Eigen::Vector3d(0, 0, 0.1)},
                                    &body, &error));
  SpatialEkf::Options options = TestOptions();
  EXPECT_NE(SpatialEkf::Create(options, body, &error), nullptr) << error;
  options.gate_chi2 = -1.0;
  EXPECT_EQ(SpatialEkf::Create(options, body, &error), nullptr);
  EXPECT_NE(error.find("gate_chi2"), std::string::npos) << error;
  options = TestOptions();
  options.model.linear_acceleration_noise_mps2_sqrt_s = 0.0;
  EXPECT_EQ(SpatialEkf::Create(options, body, &error), nullptr);
  RigidBody two;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b"}, {Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(0, 0.1, 0)},
                                    &two, &error));
  EXPECT_EQ(SpatialEkf::Create(TestOptions(), two, &error), nullptr);
  EXPECT_NE(error.find("3 markers"), std::string::npos) << error;
}

TEST(Ekf3dTest, InitialisesOnlyFromThreeMarkers) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.5;
  sim_options.occlusions = {{{2, 3}, 0.0, 0.1}};  // only 2 markers seen at first
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto ekf = SpatialEkf::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(ekf, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(ekf.get(), sim);
  EXPECT_EQ(estimates[0].status, EstimateStatus::kUninitialized);
  EXPECT_EQ(estimates[5].status, EstimateStatus::kUninitialized);
  EXPECT_EQ(estimates[5].marker_source[0], MarkerSource::kMeasured);
  EXPECT_EQ(estimates[10].status, EstimateStatus::kTracking);
  EXPECT_LT((estimates[10].position_world_m - sim.truth[10].state.position_world_m).norm(), 0.002);
}

TEST(Ekf3dTest, TracksAndPredictsHiddenMarkers) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 3;
  sim_options.num_markers = 5;
  sim_options.duration_s = 8.0;
  // One marker hidden 2 s; two markers hidden 1 s; all but one hidden 0.3 s.
  sim_options.occlusions = {{{0}, 1.0, 2.0}, {{1, 2}, 3.5, 1.0}, {{0, 1, 2, 3}, 5.5, 0.3}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto ekf = SpatialEkf::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(ekf, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(ekf.get(), sim);
  double position_sq = 0.0, rotation_sq = 0.0;
  int count = 0;
  double hidden_sq[3] = {0, 0, 0};
  int hidden_count[3] = {0, 0, 0};
  for (size_t f = 50; f < estimates.size(); ++f) {
    const Estimate& e = estimates[f];
    ASSERT_EQ(e.status, EstimateStatus::kTracking) << "frame " << f;
    const Eigen::Matrix<double, 6, 1> err = PoseError(e, sim.truth[f].state);
    position_sq += err.head<3>().squaredNorm();
    rotation_sq += err.tail<3>().squaredNorm();
    ++count;
    const double t = sim.truth[f].time_s;
    const int gap = t >= 1.0 && t < 3.0 ? 0 : (t >= 3.5 && t < 4.5 ? 1 : (t >= 5.5 && t < 5.8 ? 2 : -1));
    for (int i = 0; i < sim.body.num_markers(); ++i) {
      if (e.marker_source[i] != MarkerSource::kPredicted) continue;
      ASSERT_GE(gap, 0) << "marker " << i << " predicted outside a gap at frame " << f;
      hidden_sq[gap] += (e.marker_world_m[i] - sim.truth[f].marker_world_m[i]).squaredNorm();
      ++hidden_count[gap];
    }
  }
  const double position_rmse = std::sqrt(position_sq / count);
  const double rotation_rmse = std::sqrt(rotation_sq / count);
  EXPECT_LT(position_rmse, 0.0008);
  EXPECT_LT(rotation_rmse, 0.008);
  ASSERT_GT(hidden_count[0], 0);
  ASSERT_GT(hidden_count[1], 0);
  ASSERT_GT(hidden_count[2], 0);
  const double rmse_one = std::sqrt(hidden_sq[0] / hidden_count[0]);
  const double rmse_two = std::sqrt(hidden_sq[1] / hidden_count[1]);
  const double rmse_four = std::sqrt(hidden_sq[2] / hidden_count[2]);
  // Four (then three) markers seen: the pose is a rigid fit.
  EXPECT_LT(rmse_one, 0.0015);
  EXPECT_LT(rmse_two, 0.002);
  // One marker seen for 0.3 s: the rotation is dead-reckoned.
  EXPECT_LT(rmse_four, 0.02);
  RecordProperty("hidden_rmse_mm_one", std::to_string(1e3 * rmse_one));
  RecordProperty("hidden_rmse_mm_four", std::to_string(1e3 * rmse_four));
}

// Monte Carlo NEES of the 6-dof pose, averaged over M seeded runs at each
// instant, inside its two-sided 95% chi-square bounds.
TEST(Ekf3dTest, PoseNeesIsConsistent) {
  constexpr int kRuns = 25;
  constexpr int kFirstFrame = 100;
  constexpr int kFrames = 400;
  std::vector<double> anees(kFrames, 0.0);
  for (int run = 0; run < kRuns; ++run) {
    RigidBodySimulator3dOptions sim_options;
    sim_options.seed = 100 + run;
    sim_options.duration_s = (kFrames - 1) / sim_options.rate_hz;
    // Gaps make the covariance move: the consistency must hold through them.
    // (Longer two-marker gaps, 0.5 s at this motion, end with the unobserved
    // rotation overconfident: the EKF's linearisation gains spurious
    // information about it; see docs/formulation_3d.md.)
    sim_options.occlusions = {{{0, 1}, 1.5, 0.25}, {{1, 2, 3}, 2.5, 0.15}};
    const SimulatedBody3d sim = Simulate(sim_options);
    std::string error;
    auto ekf = SpatialEkf::Create(TestOptions(), sim.body, &error);
    ASSERT_NE(ekf, nullptr) << error;
    const std::vector<Estimate> estimates = RunEstimator(ekf.get(), sim);
    ASSERT_EQ(static_cast<int>(estimates.size()), kFrames);
    for (int f = kFirstFrame; f < kFrames; ++f) {
      ASSERT_TRUE(estimates[f].covariance_valid);
      const Eigen::Matrix<double, 6, 1> err = PoseError(estimates[f], sim.truth[f].state);
      const Eigen::Matrix<double, 6, 6> P = estimates[f].pose_covariance;
      anees[f] += err.dot(P.ldlt().solve(err)) / kRuns;
    }
  }
  const double lower = Chi2Quantile(6.0 * kRuns, -1.959964) / kRuns;
  const double upper = Chi2Quantile(6.0 * kRuns, 1.959964) / kRuns;
  int inside = 0;
  double mean = 0.0;
  for (int f = kFirstFrame; f < kFrames; ++f) {
    inside += anees[f] >= lower && anees[f] <= upper;
    mean += anees[f];
  }
  const int n = kFrames - kFirstFrame;
  mean /= n;
  RecordProperty("mean_anees", std::to_string(mean));
  // The instants are strongly correlated in time, so the fraction inside is
  // noisy; 0.75 of them (79% on these seeds, mean 5.35 for 6 dof).
  EXPECT_GE(inside, static_cast<int>(0.75 * n))
      << "ANEES inside [" << lower << ", " << upper << "] at " << inside << " of " << n
      << " instants; mean " << mean;
  EXPECT_GT(mean, lower);
  EXPECT_LT(mean, upper);
}

// Two markers seen: the rotation about the line through them is unobserved;
// its variance grows and becomes the dominant direction of the rotation
// covariance, while the other two stay small. One marker: position only.
TEST(Ekf3dTest, UnobservedRotationShowsInTheCovariance) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 11;
  sim_options.num_markers = 4;
  sim_options.duration_s = 4.0;
  sim_options.occlusions = {{{2, 3}, 1.0, 1.0}, {{1, 2, 3}, 2.5, 1.0}};
  const SimulatedBody3d sim = Simulate(sim_options);
  std::string error;
  auto ekf = SpatialEkf::Create(TestOptions(), sim.body, &error);
  ASSERT_NE(ekf, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(ekf.get(), sim);
  const Eigen::Vector3d line_body =
      (sim.body.marker_body_m(1) - sim.body.marker_body_m(0)).normalized();
  auto rotation_block = [&](int f) -> Eigen::Matrix3d {
    return estimates[f].pose_covariance.bottomRightCorner<3, 3>();
  };
  const Eigen::Matrix3d before = rotation_block(99);
  const Eigen::Matrix3d early = rotation_block(105);
  const Eigen::Matrix3d late = rotation_block(199);
  const double along_before = line_body.dot(before * line_body);
  const double along_early = line_body.dot(early * line_body);
  const double along_late = line_body.dot(late * line_body);
  EXPECT_GT(along_early, along_before);
  EXPECT_GT(along_late, 10.0 * along_early) << along_before << " " << along_early << " " << along_late;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(late);
  EXPECT_GT(std::abs(eigen.eigenvectors().col(2).dot(line_body)), 0.99);
  // The observed directions stay near their two-marker precision.
  EXPECT_LT(eigen.eigenvalues()[1], 0.05 * eigen.eigenvalues()[2]);
  // The hidden markers are still carried (dead-reckoned about the line for 1 s):
  // error at the gap's end below 5 cm (3.3 and 3.6 cm on this seed).
  for (int i : {2, 3}) {
    EXPECT_EQ(estimates[199].marker_source[i], MarkerSource::kPredicted);
    EXPECT_LT((estimates[199].marker_world_m[i] - sim.truth[199].marker_world_m[i]).norm(), 0.05);
  }
  // One marker: all rotation variances grow; the seen marker's position stays
  // observed (H P H^T of marker 0 stays at the marker precision).
  const Eigen::Matrix3d all_seen = rotation_block(249);
  const Eigen::Matrix3d one_late = rotation_block(349);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> one(one_late);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> seen(all_seen);
  EXPECT_GT(one.eigenvalues()[0], 10.0 * seen.eigenvalues()[2]);
  const Estimate& last = estimates[349];
  Eigen::Matrix<double, 3, 6> H;
  H << Eigen::Matrix3d::Identity(),
      -last.q_world_body.toRotationMatrix() * SkewSymmetric(sim.body.marker_body_m(0));
  const Eigen::Matrix3d marker_covariance = H * last.pose_covariance * H.transpose();
  EXPECT_LT(std::sqrt(marker_covariance.trace() / 3.0), 0.001);
  EXPECT_EQ(last.marker_source[0], MarkerSource::kMeasured);
  EXPECT_GT(std::sqrt(last.pose_covariance.topLeftCorner<3, 3>().trace() / 3.0), 0.002);
}

TEST(Ekf3dTest, GatesAnOutlierAndReportsLost) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 5;
  sim_options.duration_s = 3.0;
  sim_options.occlusions = {{{0, 1, 2, 3}, 1.5, 1.5}};
  SimulatedBody3d sim = Simulate(sim_options);
  // A reflection 5 cm off marker 2 in frame 100.
  sim.recording.SetPosition(100, 2, sim.truth[100].marker_world_m[2] + Eigen::Vector3d(0.05, 0, 0));
  std::string error;
  SpatialEkf::Options options = TestOptions();
  options.lost_timeout_s = 1.0;
  auto ekf = SpatialEkf::Create(options, sim.body, &error);
  ASSERT_NE(ekf, nullptr) << error;
  const std::vector<Estimate> estimates = RunEstimator(ekf.get(), sim);
  EXPECT_EQ(estimates[100].markers_rejected, 1);
  EXPECT_EQ(estimates[100].marker_source[2], MarkerSource::kPredicted);
  EXPECT_LT((estimates[100].marker_world_m[2] - sim.truth[100].marker_world_m[2]).norm(), 0.002);
  EXPECT_EQ(ekf->total_markers_rejected(), 1);
  EXPECT_EQ(estimates[160].status, EstimateStatus::kPredicted);
  EXPECT_EQ(estimates[280].status, EstimateStatus::kLost);
  // Position variance grows without markers.
  EXPECT_GT(estimates[280].pose_covariance(0, 0), 100.0 * estimates[140].pose_covariance(0, 0));
}

// A body tracked at rest for 1 s, then turned by 0.3 rad about z and displaced
// by 5 cm at once (a fast jerk between two frames), with its last marker hidden
// from then on, for 0.2 s. `after_jerk` may change the frames after the jerk.
// The gate rejects every seen marker; after reinit_after_rejected_ticks frames
// the pose is moved onto them (TryReanchorFewMarkers) and tracking resumes.
struct JerkRun {
  Estimate last;
  int reanchors = 0;
  Eigen::Vector3d hidden_truth;
};

JerkRun RunJerk(const RigidBody& body, const std::function<void(Frame*)>& after_jerk = nullptr) {
  std::string error;
  auto ekf = SpatialEkf::Create(TestOptions(), body, &error);
  EXPECT_NE(ekf, nullptr) << error;
  const int n = body.num_markers();
  const Eigen::Quaterniond q_after(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector3d p_after(0.05, -0.02, 0.01);
  auto frame_at = [&](int f, bool after) {
    Frame frame;
    frame.frame_index = f;
    frame.time_s = 0.01 * f;
    frame.marker_world_m.resize(n);
    for (int i = 0; i < n; ++i) {
      if (after && i == n - 1) continue;
      frame.marker_world_m[i] = after ? Eigen::Vector3d(q_after * body.marker_body_m(i) + p_after)
                                      : body.marker_body_m(i);
    }
    if (after && after_jerk) after_jerk(&frame);
    return frame;
  };
  for (int f = 0; f < 100; ++f) ekf->Update({frame_at(f, false)}, 0.01 * f);
  EXPECT_EQ(ekf->total_reanchors(), 0);
  JerkRun run;
  for (int f = 100; f < 120; ++f) run.last = ekf->Update({frame_at(f, true)}, 0.01 * f);
  run.reanchors = ekf->total_reanchors();
  run.hidden_truth = q_after * body.marker_body_m(n - 1) + p_after;
  return run;
}

TEST(Ekf3dTest, TwoRejectedMarkersReanchorThePose) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"},
                                    {Eigen::Vector3d(0.08, 0, 0), Eigen::Vector3d(-0.04, 0.06, 0),
                                     Eigen::Vector3d(-0.04, -0.05, 0.02)},
                                    &body, &error));
  const JerkRun run = RunJerk(body);
  EXPECT_GE(run.reanchors, 1);
  EXPECT_EQ(run.last.status, EstimateStatus::kTracking);
  for (int i = 0; i < 2; ++i) EXPECT_EQ(run.last.marker_source[i], MarkerSource::kMeasured);
  // The hidden marker follows: the jerk is a rotation the pair determines
  // (about z, not about the pair's line) and a translation.
  EXPECT_LT((run.last.marker_world_m[2] - run.hidden_truth).norm(), 0.01);
  // Two markers at the wrong distance (a mislabel) are not re-anchored on.
  const JerkRun mislabelled = RunJerk(body, [](Frame* frame) {
    frame->marker_world_m[1] = *frame->marker_world_m[1] + Eigen::Vector3d(0.05, 0.0, 0.0);
  });
  EXPECT_EQ(mislabelled.reanchors, 0);
}

// Three markers on one line, all rejected after the jerk: no rigid fit (its
// roll would be arbitrary), but they are re-anchored on as a line, the predicted
// roll kept; the jerk turns about z, across the line, so the line determines it.
TEST(Ekf3dTest, RejectedMarkersOnOneLineReanchorAsALine) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c", "off"},
                                    {Eigen::Vector3d(-0.1, -0.02, 0), Eigen::Vector3d(0.0, -0.02, 0),
                                     Eigen::Vector3d(0.1, -0.02, 0), Eigen::Vector3d(0, 0.06, 0)},
                                    &body, &error));
  const JerkRun run = RunJerk(body);
  EXPECT_GE(run.reanchors, 1);
  EXPECT_EQ(run.last.status, EstimateStatus::kTracking);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(run.last.marker_source[i], MarkerSource::kMeasured);
  EXPECT_LT((run.last.marker_world_m[3] - run.hidden_truth).norm(), 0.01);
}

TEST(Ekf3dTest, FitSpatialPoseNeedsThreeMarkers) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.duration_s = 0.1;
  const SimulatedBody3d sim = Simulate(sim_options);
  Frame frame = sim.recording.FrameAt(3);
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  double rms_m = 0.0;
  std::string error;
  ASSERT_TRUE(FitSpatialPose(sim.body, frame, &p, &q, &rms_m, &error)) << error;
  EXPECT_LT((p - sim.truth[3].state.position_world_m).norm(), 0.001);
  EXPECT_LT(q.angularDistance(sim.truth[3].state.q_world_body), 0.01);
  EXPECT_LT(rms_m, 0.002);
  frame.marker_world_m[0].reset();
  frame.marker_world_m[1].reset();
  EXPECT_FALSE(FitSpatialPose(sim.body, frame, &p, &q, &rms_m, &error));
  EXPECT_NE(error.find("frame 3"), std::string::npos) << error;
}

// Markers on one line: FitSpatialPose refuses them (the roll about the line is
// not determined); AlignSpatialPoseToSeenLine puts the line where it is seen
// and keeps the predicted roll about it.
TEST(Ekf3dTest, MarkersOnOneLineAlignTheLineAndKeepThePredictedRoll) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c", "off"},
                                    {{-0.2, 0.0, 0.0}, {0.05, 0.0, 0.0}, {0.2, 0.0, 0.0},
                                     {0.0, 0.25, 0.05}},
                                    &body, &error))
      << error;
  const Eigen::Quaterniond q_true(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -0.5, 1.0).normalized()));
  const Eigen::Vector3d p_true(0.4, -0.3, 1.2);
  Frame frame;
  frame.frame_index = 42;
  for (int i = 0; i < 4; ++i) frame.marker_world_m.push_back(p_true + q_true * body.marker_body_m(i));
  frame.marker_world_m[3].reset();
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  double rms_m = 0.0;
  EXPECT_FALSE(FitSpatialPose(body, frame, &p, &q, &rms_m, &error));
  EXPECT_NE(error.find("frame 42"), std::string::npos) << error;
  EXPECT_NE(error.find("collinear"), std::string::npos) << error;

  // The prediction: rolled 0.3 rad about the line (body x) and tilted off it by
  // 0.1 rad about an axis across the line (so that the smallest rotation back
  // is exactly the tilt's inverse).
  const Eigen::Quaterniond roll(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  const Eigen::Vector3d line_world = q_true * Eigen::Vector3d::UnitX();
  const Eigen::Quaterniond tilt(
      Eigen::AngleAxisd(0.1, line_world.cross(Eigen::Vector3d::UnitZ()).normalized()));
  const Eigen::Quaterniond q_predicted = tilt * q_true * roll;
  ASSERT_TRUE(AlignSpatialPoseToSeenLine(body, frame, q_predicted, &p, &q, &rms_m, &error)) << error;
  EXPECT_LT(rms_m, 1e-12);
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT((p + q * body.marker_body_m(i) - *frame.marker_world_m[i]).norm(), 1e-12) << i;
  }
  // The line direction is the true one; the roll about it is the predicted 0.3 rad.
  EXPECT_LT((q * Eigen::Vector3d::UnitX() - q_true * Eigen::Vector3d::UnitX()).norm(), 1e-12);
  const Eigen::AngleAxisd relative(q_true.inverse() * q);
  EXPECT_NEAR(relative.angle(), 0.3, 1e-9);
  EXPECT_NEAR(std::abs(relative.axis().x()), 1.0, 1e-9);
  // Two seen markers are a line too; one is not.
  frame.marker_world_m[1].reset();
  EXPECT_TRUE(AlignSpatialPoseToSeenLine(body, frame, q_predicted, &p, &q, &rms_m, &error)) << error;
  EXPECT_LT(rms_m, 1e-12);
  frame.marker_world_m[2].reset();
  EXPECT_FALSE(AlignSpatialPoseToSeenLine(body, frame, q_predicted, &p, &q, &rms_m, &error));
  EXPECT_NE(error.find("frame 42"), std::string::npos) << error;
}

TEST(RigidBodySimulator3dTest, ValidatesOptionsAndIsSeeded) {
  RigidBodySimulator3dOptions options;
  std::string error;
  SimulatedBody3d a, b, c;
  options.num_markers = 9;
  EXPECT_FALSE(SimulateRigidBody3d(options, &a, &error));
  options.num_markers = 4;
  options.occlusions = {{{4}, 0.0, 1.0}};
  EXPECT_FALSE(SimulateRigidBody3d(options, &a, &error));
  EXPECT_NE(error.find("marker 4"), std::string::npos) << error;
  options.occlusions = {{{1}, 0.5, 0.25}};
  options.duration_s = 1.0;
  ASSERT_TRUE(SimulateRigidBody3d(options, &a, &error)) << error;
  ASSERT_TRUE(SimulateRigidBody3d(options, &b, &error)) << error;
  options.seed = 2;
  ASSERT_TRUE(SimulateRigidBody3d(options, &c, &error)) << error;
  EXPECT_EQ(a.recording.num_frames(), 101);
  EXPECT_EQ(a.recording.Position(10, 0), b.recording.Position(10, 0));
  EXPECT_NE(a.recording.Position(10, 0), c.recording.Position(10, 0));
  EXPECT_TRUE(a.recording.IsSeen(49, 1));
  EXPECT_FALSE(a.recording.IsSeen(50, 1));
  EXPECT_FALSE(a.recording.IsSeen(74, 1));
  EXPECT_TRUE(a.recording.IsSeen(75, 1));
  // The truth velocity is the derivative of the truth position.
  const Eigen::Vector3d numeric =
      (a.truth[51].state.position_world_m - a.truth[49].state.position_world_m) / 0.02;
  EXPECT_LT((numeric - a.truth[50].state.velocity_world_mps).norm(), 1e-3);
  // Measurement noise about 0.5 mm per axis.
  double sq = 0.0;
  int n = 0;
  for (int f = 0; f < a.recording.num_frames(); ++f) {
    if (!a.recording.IsSeen(f, 0)) continue;
    sq += (a.recording.Position(f, 0) - a.truth[f].marker_world_m[0]).squaredNorm();
    n += 3;
  }
  EXPECT_NEAR(std::sqrt(sq / n), 0.0005, 0.0001);
}

}  // namespace
}  // namespace mocap
