// Fits the paper's linear actuator models v = h u_throttle(t - d_t) + m and
// w = k u_steering(t - d_s) + n by least squares from a recording with controls,
// as the paper did once on data: speed and yaw rate come from the marker track
// (planar pose fit at every tick, differenced between consecutive ticks) and are
// regressed on the delayed commands in effect over each tick interval.
#pragma once

#include <map>
#include <string>

#include "mocap/core/recording.h"
#include "mocap/model/control_history.h"
#include "mocap/model/planar_kinematics.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct ActuatorFitOptions {
  // Rate at which the track is differenced (the paper's 10 Hz ticks); the delays
  // are counted in these ticks.
  double tick_rate_hz = 10.0;
  int throttle_delay_ticks = 4;
  int steering_delay_ticks = 2;
  // Minimum number of usable tick intervals (both ends with >= 2 markers seen).
  int min_samples = 20;
  // Minimum spread of each command over the samples, in command units; below it
  // the gain is not observable and the fit fails with an error.
  double min_command_spread = 1.0;
  // When a command does not vary (a circle drive), fit its gain as 0 and the
  // offset as the mean rate instead of failing (valid for that command only).
  bool allow_constant_command = false;
};

struct ActuatorFitResult {
  TruckActuatorModel model;
  int samples = 0;
  double speed_rms_mps = 0.0;     // RMS residual of the speed fit
  double yaw_rate_rms_radps = 0.0;  // RMS residual of the yaw-rate fit
  bool throttle_gain_observable = true;  // false: constant throttle, h fixed at 0
  bool steering_gain_observable = true;  // false: constant steering, k fixed at 0
};

// The marker track at the ticks, which the actuator fit and the process-noise
// fit (process_noise_fit.h) difference: the planar pose fit (FitPlanarPose) of
// the frame closest to each tick of tick_rate_hz (within a quarter tick), by
// tick index k counted from the first frame's time (t_k = t_0 + k / rate), and
// the recording's controls. Ticks whose frame has no pose fit are left out.
struct TickPoseTrack {
  std::map<long, PlanarPose> poses;
  ControlHistory controls;
};
TickPoseTrack FitTickPoses(const Recording& body_recording, const RigidBody& body, double tick_rate_hz);

// body_recording: only the body's markers, in the body's label order, with
// controls. False with *error when it has no controls, too few usable ticks or
// too little command variation.
bool FitTruckActuatorModel(const Recording& body_recording, const RigidBody& body,
                           const ActuatorFitOptions& options, ActuatorFitResult* result,
                           std::string* error);

}  // namespace mocap
