// The window's random walk of its persistent blocks (layout, actuator model):
// with it the information the marginalization prior holds on them stays
// bounded over a long run; without it it grows with the run.
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mocap/estimation/offline_run.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/model/actuator_fit.h"
#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

constexpr uint64_t kSeed = 31;

struct InformationTrace {
  std::vector<double> time_s;
  std::vector<double> layout_trace;    // trace of the prior's layout block
  std::vector<double> actuator_trace;  // trace of the prior's (h, m, k, n) block, each scaled by
                                       // its prior variance (unitless)
};

// Runs the window over the drive, sampling the prior's information every 10 s.
InformationTrace Run(const TruckSimulation& sim, const TruckActuatorModel& actuator,
                     bool random_walk) {
  TruckWindowSmoother::Options options;
  options.model.actuator = actuator;
  options.max_solve_ms = 1000.0;  // bounded by the iterations, not by the machine's load
  if (!random_walk) {
    options.layout_random_walk_m_per_sqrt_s = 0.0;
    ActuatorPriorOptions& p = options.model.actuator_prior;
    p.throttle_gain_random_walk_per_sqrt_s = 0.0;
    p.throttle_offset_random_walk_mps_per_sqrt_s = 0.0;
    p.steering_gain_random_walk_per_sqrt_s = 0.0;
    p.steering_offset_random_walk_radps_per_sqrt_s = 0.0;
  }
  std::string error;
  std::unique_ptr<TruckWindowSmoother> window = TruckWindowSmoother::Create(options, sim.body, &error);
  EXPECT_TRUE(window != nullptr) << error;
  InformationTrace trace;
  if (window == nullptr) return trace;
  const Eigen::Vector4d prior_stddev = TruckModel::ParamsPriorStddev(options.model);
  std::vector<double> tick_time_s;
  const std::vector<std::vector<int>> ticks = GroupFramesIntoTicks(sim.markers, 10.0, &tick_time_s);
  std::vector<Frame> frames;
  const int layout_size = 3 * sim.body.num_markers();
  for (size_t t = 0; t < ticks.size(); ++t) {
    UpdateOnTick(sim.markers, ticks[t], tick_time_s[t], window.get(), &frames);
    if (t % 100 != 99) continue;
    const Eigen::MatrixXd& information = window->prior_global_information();
    EXPECT_EQ(information.rows(), layout_size + 4);
    if (information.rows() != layout_size + 4) return trace;
    trace.time_s.push_back(tick_time_s[t]);
    trace.layout_trace.push_back(information.topLeftCorner(layout_size, layout_size).trace());
    double actuator = 0.0;
    for (int i = 0; i < 4; ++i) {
      actuator += information(layout_size + i, layout_size + i) * prior_stddev[i] * prior_stddev[i];
    }
    trace.actuator_trace.push_back(actuator);
  }
  return trace;
}

TEST(WindowRandomWalkTest, PersistentBlockInformationBoundedOnlyWithTheWalk) {
  std::string error;
  TruckSimulation calibration;
  ASSERT_TRUE(SimulateCalibrationDrive(kSeed + 100, 60.0, &calibration, &error)) << error;
  ActuatorFitResult fit;
  ASSERT_TRUE(FitTruckActuatorModel(calibration.markers, calibration.body, ActuatorFitOptions(),
                                    &fit, &error))
      << error;
  TruckSimulatorOptions sim_options;
  sim_options.seed = kSeed;
  sim_options.path = DrivePath::kFigureEight;  // every actuator parameter is excited
  sim_options.duration_s = 400.0;
  TruckSimulation sim;
  ASSERT_TRUE(SimulateTruck(sim_options, &sim, &error)) << error;

  const InformationTrace with_walk = Run(sim, fit.model, true);
  const InformationTrace without = Run(sim, fit.model, false);
  ASSERT_EQ(with_walk.time_s.size(), without.time_s.size());
  ASSERT_GE(with_walk.time_s.size(), 30u);
  // Samples at about 100 s and 400 s.
  const size_t early = 9, late = with_walk.time_s.size() - 1;
  ASSERT_GT(with_walk.time_s[late] - with_walk.time_s[early], 250.0);
  for (size_t i = 0; i < with_walk.time_s.size(); ++i) {
    std::printf("t %5.0f s  layout info %.3g / %.3g  actuator info %.3g / %.3g (walk / none)\n",
                with_walk.time_s[i], with_walk.layout_trace[i], without.layout_trace[i],
                with_walk.actuator_trace[i], without.actuator_trace[i]);
  }
  // Without the walk the information keeps growing (about linearly with time).
  EXPECT_GT(without.actuator_trace[late], 2.5 * without.actuator_trace[early]);
  EXPECT_GT(without.layout_trace[late], 2.5 * without.layout_trace[early]);
  // With it, it has settled: the last 300 s add less than 10%.
  EXPECT_LT(with_walk.actuator_trace[late], 1.1 * with_walk.actuator_trace[early]);
  EXPECT_LT(with_walk.layout_trace[late], 1.1 * with_walk.layout_trace[early]);
  EXPECT_LT(with_walk.actuator_trace[late], without.actuator_trace[late]);
}

}  // namespace
}  // namespace mocap
