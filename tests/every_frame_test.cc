// Every frame (--frames=all) against the paper's decimation (--frames=newest):
// on the seeded simulated paper cases (100 Hz capture, 10 Hz ticks), the
// window keeps a state per frame and the EKF fuses every frame. Asserted:
// the window's bookkeeping (states per tick, slides by whole ticks, estimates
// at the ticks' newest frames), the lower position error where every marker is
// seen and the lower hidden-marker error with one marker hidden, for both
// modes, and the lagged covariance of a window with states at capture rate
// against ceres::Covariance.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "paper_case_test_util.h"

#include "mocap/estimation/ekf.h"
#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/sim/truck_simulator.h"
#include "mocap/sim/truth_errors.h"

namespace mocap {
namespace {

using testing_util::HiddenMarkerRmseM;
using testing_util::PositionRmseM;
using testing_util::RunOfflineOrDie;
using testing_util::SimulatePaperCase;

std::unique_ptr<Estimator> Create(const std::string& mode, bool newest_frame_only,
                                  const RigidBody& body, int lag_ticks = 0) {
  std::string error;
  std::unique_ptr<Estimator> estimator;
  if (mode == "window") {
    UnicycleWindowSmoother::Options options;
    options.window_ticks = 20;
    options.lag_ticks = lag_ticks;
    options.newest_frame_only = newest_frame_only;
    options.max_solve_ms = 1000.0;  // accuracy, not the machine's load
    estimator = UnicycleWindowSmoother::Create(options, body, &error);
  } else {
    UnicycleEkf::Options options;
    options.lag_ticks = lag_ticks;
    options.newest_frame_only = newest_frame_only;
    estimator = UnicycleEkf::Create(options, body, &error);
  }
  CHECK(estimator != nullptr) << error;
  return estimator;
}

std::vector<Estimate> RunCase(const TruckSimulation& sim, const std::string& mode,
                              bool newest_frame_only, int lag_ticks = 0) {
  std::unique_ptr<Estimator> estimator = Create(mode, newest_frame_only, sim.body, lag_ticks);
  return RunOfflineOrDie(sim, estimator.get());
}

// The window with every frame holds the states of its last window_ticks
// ticks (ten per tick at 100 Hz / 10 Hz), with the newest frame only one per
// tick; the estimates are those of the ticks' newest frames, at the same
// times either way.
TEST(EveryFrameWindowTest, StatesAtCaptureRateSolvedPerTick) {
  const TruckSimulation sim = SimulatePaperCase(1, 3);
  UnicycleWindowSmoother::Options options;
  options.window_ticks = 20;
  options.window_solve = WindowSolve::kFull;  // every state of the window in the problem
  options.max_solve_ms = 1000.0;
  ASSERT_TRUE(options.newest_frame_only);  // the paper's decimation is the default
  std::vector<Estimate> estimates[2];
  for (int all = 0; all < 2; ++all) {
    options.newest_frame_only = all == 0;
    std::string error;
    std::unique_ptr<UnicycleWindowSmoother> window =
        UnicycleWindowSmoother::Create(options, sim.body, &error);
    ASSERT_TRUE(window) << error;
    estimates[all] = RunOfflineOrDie(sim, window.get());
    EXPECT_EQ(window->num_states(), (all == 0 ? 1 : 10) * options.window_ticks);
    EXPECT_EQ(window->last_summary().window_states, window->num_states());
  }
  ASSERT_EQ(estimates[1].size(), estimates[0].size());
  for (size_t k = 0; k < estimates[0].size(); ++k) {
    EXPECT_DOUBLE_EQ(estimates[1][k].time_s, estimates[0][k].time_s) << "tick " << k;
  }
}

class EveryFrameTest : public ::testing::TestWithParam<std::string> {};

// Where every marker is seen, the nine frames of a tick that decimation drops
// lower the error of the tick's pose; with one marker hidden (case 2: M1
// hidden for 5 s), they lower the error of the hidden marker placed from the
// pose.
TEST_P(EveryFrameTest, EveryFrameLowersTheErrorWhereMarkersAreSeen) {
  const std::string mode = GetParam();
  for (uint64_t seed : {3u, 5u}) {
    const TruckSimulation sim = SimulatePaperCase(2, seed);
    double seen_m[2], hidden_m[2];
    for (int all = 0; all < 2; ++all) {
      const std::vector<Estimate> estimates = RunCase(sim, mode, /*newest_frame_only=*/all == 0);
      int seen_count = 0, hidden_count = 0;
      seen_m[all] = PositionRmseM(sim, estimates, false, &seen_count);
      hidden_m[all] = HiddenMarkerRmseM(sim, estimates, &hidden_count);
      EXPECT_GT(seen_count, 200) << mode << " seed " << seed;
      EXPECT_EQ(hidden_count, 50) << mode << " seed " << seed;
    }
    std::printf("%s seed %llu: seen pose %.3f -> %.3f mm, hidden marker %.3f -> %.3f mm "
                "(newest -> all)\n",
                mode.c_str(), static_cast<unsigned long long>(seed), 1e3 * seen_m[0],
                1e3 * seen_m[1], 1e3 * hidden_m[0], 1e3 * hidden_m[1]);
    EXPECT_LT(seen_m[1], 0.9 * seen_m[0]) << mode << " seed " << seed;
    EXPECT_LT(hidden_m[1], 0.85 * hidden_m[0]) << mode << " seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(BothModes, EveryFrameTest, ::testing::Values("window", "ekf"),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           return info.param;
                         });

// The lagged covariance of a window whose states are at capture rate (the
// elimination runs over every state, whatever their spacing) against
// ceres::Covariance over the whole window.
TEST(EveryFrameWindowTest, LaggedCovarianceMatchesCeres) {
  const TruckSimulation sim = SimulatePaperCase(7, 5);
  std::string error;
  UnicycleWindowSmoother::Options options;
  options.window_ticks = 6;
  options.lag_ticks = 3;
  options.newest_frame_only = false;
  options.max_solve_ms = 1000.0;
  std::unique_ptr<UnicycleWindowSmoother> window =
      UnicycleWindowSmoother::Create(options, sim.body, &error);
  ASSERT_TRUE(window) << error;
  std::vector<std::vector<int>> ticks;
  std::vector<double> tick_time_s;
  ticks = GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
  std::vector<Frame> frames;
  int compared = 0;
  for (size_t k = 0; k < 140; ++k) {
    const Estimate e = UpdateOnTick(sim.markers, ticks[k], tick_time_s[k], window.get(), &frames);
    // Ticks with markers seen and through the case's first total occlusion.
    if (k % 7 != 3 || e.pending) continue;
    ASSERT_TRUE(e.covariance_valid) << "tick " << k;
    UnicycleWindowSmoother::TangentMatrix by_ceres;
    ASSERT_TRUE(window->StateCovarianceByCeres(options.lag_ticks, &by_ceres)) << "tick " << k;
    ASSERT_EQ(e.state_covariance.rows(), 5);
    EXPECT_LT((by_ceres - e.state_covariance).norm(), 1e-6 * by_ceres.norm()) << "tick " << k;
    ++compared;
  }
  EXPECT_GE(compared, 15);
}

}  // namespace
}  // namespace mocap
