// Builds an estimator from a configuration: the one place where --mode is
// switched on.
#pragma once

#include <memory>
#include <string>

#include "mocap/estimation/ekf.h"
#include "mocap/estimation/ekf_3d.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/estimation/window_smoother_3d.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct EstimatorConfig {
  std::string mode = "ekf";  // "ekf" (the paper's baseline) or "window"
  PlanarModelOptions model;  // truck | unicycle and their noise; copied into each mode's options
  double rate_hz = 10.0;     // tick rate; 0 = every frame
  double marker_noise_stddev_m = 0.001;
  EkfOptions ekf;            // ekf.model and ekf.marker_noise_stddev_m are overwritten from above
  WindowSmootherOptions window;  // likewise window.model and window.marker_noise_stddev_m
  // --model=constant_velocity_3d: the spatial estimators (the planar `model` is then unused).
  bool spatial = false;
  ConstantVelocity3dOptions model_3d;
  Ekf3dOptions ekf_3d;                // model and marker_noise_stddev_m overwritten from above
  WindowSmoother3dOptions window_3d;  // likewise

  bool IsValid(std::string* error) const;
};

// nullptr with *error for an unknown mode or invalid options.
std::unique_ptr<Estimator> CreateEstimator(const EstimatorConfig& config, const RigidBody& body,
                                           std::string* error);

}  // namespace mocap
