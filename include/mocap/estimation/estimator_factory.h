// Builds an estimator from a configuration: the one place where --mode and
// --model are switched on.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mocap/estimation/batch_smoother.h"
#include "mocap/estimation/ekf.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/window_smoother.h"
#include "mocap/model/constant_acceleration_3d.h"
#include "mocap/model/constant_velocity_3d.h"
#include "mocap/model/process_model.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

// The spatial models (--model=constant_velocity_3d | constant_acceleration_3d).
enum class SpatialModelKind { kConstantVelocity, kConstantAcceleration };

struct EstimatorConfig {
  // "ekf" (the paper's baseline), "window", or "batch" (offline, the whole
  // capture as one problem: SmoothBatch of batch_smoother.h, not a per-tick
  // Estimator; CreateEstimator refuses it).
  std::string mode = "ekf";
  PlanarModelOptions model;  // truck | unicycle and their noise
  double rate_hz = 10.0;     // tick rate; 0 = every frame

  // Options that apply to every mode and model; CreateEstimator copies them
  // into each estimator's own options (the fields of the same name there are
  // overwritten).
  double marker_noise_stddev_m = 0.001;
  // No marker used for longer than this: status lost, s.
  double lost_timeout_s = 5.0;
  // The per-marker chi-square gate of both modes (2 dof planar, 3 dof
  // spatial; the window's is WindowOptions::use_gate, and a value here turns
  // it on); unset: each estimator's default (the 0.999 quantile of its dof).
  std::optional<double> gate_chi2;
  // Fixed-lag output, ticks (estimator.h): the window's lagged state, the
  // EKF's fixed-lag Rauch-Tung-Striebel smoother. 0: the newest state.
  int lag_ticks = 0;
  // The frames of a tick used (--frames=newest|all): true, the newest only
  // (the paper's decimation); false, every frame. Unset: each estimator's
  // default (the newest, except for the spatial EKF: every frame).
  std::optional<bool> newest_frame_only;

  EkfOptions ekf = DefaultEkfOptions<TruckModel>();  // planar models
  WindowOptions window = DefaultWindowOptions<TruckModel>();  // planar models
  // A spatial model (--model=constant_velocity_3d or constant_acceleration_3d,
  // spatial_model): the spatial estimators (the planar `model` is then
  // unused). Both spatial models share the options ekf_3d and window_3d.
  bool spatial = false;
  SpatialModelKind spatial_model = SpatialModelKind::kConstantVelocity;
  ConstantVelocity3dOptions model_3d;
  ConstantAcceleration3dOptions model_ca_3d;
  EkfOptions ekf_3d = DefaultEkfOptions<ConstantVelocity3dModel>();
  WindowOptions window_3d = DefaultWindowOptions<ConstantVelocity3dModel>();
  // --mode=batch, every model (its marker_noise_stddev_m is overwritten as above).
  BatchOptions batch;

  bool IsValid(std::string* error) const;
};

// --adapt_process_noise: the process noise's level fitted online on each
// estimator's own dead reckoning (dead_reckoning_level.h), for both modes and
// every model (ekf, window, ekf_3d, window_3d).
void SetProcessNoiseLevelEnabled(bool enabled, EstimatorConfig* config);

// The --model names, in help order: truck, unicycle, constant_velocity_3d,
// constant_acceleration_3d.
const std::vector<std::string>& ModelNames();
// Sets config's model (spatial, spatial_model, model.kind) from a --model
// name; false with *error (naming the accepted ones) for another.
bool SetModelByName(const std::string& name, EstimatorConfig* config, std::string* error);
// The --model name of config's model.
std::string ModelName(const EstimatorConfig& config);

// The --frames value: "newest" (*newest_frame_only true) or "all" (false);
// anything else false with *error.
bool ParseFramesOption(const std::string& text, bool* newest_frame_only, std::string* error);

// nullptr with *error for an unknown mode or invalid options.
std::unique_ptr<Estimator> CreateEstimator(const EstimatorConfig& config, const RigidBody& body,
                                           std::string* error);

}  // namespace mocap
