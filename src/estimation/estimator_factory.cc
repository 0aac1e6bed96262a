#include "mocap/estimation/estimator_factory.h"

#include <cmath>
#include <type_traits>

#include <glog/logging.h>

#include "mocap/core/math.h"

namespace mocap {
namespace {

// One estimator of one model: its own options from the mode's shared ones, the
// model's, and the options that apply to every mode and model.
template <class EstimatorT, class SharedOptions>
std::unique_ptr<Estimator> CreateWith(const EstimatorConfig& config, const SharedOptions& shared,
                                      const typename EstimatorT::Options::ModelOptions& model,
                                      const RigidBody& body, std::string* error) {
  typename EstimatorT::Options options;
  static_cast<SharedOptions&>(options) = shared;
  options.model = model;
  options.marker_noise_stddev_m = config.marker_noise_stddev_m;
  options.lost_timeout_s = config.lost_timeout_s;
  options.lag_ticks = config.lag_ticks;
  if (config.newest_frame_only) options.newest_frame_only = *config.newest_frame_only;
  if (config.gate_chi2) {
    options.gate_chi2 = *config.gate_chi2;
    if constexpr (std::is_same_v<SharedOptions, WindowOptions>) options.use_gate = true;
  }
  return EstimatorT::Create(options, body, error);
}

template <class Model>
std::unique_ptr<Estimator> CreateFor(const EstimatorConfig& config, const EkfOptions& ekf,
                                     const WindowOptions& window,
                                     const typename Model::Options& model, const RigidBody& body,
                                     std::string* error) {
  if (config.mode == "ekf") return CreateWith<EkfEstimator<Model>>(config, ekf, model, body, error);
  return CreateWith<WindowSmoother<Model>>(config, window, model, body, error);
}

// "a, b, c or d".
std::string JoinNames(const std::vector<std::string>& names) {
  std::string text;
  for (size_t i = 0; i < names.size(); ++i) {
    if (i > 0) text += i + 1 == names.size() ? " or " : ", ";
    text += names[i];
  }
  return text;
}

}  // namespace

const std::vector<std::string>& ModelNames() {
  static const std::vector<std::string> names = {
      ToString(ProcessModelKind::kTruck), ToString(ProcessModelKind::kUnicycle),
      ConstantVelocity3dModel::kName, ConstantAcceleration3dModel::kName};
  return names;
}

bool SetModelByName(const std::string& name, EstimatorConfig* config, std::string* error) {
  CHECK(config != nullptr && error != nullptr);
  if (name == ConstantVelocity3dModel::kName || name == ConstantAcceleration3dModel::kName) {
    config->spatial = true;
    config->spatial_model = name == ConstantVelocity3dModel::kName
                                ? SpatialModelKind::kConstantVelocity
                                : SpatialModelKind::kConstantAcceleration;
    return true;
  }
  std::string ignored;
  if (ParseProcessModelKind(name, &config->model.kind, &ignored)) {
    config->spatial = false;
    return true;
  }
  *error = "unknown model '" + name + "' (expected " + JoinNames(ModelNames()) + ")";
  return false;
}

std::string ModelName(const EstimatorConfig& config) {
  if (!config.spatial) return ToString(config.model.kind);
  return config.spatial_model == SpatialModelKind::kConstantAcceleration
             ? ConstantAcceleration3dModel::kName
             : ConstantVelocity3dModel::kName;
}

bool ParseFramesOption(const std::string& text, bool* newest_frame_only, std::string* error) {
  if (text != "all" && text != "newest") {
    *error = "expected all or newest";
    return false;
  }
  *newest_frame_only = text == "newest";
  return true;
}

void SetProcessNoiseLevelEnabled(bool enabled, EstimatorConfig* config) {
  config->ekf.process_noise_level.enabled = enabled;
  config->ekf_3d.process_noise_level.enabled = enabled;
  config->window.process_noise_level.enabled = enabled;
  config->window_3d.process_noise_level.enabled = enabled;
}

bool EstimatorConfig::IsValid(std::string* error) const {
  if (mode != "ekf" && mode != "window" && mode != "batch") {
    *error = "unknown mode '" + mode + "' (expected ekf, window or batch)";
    return false;
  }
  if (mode == "batch" && !batch.IsValid(error)) return false;
  if (!std::isfinite(rate_hz) || rate_hz < 0.0) {
    *error = "rate_hz must be >= 0 (0 = every frame), got " + std::to_string(rate_hz);
    return false;
  }
  if (!Positive(marker_noise_stddev_m)) {
    *error = "marker noise must be > 0 m, got " + std::to_string(marker_noise_stddev_m);
    return false;
  }
  if (!Positive(lost_timeout_s)) {
    *error = "lost_timeout_s must be > 0 s, got " + std::to_string(lost_timeout_s);
    return false;
  }
  if (gate_chi2) {
    if (!Positive(*gate_chi2)) {
      *error = "gate_chi2 must be > 0, got " + std::to_string(*gate_chi2);
      return false;
    }
  }
  if (!spatial) return model.IsValid(error);
  return spatial_model == SpatialModelKind::kConstantAcceleration ? model_ca_3d.IsValid(error)
                                                                  : model_3d.IsValid(error);
}

std::unique_ptr<Estimator> CreateEstimator(const EstimatorConfig& config, const RigidBody& body,
                                           std::string* error) {
  CHECK(error != nullptr);
  if (!config.IsValid(error)) return nullptr;
  if (config.mode == "batch") {
    *error = "mode batch solves the whole capture at once (SmoothBatch), not tick by tick";
    return nullptr;
  }
  if (config.spatial && config.spatial_model == SpatialModelKind::kConstantAcceleration) {
    return CreateFor<ConstantAcceleration3dModel>(config, config.ekf_3d, config.window_3d,
                                                  config.model_ca_3d, body, error);
  }
  if (config.spatial) {
    return CreateFor<ConstantVelocity3dModel>(config, config.ekf_3d, config.window_3d,
                                              config.model_3d, body, error);
  }
  if (config.model.kind == ProcessModelKind::kTruck) {
    return CreateFor<TruckModel>(config, config.ekf, config.window, config.model.truck, body,
                                 error);
  }
  return CreateFor<UnicycleModel>(config, config.ekf, config.window, config.model.unicycle, body,
                                  error);
}

}  // namespace mocap
