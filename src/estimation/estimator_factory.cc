#include "mocap/estimation/estimator_factory.h"

#include <cmath>

#include <glog/logging.h>

namespace mocap {

bool EstimatorConfig::IsValid(std::string* error) const {
  if (!std::isfinite(rate_hz) || rate_hz < 0.0) {
    *error = "rate_hz must be >= 0 (0 = every frame), got " + std::to_string(rate_hz);
    return false;
  }
  if (!std::isfinite(marker_noise_stddev_m) || marker_noise_stddev_m <= 0.0) {
    *error = "marker noise must be > 0 m, got " + std::to_string(marker_noise_stddev_m);
    return false;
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
      options.marker_noise_stddev_m = config.marker_noise_stddev_m;
      return Ekf3dEstimator::Create(options, body, error);
    }
    if (config.mode == "window") {
      WindowSmoother3dOptions options = config.window_3d;
      options.model = config.model_3d;
      options.marker_noise_stddev_m = config.marker_noise_stddev_m;
      return WindowSmoother3d::Create(options, body, error);
    }
  }
  if (config.mode == "ekf") {
    EkfOptions options = config.ekf;
    options.model = config.model;
    options.marker_noise_stddev_m = config.marker_noise_stddev_m;
    return EkfEstimator::Create(options, body, error);
  }
  if (config.mode == "window") {
    WindowSmootherOptions options = config.window;
    options.model = config.model;
    options.marker_noise_stddev_m = config.marker_noise_stddev_m;
    return WindowSmoother::Create(options, body, error);
  }
  *error = "unknown mode '" + config.mode + "' (expected ekf or window)";
  return nullptr;
}

}  // namespace mocap
