#include "mocap/model/actuator_fit.h"

#include <cmath>

#include <gtest/gtest.h>

#include "mocap/sim/truck_simulator.h"

namespace mocap {
namespace {

TEST(ActuatorFitTest, FitsTheLinearModelsOnACalibrationDrive) {
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateCalibrationDrive(100, 120.0, &sim, &error)) << error;
  ActuatorFitResult fit;
  ASSERT_TRUE(FitTruckActuatorModel(sim.markers, sim.body, ActuatorFitOptions(), &fit, &error)) << error;
  EXPECT_GT(fit.samples, 1000);
  // The truth: 0.03 m/s per count above the dead band, saturating, with lag; the
  // fit is an approximation near that slope, zero speed near the neutral 71-72.
  EXPECT_NEAR(fit.model.throttle_gain_mps_per_unit, 0.03, 0.008);
  EXPECT_NEAR(-fit.model.throttle_offset_mps / fit.model.throttle_gain_mps_per_unit, 72.0, 3.0);
  // Steering: higher counts turn right (negative yaw rate), straight near 70.
  EXPECT_LT(fit.model.steering_gain_radps_per_unit, -0.005);
  EXPECT_NEAR(-fit.model.steering_offset_radps / fit.model.steering_gain_radps_per_unit, 70.0, 2.0);
  EXPECT_LT(fit.speed_rms_mps, 0.05);
  EXPECT_LT(fit.yaw_rate_rms_radps, 0.15);
  EXPECT_EQ(fit.model.throttle_delay_ticks, 4);
  EXPECT_EQ(fit.model.steering_delay_ticks, 2);
}

TEST(ActuatorFitTest, ConstantCommandsAreAnErrorUnlessAllowed) {
  TruckSimulatorOptions options;  // circle: constant commands
  options.duration_s = 20.0;
  TruckSimulation sim;
  std::string error;
  ASSERT_TRUE(SimulateTruck(options, &sim, &error)) << error;
  ActuatorFitResult fit;
  ActuatorFitOptions fit_options;
  EXPECT_FALSE(FitTruckActuatorModel(sim.markers, sim.body, fit_options, &fit, &error));
  EXPECT_NE(error.find("not observable"), std::string::npos) << error;
  fit_options.allow_constant_command = true;
  ASSERT_TRUE(FitTruckActuatorModel(sim.markers, sim.body, fit_options, &fit, &error)) << error;
  EXPECT_FALSE(fit.throttle_gain_observable);
  EXPECT_EQ(fit.model.throttle_gain_mps_per_unit, 0.0);
  // The circle's steady speed 0.03 * (79 - 72) = 0.21 m/s.
  EXPECT_NEAR(fit.model.throttle_offset_mps, 0.21, 0.005);
}

TEST(ActuatorFitTest, NeedsControls) {
  Recording recording({"truck:M1", "truck:M2", "truck:M3"}, 100.0);
  recording.AddFrame(0.0);
  ActuatorFitResult fit;
  std::string error;
  EXPECT_FALSE(FitTruckActuatorModel(recording, SimulatedTruckBody(), ActuatorFitOptions(), &fit, &error));
  EXPECT_NE(error.find("no u_throttle,u_steering"), std::string::npos) << error;
}

}  // namespace
}  // namespace mocap
