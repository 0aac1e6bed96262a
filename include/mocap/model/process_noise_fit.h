// Fits the truck model's white process-noise intensities (TruckModelOptions:
// speed, lateral and yaw-rate noise) on a calibration drive, as the actuator
// model is fitted there (actuator_fit.h), never on the drives the estimators
// are evaluated on.
//
// The noise is what the model does not explain: from the marker pose of a tick
// the fitted model dead-reckons the pose over a horizon, and the error against
// the marker pose at its end is what the covariance of that prediction must
// describe. For intensities q = (q_speed, q_lateral, q_yaw_rate) the predicted
// covariance is the filter's (tangent_linearization.h: P <- F P F^T + Q per
// tick, from P = 0), linear in the q^2:
//   P(q) = q_speed^2 A_speed + q_lateral^2 A_lateral + q_yaw_rate^2 A_yaw_rate
//          + F_h R F_h^T + R,
// R one marker pose fit's noise (from the marker noise and the layout), at the
// start carried to the end by the dead-reckoning's F_h (a start yaw error grows
// into a lateral one) and at the end. The fit is the Gaussian maximum likelihood over every (start,
// horizon): min sum log det P + e^T P^-1 e, so that the dead-reckoning NEES is
// about 3 on average over the horizons. The truth's model error is not white
// (the actuator error is a slowly varying bias): no white intensity matches
// every horizon, and the fit is a compromise over the horizons given.
#pragma once

#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct ProcessNoiseFitOptions {
  double tick_rate_hz = 10.0;  // the estimators' ticks (the fit's steps)
  // Dead-reckoning horizons, s: a tick with markers seen up to the paper's
  // longest occlusion (15 s).
  std::vector<double> horizons_s = {0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0};
  double start_spacing_s = 0.5;  // between the starts of the dead-reckonings
  double marker_noise_stddev_m = 0.001;  // of the marker pose fits (R)
  int min_samples = 30;
  // false: no fit; the result holds the model's own intensities and their
  // per-horizon NEES (to see how a given noise describes the drive).
  bool fit = true;
  bool IsValid(std::string* error) const;
};

struct ProcessNoiseFitResult {
  double speed_noise_m_per_sqrt_s = 0.0;
  double lateral_noise_m_per_sqrt_s = 0.0;
  double yaw_rate_noise_rad_per_sqrt_s = 0.0;
  int samples = 0;
  // Per horizon at the fitted intensities: samples and mean NEES (3 dof).
  std::vector<int> horizon_samples;
  std::vector<double> horizon_mean_nees;
};

// body_recording: only the body's markers, with controls; model: the truck
// model with its fitted actuator (its noise fields are ignored).
bool FitTruckProcessNoise(const Recording& body_recording, const RigidBody& body,
                          const TruckModelOptions& model, const ProcessNoiseFitOptions& options,
                          ProcessNoiseFitResult* result, std::string* error);

}  // namespace mocap
