// Fixed-lag output (--lag_ticks) of both modes: the window's lagged state and
// the EKF's fixed-lag Rauch-Tung-Striebel smoother. On the seeded simulated
// paper cases: the output rule (pending, then one estimate per tick, then the
// flush), accuracy where markers are hidden, the lagged covariance (against
// ceres::Covariance for the window, below the filter's for the EKF), and the
// same for a spatial body.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "paper_case_test_util.h"

#include "mocap/estimation/ekf.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/sim/rigid_body_simulator_3d.h"
#include "mocap/sim/truck_simulator.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

using testing_util::PositionRmseM;
using testing_util::RunOfflineOrDie;
using testing_util::SimulatePaperCase;

std::unique_ptr<Estimator> Create(const std::string& mode, int lag_ticks, const RigidBody& body) {
  std::string error;
  std::unique_ptr<Estimator> estimator;
  if (mode == "window") {
    UnicycleWindowSmoother::Options options;
    options.window_ticks = 30;
    options.lag_ticks = lag_ticks;
    options.max_solve_ms = 1000.0;  // accuracy, not the machine's load
    estimator = UnicycleWindowSmoother::Create(options, body, &error);
  } else {
    UnicycleEkf::Options options;
    options.lag_ticks = lag_ticks;
    estimator = UnicycleEkf::Create(options, body, &error);
  }
  CHECK(estimator != nullptr) << error;
  return estimator;
}

std::vector<Estimate> RunCase(const TruckSimulation& sim, const std::string& mode, int lag_ticks) {
  std::unique_ptr<Estimator> estimator = Create(mode, lag_ticks, sim.body);
  return RunOfflineOrDie(sim, estimator.get());
}

class LaggedEstimatesTest : public ::testing::TestWithParam<std::string> {};

// The output rule: the first L ticks pending, then one estimate per tick of
// the tick L back, the last L from Flush with fewer newer ticks; the times are
// the ticks' own.
TEST_P(LaggedEstimatesTest, OneEstimatePerTickAtItsTime) {
  const std::string mode = GetParam();
  const TruckSimulation sim = SimulatePaperCase(6, 3);
  constexpr int kLag = 5;
  std::unique_ptr<Estimator> newest = Create(mode, 0, sim.body);
  std::unique_ptr<Estimator> lagged = Create(mode, kLag, sim.body);
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
  std::vector<Estimate> newest_estimates, lagged_estimates;
  std::vector<Frame> frames;
  for (size_t k = 0; k < ticks.size(); ++k) {
    newest_estimates.push_back(UpdateOnTick(sim.markers, ticks[k], tick_time_s[k], newest.get(), &frames));
    const Estimate e = UpdateOnTick(sim.markers, ticks[k], tick_time_s[k], lagged.get(), &frames);
    EXPECT_EQ(e.pending, static_cast<int>(k) < kLag) << "tick " << k;
    if (e.pending) continue;
    EXPECT_EQ(e.lag_ticks, kLag);
    lagged_estimates.push_back(e);
  }
  EXPECT_TRUE(newest->Flush().empty());
  const std::vector<Estimate> flushed = lagged->Flush();
  ASSERT_EQ(flushed.size(), static_cast<size_t>(kLag));
  for (int i = 0; i < kLag; ++i) EXPECT_EQ(flushed[i].lag_ticks, kLag - 1 - i);
  lagged_estimates.insert(lagged_estimates.end(), flushed.begin(), flushed.end());
  ASSERT_EQ(lagged_estimates.size(), newest_estimates.size());
  for (size_t k = 0; k < newest_estimates.size(); ++k) {
    EXPECT_DOUBLE_EQ(lagged_estimates[k].time_s, newest_estimates[k].time_s) << "tick " << k;
    EXPECT_EQ(lagged_estimates[k].marker_world_m.size(), 3u);
  }
  // The newest tick has nothing newer: its estimate is the filter's.
  EXPECT_NEAR(lagged_estimates.back().position_world_m.x(), newest_estimates.back().position_world_m.x(), 1e-9);
  // RunOffline gives the same.
  const std::vector<Estimate> offline = RunCase(sim, mode, kLag);
  ASSERT_EQ(offline.size(), lagged_estimates.size());
  for (size_t k = 0; k < offline.size(); ++k) {
    EXPECT_NEAR(offline[k].position_world_m.x(), lagged_estimates[k].position_world_m.x(), 1e-12) << k;
  }
}

// Where every marker is hidden for 2 s (case 7: three such gaps), an estimate
// smoothed with the next 1 or 2 s sees the end of the gap: its error is far
// below the newest estimate's (dead reckoning). Where markers are seen it
// loses nothing.
TEST_P(LaggedEstimatesTest, LaggedEstimatesAreMoreAccurateWhereMarkersAreHidden) {
  const std::string mode = GetParam();
  for (uint64_t seed : {3u, 5u}) {
    const TruckSimulation sim = SimulatePaperCase(7, seed);
    double hidden_m[3], seen_m[3];
    const int lags[3] = {0, 10, 20};
    for (int l = 0; l < 3; ++l) {
      const std::vector<Estimate> estimates = RunCase(sim, mode, lags[l]);
      int hidden_count = 0, seen_count = 0;
      hidden_m[l] = PositionRmseM(sim, estimates, true, &hidden_count);
      seen_m[l] = PositionRmseM(sim, estimates, false, &seen_count);
      EXPECT_EQ(hidden_count, 60) << mode << " seed " << seed;
      EXPECT_GT(seen_count, 200);
    }
    std::printf("%s seed %d hidden RMSE lag 0/10/20: %.1f / %.1f / %.1f mm; seen %.2f / %.2f / %.2f mm\n",
                mode.c_str(), static_cast<int>(seed), 1e3 * hidden_m[0], 1e3 * hidden_m[1], 1e3 * hidden_m[2],
                1e3 * seen_m[0], 1e3 * seen_m[1], 1e3 * seen_m[2]);
    EXPECT_LT(hidden_m[1], 0.65 * hidden_m[0]) << mode << " seed " << seed;
    EXPECT_LT(hidden_m[2], 0.65 * hidden_m[0]) << mode << " seed " << seed;
    // (Lag 20 is not always better than lag 10: the unicycle's bridge over the
    // whole gap can miss a turn by more than dead reckoning over its first
    // half does; seed 5 shows it, in both modes alike.)
    EXPECT_LT(seen_m[1], 1.05 * seen_m[0]) << mode << " seed " << seed;
    EXPECT_LT(seen_m[2], 1.05 * seen_m[0]) << mode << " seed " << seed;
  }
}

// A smoothed covariance is no larger than the filtered one (P_s = P_f +
// C (P_s' - P_p') C^T with P_s' <= P_p'), and much smaller inside a gap.
TEST_P(LaggedEstimatesTest, LaggedCovarianceIsBelowTheNewestOne) {
  const std::string mode = GetParam();
  const TruckSimulation sim = SimulatePaperCase(7, 3);
  const std::vector<Estimate> newest = RunCase(sim, mode, 0);
  const std::vector<Estimate> lagged = RunCase(sim, mode, 20);
  ASSERT_EQ(newest.size(), lagged.size());
  int checked = 0;
  double newest_gap = 0.0, lagged_gap = 0.0;
  for (size_t k = 0; k < newest.size(); ++k) {
    if (!newest[k].covariance_valid) continue;
    ASSERT_TRUE(lagged[k].covariance_valid) << "tick " << k;
    const double p_newest = newest[k].pose_covariance.block<2, 2>(0, 0).trace();
    const double p_lagged = lagged[k].pose_covariance.block<2, 2>(0, 0).trace();
    EXPECT_LE(p_lagged, p_newest * (1.0 + 1e-6) + 1e-12) << mode << " tick " << k;
    if (k >= 110 && k < 120) {  // inside the first 2 s gap (ticks 100..119)
      newest_gap += p_newest;
      lagged_gap += p_lagged;
    }
    ++checked;
  }
  EXPECT_GT(checked, 300);
  EXPECT_LT(lagged_gap, 0.25 * newest_gap) << mode;
}

INSTANTIATE_TEST_SUITE_P(BothModes, LaggedEstimatesTest, ::testing::Values("window", "ekf"),
                         [](const ::testing::TestParamInfo<std::string>& info) { return info.param; });

// The window's lagged covariance is the marginal of that state in the
// window's system: the forward-backward block elimination equals
// ceres::Covariance over the problem (the whole window when solved in full;
// the active part and the prior that summarizes the stored ticks when
// incremental), markers seen and hidden.
TEST(LaggedWindowTest, LaggedCovarianceMatchesCeres) {
  const TruckSimulation sim = SimulatePaperCase(7, 5);
  for (WindowSolve solve : {WindowSolve::kFull, WindowSolve::kIncremental}) {
    SCOPED_TRACE(ToString(solve));
    UnicycleWindowSmoother::Options options;
    options.window_solve = solve;
    options.window_ticks = 25;
    options.lag_ticks = 8;
    options.max_solve_ms = 1000.0;
    std::string error;
    std::unique_ptr<UnicycleWindowSmoother> window =
        UnicycleWindowSmoother::Create(options, sim.body, &error);
    ASSERT_TRUE(window) << error;
    std::vector<double> tick_time_s;
    const std::vector<std::vector<int>> ticks =
        GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
    std::vector<Frame> frames;
    int compared = 0;
    for (int k = 0; k < 140; ++k) {
      const Estimate e = UpdateOnTick(sim.markers, ticks[k], tick_time_s[k], window.get(), &frames);
      if (k % 7 != 3 || e.pending) continue;
      ASSERT_TRUE(e.covariance_valid) << "tick " << k;
      UnicycleWindowSmoother::TangentMatrix by_ceres;
      ASSERT_TRUE(window->StateCovarianceByCeres(options.lag_ticks, &by_ceres)) << "tick " << k;
      const Eigen::Matrix3d ceres_pose = by_ceres.block(0, 0, 3, 3);
      EXPECT_LT((ceres_pose - e.pose_covariance).norm(), 1e-6 * ceres_pose.norm())
          << "tick " << k << "\n" << ceres_pose << "\n" << e.pose_covariance;
      ASSERT_EQ(e.state_covariance.rows(), 5);
      EXPECT_LT((by_ceres - e.state_covariance).norm(), 1e-6 * by_ceres.norm()) << "tick " << k;
      ++compared;
    }
    EXPECT_GE(compared, 15);
  }
}

// The same output rule and gain for a spatial body (one model traits class,
// one window, one EKF): two of four markers hidden for 0.4 s.
TEST(LaggedSpatialTest, LaggedEstimatesFillHiddenMarkersBetter) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 11;
  sim_options.num_markers = 4;
  sim_options.duration_s = 3.0;
  sim_options.occlusions = {{{1, 2, 3}, 1.0, 0.4}, {{2, 3}, 2.0, 0.4}};
  SimulatedBody3d sim;
  std::string error;
  ASSERT_TRUE(SimulateRigidBody3d(sim_options, &sim, &error)) << error;
  for (const std::string mode : {"window", "ekf"}) {
    double rmse_m[2];
    for (int l = 0; l < 2; ++l) {
      const int lag = l == 0 ? 0 : 15;
      std::unique_ptr<Estimator> estimator;
      if (mode == "window") {
        SpatialWindowSmoother::Options options;
        options.lag_ticks = lag;
        options.max_solve_ms = 1000.0;
        estimator = SpatialWindowSmoother::Create(options, sim.body, &error);
      } else {
        SpatialEkf::Options options;
        options.lag_ticks = lag;
        estimator = SpatialEkf::Create(options, sim.body, &error);
      }
      ASSERT_TRUE(estimator) << error;
      OfflineRunOptions run;
      run.rate_hz = 0.0;  // one tick per frame
      std::vector<Estimate> estimates;
      ASSERT_TRUE(RunOffline(sim.recording, run, estimator.get(), &estimates, &error)) << error;
      ASSERT_EQ(estimates.size(), static_cast<size_t>(sim.recording.num_frames()));
      double sq = 0.0;
      int count = 0;
      for (int f = 0; f < sim.recording.num_frames(); ++f) {
        EXPECT_DOUBLE_EQ(estimates[f].time_s, sim.recording.time_s(f));
        for (int i = 0; i < sim.body.num_markers(); ++i) {
          if (sim.recording.IsSeen(f, i)) continue;
          sq += (estimates[f].marker_world_m[i] - sim.truth[f].marker_world_m[i]).squaredNorm();
          ++count;
        }
      }
      ASSERT_GT(count, 100);
      rmse_m[l] = std::sqrt(sq / count);
    }
    std::printf("%s spatial hidden-marker RMSE lag 0 / 15 frames: %.2f / %.2f mm\n", mode.c_str(),
                1e3 * rmse_m[0], 1e3 * rmse_m[1]);
    EXPECT_LT(rmse_m[1], 0.8 * rmse_m[0]) << mode;
  }
}

TEST(LaggedOptionsTest, LagOutOfRangeIsRefused) {
  const TruckSimulation sim = SimulatePaperCase(1, 3);
  std::string error;
  UnicycleWindowSmoother::Options window;
  window.window_ticks = 10;
  window.lag_ticks = 10;
  EXPECT_EQ(UnicycleWindowSmoother::Create(window, sim.body, &error), nullptr);
  EXPECT_NE(error.find("lag_ticks must be in [0, window_ticks - 1] = [0, 9], got 10"), std::string::npos) << error;
  window.lag_ticks = -1;
  EXPECT_EQ(UnicycleWindowSmoother::Create(window, sim.body, &error), nullptr);
  UnicycleEkf::Options ekf;
  ekf.lag_ticks = -2;
  EXPECT_EQ(UnicycleEkf::Create(ekf, sim.body, &error), nullptr);
  EXPECT_NE(error.find("lag_ticks must be in [0, 1000], got -2"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
