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
InformationTrace RunWindow(const TruckSimulation& sim, const TruckActuatorModel& actuator,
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
  const int layout_size = TruckWindowSmoother::kMarkerDim * sim.body.num_markers();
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

  const InformationTrace with_walk = RunWindow(sim, fit.model, true);
  const InformationTrace without = RunWindow(sim, fit.model, false);
  ASSERT_EQ(with_walk.time_s.size(), without.time_s.size());
  ASSERT_GE(with_walk.time_s.size(), 30u);
  // Means over 100..200 s and over the last 100 s.
  auto mean = [](const std::vector<double>& v, size_t begin, size_t end) {
    double sum = 0.0;
    for (size_t i = begin; i < end; ++i) sum += v[i];
    return sum / (end - begin);
  };
  const size_t n = with_walk.time_s.size();
  ASSERT_GT(with_walk.time_s[n - 10] - with_walk.time_s[10], 150.0);
  for (size_t i = 0; i < with_walk.time_s.size(); ++i) {
    std::printf("t %5.0f s  layout info %.3g / %.3g  actuator info %.3g / %.3g (walk / none)\n",
                with_walk.time_s[i], with_walk.layout_trace[i], without.layout_trace[i],
                with_walk.actuator_trace[i], without.actuator_trace[i]);
  }
  // Without the walk the information keeps growing (about linearly with time).
  EXPECT_GT(mean(without.actuator_trace, n - 10, n), 1.8 * mean(without.actuator_trace, 10, 20));
  EXPECT_GT(mean(without.layout_trace, n - 10, n), 1.8 * mean(without.layout_trace, 10, 20));
  // With it, it has settled: less than 20% more over the last 200 s.
  EXPECT_LT(mean(with_walk.actuator_trace, n - 10, n), 1.2 * mean(with_walk.actuator_trace, 10, 20));
  EXPECT_LT(mean(with_walk.layout_trace, n - 10, n), 1.2 * mean(with_walk.layout_trace, 10, 20));
  EXPECT_LT(with_walk.actuator_trace[n - 1], 0.1 * without.actuator_trace[n - 1]);
}

TEST(WindowRandomWalkTest, NegativeIntensitiesAreRefused) {
  std::string error;
  TruckWindowSmoother::Options options;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.layout_random_walk_m_per_sqrt_s = -1e-5;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("layout_random_walk_m_per_sqrt_s"), std::string::npos) << error;
  options = TruckWindowSmoother::Options();
  options.model.actuator_prior.steering_offset_random_walk_radps_per_sqrt_s = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("steering_offset_random_walk_radps_per_sqrt_s"), std::string::npos) << error;
  options = TruckWindowSmoother::Options();
  options.model.actuator_prior.throttle_gain_random_walk_per_sqrt_s = 0.0;  // off: allowed
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

}  // namespace
}  // namespace mocap
