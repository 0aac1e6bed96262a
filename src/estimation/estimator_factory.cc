#include "mocap/estimation/estimator_factory.h"

#include <cmath>

#include <glog/logging.h>

#include "mocap/core/math.h"

namespace mocap {
namespace {

template <class Model>
std::unique_ptr<Estimator> CreateWindow(const EstimatorConfig& config, const WindowOptions& shared,
                                        const typename Model::Options& model,
                                        const RigidBody& body, std::string* error) {
  WindowSmootherOptions<Model> options;
  static_cast<WindowOptions&>(options) = shared;
  options.model = model;
  options.marker_noise_stddev_m = config.marker_noise_stddev_m;
  options.lost_timeout_s = config.lost_timeout_s;
  return WindowSmoother<Model>::Create(options, body, error);
}

// The options every EKF shares, copied from the configuration.
template <typename EkfOptionsT>
void SetSharedEkfOptions(const EstimatorConfig& config, EkfOptionsT* options) {
  options->marker_noise_stddev_m = config.marker_noise_stddev_m;
  options->lost_timeout_s = config.lost_timeout_s;
  if (config.gate_chi2) options->gate_chi2 = *config.gate_chi2;
}

}  // namespace

bool EstimatorConfig::IsValid(std::string* error) const {
  if (mode != "ekf" && mode != "window") {
    *error = "unknown mode '" + mode + "' (expected ekf or window)";
    return false;
  }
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
    if (mode == "window") {
      *error = "gate_chi2 is the EKF's chi-square gate; the window rejects markers by "
               "outlier_gate_m and its robust loss (use --mode=ekf, or leave gate_chi2 unset)";
      return false;
    }
    if (!Positive(*gate_chi2)) {
      *error = "gate_chi2 must be > 0, got " + std::to_string(*gate_chi2);
      return false;
    }
  }
  return spatial ? model_3d.IsValid(error) : model.IsValid(error);
}

std::unique_ptr<Estimator> CreateEstimator(const EstimatorConfig& config, const RigidBody& body,
                                           std::string* error) {
  CHECK(error != nullptr);
  if (!config.IsValid(error)) return nullptr;
  if (config.spatial) {
    if (config.mode == "ekf") {
      Ekf3dOptions options = config.ekf_3d;
      options.model = config.model_3d;
      SetSharedEkfOptions(config, &options);
      return Ekf3dEstimator::Create(options, body, error);
    }
    return CreateWindow<ConstantVelocity3dModel>(config, config.window_3d, config.model_3d, body,
                                                 error);
  }
  if (config.mode == "ekf") {
    EkfOptions options = config.ekf;
    options.model = config.model;
    SetSharedEkfOptions(config, &options);
    return EkfEstimator::Create(options, body, error);
  }
  if (config.model.kind == ProcessModelKind::kTruck) {
    return CreateWindow<TruckModel>(config, config.window, config.model.truck, body, error);
  }
  return CreateWindow<UnicycleModel>(config, config.window, config.model.unicycle, body, error);
}

}  // namespace mocap
