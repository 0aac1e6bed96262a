// The incremental window (WindowSolve::kIncremental, --window_solve=incremental):
// the newest active_ticks ticks in the Ceres problem, the window's older ticks
// stored outside it and summarized by the marginalization prior, a full
// re-solve while the newest pose is not settled or when markers come back.
// Asserted against the full window of the same length on seeded simulated
// drives: the same accuracy (within 2% plus a tenth of a millimetre), no
// re-solve while every marker is seen, the whole window through a long
// occlusion, the problem back to the active part a few ticks after it.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "paper_case_test_util.h"

#include "mocap/estimation/window_smoother.h"
#include "mocap/eval/paper_cases.h"
#include "mocap/sim/rigid_body_simulator_3d.h"

namespace mocap {
namespace {

const TruckActuatorModel& Actuator() {
  static const TruckActuatorModel actuator = [] {
    TruckActuatorModel model;
    std::string error;
    CHECK(FitPaperActuatorModel(PaperCaseOptions(), &model, &error)) << error;
    return model;
  }();
  return actuator;
}

WindowSmootherOptions<TruckModel> TruckOptions(int window_ticks, WindowSolve solve) {
  WindowSmootherOptions<TruckModel> options;
  options.model.actuator = Actuator();
  options.max_solve_ms = 1000.0;  // accuracy, not the machine's load
  options.window_ticks = window_ticks;
  options.window_solve = solve;
  options.active_ticks = 10;
  return options;
}

// Per tick: the estimate, and the window's summary after it.
struct WindowRun {
  std::vector<Estimate> estimates;
  std::vector<WindowTickSummary> summaries;
  int resolves = 0;
  int final_states = 0;
};

WindowRun RunTruck(const TruckSimulation& sim, const WindowSmootherOptions<TruckModel>& options) {
  std::string error;
  std::unique_ptr<TruckWindowSmoother> window = TruckWindowSmoother::Create(options, sim.body, &error);
  CHECK(window != nullptr) << error;
  WindowRun run;
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks =
      GroupFramesIntoTicks(sim.markers, OfflineRunOptions().rate_hz, &tick_time_s);
  std::vector<Frame> frames;
  for (size_t k = 0; k < ticks.size(); ++k) {
    run.estimates.push_back(UpdateOnTick(sim.markers, ticks[k], tick_time_s[k], window.get(), &frames));
    run.summaries.push_back(window->last_summary());
  }
  for (Estimate& e : window->Flush()) run.estimates.push_back(e);
  run.resolves = window->total_full_resolves();
  run.final_states = window->num_states();
  return run;
}

double PositionRmseM(const TruckSimulation& sim, const std::vector<Estimate>& estimates) {
  double sq = 0.0;
  int count = 0;
  testing_util::ForEachScoredEstimate(sim, estimates, [&](const Estimate& e, int f) {
    sq += std::pow(e.position_world_m.x() - sim.T_world_body[f].x_m, 2) +
          std::pow(e.position_world_m.y() - sim.T_world_body[f].y_m, 2);
    ++count;
  });
  CHECK_GT(count, 0);
  return std::sqrt(sq / count);
}

TEST(IncrementalWindowTest, OptionsAreChecked) {
  WindowOptions options;
  options.window_solve = WindowSolve::kIncremental;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.active_ticks = 1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("active_ticks must be >= 2, got 1"), std::string::npos) << error;
  // The active part: active_ticks, grown to hold the lagged state, at most
  // the window (20 ticks).
  options.active_ticks = 21;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  EXPECT_EQ(options.ActiveTicks(), 20);
  options.active_ticks = 10;
  EXPECT_EQ(options.ActiveTicks(), 10);
  options.lag_ticks = 10;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  EXPECT_EQ(options.ActiveTicks(), 11);
  options.lag_ticks = 19;
  EXPECT_EQ(options.ActiveTicks(), 20);
  options.lag_ticks = 9;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  EXPECT_EQ(options.ActiveTicks(), 10);
  options.use_prior = false;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("use_prior"), std::string::npos) << error;
  options.use_prior = true;
  options.resolve_step_m = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  // A full window ignores the active part.
  options = WindowOptions();
  options.active_ticks = 100;
  EXPECT_TRUE(options.IsValid(&error)) << error;

  WindowSolve solve = WindowSolve::kFull;
  EXPECT_TRUE(ParseWindowSolve("incremental", &solve, &error));
  EXPECT_EQ(solve, WindowSolve::kIncremental);
  EXPECT_STREQ(ToString(solve), "incremental");
  EXPECT_FALSE(ParseWindowSolve("partial", &solve, &error));
  EXPECT_EQ(error, "unknown window solve 'partial' (expected full or incremental)");
  EXPECT_EQ(solve, WindowSolve::kIncremental);  // left as it was
  // The robust loss's names, from the same table-driven parse.
  for (RobustLossType type : {RobustLossType::kHuber, RobustLossType::kCauchy}) {
    RobustLossType parsed = type == RobustLossType::kHuber ? RobustLossType::kCauchy : RobustLossType::kHuber;
    EXPECT_TRUE(ParseRobustLossType(ToString(type), &parsed, &error));
    EXPECT_EQ(parsed, type);
  }
  RobustLossType loss = RobustLossType::kCauchy;
  EXPECT_FALSE(ParseRobustLossType("tukey", &loss, &error));
  EXPECT_EQ(error, "unknown robust loss 'tukey' (expected huber or cauchy)");
  EXPECT_EQ(loss, RobustLossType::kCauchy);
}

TEST(IncrementalWindowTest, MarkersSeenTheProblemHoldsTheActivePartAndTracksAsTheFullWindow) {
  const TruckSimulation sim = testing_util::SimulatePaperCase(1, 3);  // every marker seen
  const WindowRun full = RunTruck(sim, TruckOptions(50, WindowSolve::kFull));
  const WindowRun incremental = RunTruck(sim, TruckOptions(50, WindowSolve::kIncremental));
  ASSERT_EQ(full.estimates.size(), incremental.estimates.size());
  EXPECT_EQ(full.final_states, 50);
  EXPECT_EQ(incremental.final_states, 10);
  EXPECT_EQ(incremental.summaries.back().window_states, 10);
  EXPECT_EQ(incremental.summaries.back().stored_states, 40);
  EXPECT_EQ(full.summaries.back().stored_states, 0);
  // Nothing to re-solve for: the summary's linearisation stays good.
  EXPECT_EQ(incremental.resolves, 0);
  EXPECT_EQ(full.resolves, 0);
  const double full_m = PositionRmseM(sim, full.estimates);
  const double incremental_m = PositionRmseM(sim, incremental.estimates);
  std::printf("markers seen: full %.4f mm, incremental %.4f mm\n", 1e3 * full_m, 1e3 * incremental_m);
  EXPECT_LT(incremental_m, 1.02 * full_m + 1e-4);
  double largest_m = 0.0;
  for (size_t k = 0; k < full.estimates.size(); ++k) {
    if (!HasPose(full.estimates[k].status)) continue;
    largest_m = std::max(largest_m, (full.estimates[k].position_world_m -
                                     incremental.estimates[k].position_world_m).norm());
  }
  EXPECT_LT(largest_m, 5e-4) << "the largest per-tick difference";
}

TEST(IncrementalWindowTest, ALongOcclusionIsSolvedOverTheWholeWindow) {
  // Case 4: all three markers hidden for 15 s, longer than the active part
  // (1 s); a window of 200 ticks (20 s) holds the occlusion.
  for (uint64_t seed : {1u, 2u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const TruckSimulation sim = testing_util::SimulatePaperCase(4, seed);
    const WindowRun full = RunTruck(sim, TruckOptions(200, WindowSolve::kFull));
    const WindowRun incremental = RunTruck(sim, TruckOptions(200, WindowSolve::kIncremental));
    const int ticks = static_cast<int>(incremental.summaries.size());
    // The occlusion: the ticks without a marker used.
    int first_hidden = -1, first_back = -1;
    for (int k = 1; k < ticks; ++k) {
      const bool tracking = incremental.estimates[k].status == EstimateStatus::kTracking;
      if (first_hidden < 0 && !tracking) first_hidden = k;
      if (first_hidden >= 0 && first_back < 0 && tracking) first_back = k;
    }
    ASSERT_GT(first_hidden, 50);
    ASSERT_GT(first_back, first_hidden + 140);
    auto whole = [&](int k) { return incremental.summaries[k].full_resolve; };
    // Settled before: the active part only, the rest stored.
    for (int k = 30; k < first_hidden; ++k) {
      EXPECT_FALSE(whole(k)) << k;
      EXPECT_EQ(incremental.summaries[k].window_states, 10) << k;
    }
    // Unsettled (the prediction's spread above 3 marker sigmas within a few
    // ticks of dead reckoning): the whole window at every tick, as the full
    // window; and at the tick the markers come back.
    for (int k = first_hidden + 5; k <= first_back; ++k) {
      EXPECT_TRUE(whole(k)) << k;
      EXPECT_GT(incremental.summaries[k].window_states, 100) << k;
    }
    // Back to the active part once the solve converged and the pose settled,
    // spread over ticks.
    int back_to_active = -1;
    for (int k = first_back + 1; k < ticks; ++k) {
      if (incremental.summaries[k].window_states == 10) {
        back_to_active = k;
        break;
      }
    }
    ASSERT_GT(back_to_active, first_back);
    // The window shrinks by at most shrink_ticks_per_tick = 10 ticks per tick
    // (net of the one that enters): 19 ticks to come down from 200 to 10,
    // after at most 5 to converge.
    EXPECT_LE(back_to_active - first_back, 5 + 19 + 1);
    for (int k = first_back + 1; k <= back_to_active; ++k) {
      EXPECT_LE(incremental.summaries[k - 1].window_states - incremental.summaries[k].window_states, 10) << k;
    }
    EXPECT_GT(incremental.summaries[back_to_active].stored_states, 100);
    EXPECT_LT(incremental.resolves, first_back - first_hidden + 15);
    const double full_m = PositionRmseM(sim, full.estimates);
    const double incremental_m = PositionRmseM(sim, incremental.estimates);
    std::printf("case 4 seed %d: full %.3f mm, incremental %.3f mm, %d whole-window ticks of %d\n",
                static_cast<int>(seed), 1e3 * full_m, 1e3 * incremental_m, incremental.resolves, ticks);
    EXPECT_LT(incremental_m, 1.02 * full_m + 1e-4);
  }
}

TEST(IncrementalWindowTest, LaggedEstimatesComeFromTheActivePart) {
  const TruckSimulation sim = testing_util::SimulatePaperCase(2, 3);  // one marker hidden 5 s
  WindowSmootherOptions<TruckModel> full_options = TruckOptions(30, WindowSolve::kFull);
  WindowSmootherOptions<TruckModel> incremental_options = TruckOptions(30, WindowSolve::kIncremental);
  full_options.lag_ticks = incremental_options.lag_ticks = 5;
  const WindowRun full = RunTruck(sim, full_options);
  const WindowRun incremental = RunTruck(sim, incremental_options);
  ASSERT_EQ(full.estimates.size(), incremental.estimates.size());
  for (size_t k = 0; k < full.estimates.size(); ++k) {
    ASSERT_EQ(full.estimates[k].time_s, incremental.estimates[k].time_s) << k;
    ASSERT_EQ(full.estimates[k].lag_ticks, incremental.estimates[k].lag_ticks) << k;
  }
  EXPECT_GE(incremental.resolves, 1);  // the hidden marker back after 5 s
  const double full_m = PositionRmseM(sim, full.estimates);
  const double incremental_m = PositionRmseM(sim, incremental.estimates);
  std::printf("case 2 lag 5: full %.4f mm, incremental %.4f mm\n", 1e3 * full_m, 1e3 * incremental_m);
  EXPECT_LT(incremental_m, 1.02 * full_m + 1e-4);
}

TEST(IncrementalWindowTest, SpatialBodyTracksAsTheFullWindow) {
  RigidBodySimulator3dOptions sim_options;
  sim_options.seed = 7;
  sim_options.num_markers = 4;
  sim_options.duration_s = 6.0;
  // Every marker hidden for 0.5 s (50 frames, longer than the active part of
  // 10 frames), then two of them for 0.5 s.
  sim_options.occlusions = {{{0, 1, 2, 3}, 2.0, 0.5}, {{1, 2}, 4.0, 0.5}};
  SimulatedBody3d sim;
  std::string error;
  ASSERT_TRUE(SimulateRigidBody3d(sim_options, &sim, &error)) << error;
  // Frames 30..199: every marker seen, before the first occlusion.
  int whole_while_seen = 0;
  auto run = [&](WindowSolve solve, int* resolves, int* states) {
    WindowSmootherOptions<ConstantVelocity3dModel> options;
    options.marker_noise_stddev_m = sim_options.marker_noise_stddev_m;
    options.max_solve_ms = 1000.0;
    options.window_ticks = 100;
    options.window_solve = solve;
    options.active_ticks = 10;
    std::unique_ptr<SpatialWindowSmoother> window =
        SpatialWindowSmoother::Create(options, sim.body, &error);
    CHECK(window != nullptr) << error;
    double sq = 0.0;
    int count = 0;
    for (int f = 0; f < sim.recording.num_frames(); ++f) {
      const Estimate e = window->Update({sim.recording.FrameAt(f)}, sim.recording.time_s(f));
      if (f >= 30 && f < 200 && window->last_summary().full_resolve) ++whole_while_seen;
      if (!HasPose(e.status)) continue;
      for (int i = 0; i < sim.body.num_markers(); ++i) {
        if (sim.recording.IsSeen(f, i)) continue;
        sq += (e.marker_world_m[i] - sim.truth[f].marker_world_m[i]).squaredNorm();
        ++count;
      }
    }
    *resolves = window->total_full_resolves();
    *states = window->num_states();
    CHECK_GT(count, 0);
    return std::sqrt(sq / count);
  };
  int full_resolves = 0, incremental_resolves = 0, full_states = 0, incremental_states = 0;
  const double full_m = run(WindowSolve::kFull, &full_resolves, &full_states);
  const double incremental_m = run(WindowSolve::kIncremental, &incremental_resolves, &incremental_states);
  std::printf("cv3d hidden markers: full %.3f mm, incremental %.3f mm, %d whole-window ticks\n",
              1e3 * full_m, 1e3 * incremental_m, incremental_resolves);
  EXPECT_EQ(full_resolves, 0);
  EXPECT_EQ(full_states, 100);
  EXPECT_EQ(incremental_states, 10);
  // Whole-window ticks while markers are hidden (100 of the 600 frames; two
  // seen markers leave the rotation about their line to the motion model),
  // none where all four are seen and the pose settled (per frame, before the
  // first occlusion).
  EXPECT_GE(incremental_resolves, 50);
  EXPECT_LE(incremental_resolves, 150);
  EXPECT_EQ(whole_while_seen, 0);
  EXPECT_LT(incremental_m, 1.02 * full_m + 1e-4);
}

}  // namespace
}  // namespace mocap
