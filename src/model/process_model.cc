#include "mocap/model/process_model.h"

#include <utility>

#include "mocap/core/math.h"

#include <cmath>

namespace mocap {
namespace {

bool CheckNonNegative(double value, const char* name, std::string* error) {
  if (!std::isfinite(value) || value < 0.0) {
    *error = std::string(name) + " must be finite and >= 0, got " + std::to_string(value);
    return false;
  }
  return true;
}

}  // namespace

const char* ToString(ProcessModelKind kind) {
  switch (kind) {
    case ProcessModelKind::kTruck: return "truck";
    case ProcessModelKind::kUnicycle: return "unicycle";
  }
  return "unknown";
}

bool ParseProcessModelKind(const std::string& text, ProcessModelKind* kind, std::string* error) {
  if (text == "truck") {
    *kind = ProcessModelKind::kTruck;
  } else if (text == "unicycle") {
    *kind = ProcessModelKind::kUnicycle;
  } else {
    *error = "unknown model '" + text + "' (expected truck or unicycle)";
    return false;
  }
  return true;
}

bool TruckModelOptions::IsValid(std::string* error) const {
  if (!std::isfinite(actuator.throttle_gain_mps_per_unit) ||
      !std::isfinite(actuator.throttle_offset_mps) ||
      !std::isfinite(actuator.steering_gain_radps_per_unit) ||
      !std::isfinite(actuator.steering_offset_radps)) {
    *error = "truck actuator model: h, m, k, n must be finite";
    return false;
  }
  if (actuator.throttle_delay_ticks < 0 || actuator.steering_delay_ticks < 0) {
    *error = "truck actuator model: delays must be >= 0 ticks";
    return false;
  }
  if (!(delay_tick_rate_hz > 0.0) || !std::isfinite(delay_tick_rate_hz)) {
    *error = "truck model: delay_tick_rate_hz must be > 0";
    return false;
  }
  const bool positive = CheckAllPositive(
      {
          {"throttle_gain_stddev", actuator_prior.throttle_gain_stddev},
          {"throttle_offset_stddev_mps", actuator_prior.throttle_offset_stddev_mps},
          {"steering_gain_stddev", actuator_prior.steering_gain_stddev},
          {"steering_offset_stddev_radps", actuator_prior.steering_offset_stddev_radps},
      },
      "truck actuator prior: ", error);
  if (!positive) return false;
  const ActuatorPriorOptions& p = actuator_prior;
  if (!CheckNonNegative(p.throttle_gain_random_walk_per_sqrt_s,
                        "truck actuator prior: throttle_gain_random_walk_per_sqrt_s", error) ||
      !CheckNonNegative(p.throttle_offset_random_walk_mps_per_sqrt_s,
                        "truck actuator prior: throttle_offset_random_walk_mps_per_sqrt_s", error) ||
      !CheckNonNegative(p.steering_gain_random_walk_per_sqrt_s,
                        "truck actuator prior: steering_gain_random_walk_per_sqrt_s", error) ||
      !CheckNonNegative(p.steering_offset_random_walk_radps_per_sqrt_s,
                        "truck actuator prior: steering_offset_random_walk_radps_per_sqrt_s", error)) {
    return false;
  }
  return CheckNonNegative(speed_noise_m_per_sqrt_s, "truck speed_noise_m_per_sqrt_s", error) &&
         CheckNonNegative(yaw_rate_noise_rad_per_sqrt_s, "truck yaw_rate_noise_rad_per_sqrt_s",
                          error) &&
         CheckNonNegative(lateral_noise_m_per_sqrt_s, "truck lateral_noise_m_per_sqrt_s", error);
}

bool UnicycleModelOptions::IsValid(std::string* error) const {
  return CheckNonNegative(linear_acceleration_noise_mps2_sqrt_s,
                          "unicycle linear_acceleration_noise_mps2_sqrt_s", error) &&
         CheckNonNegative(angular_acceleration_noise_radps2_sqrt_s,
                          "unicycle angular_acceleration_noise_radps2_sqrt_s", error) &&
         CheckNonNegative(lateral_noise_m_per_sqrt_s, "unicycle lateral_noise_m_per_sqrt_s", error);
}

bool PlanarModelOptions::IsValid(std::string* error) const {
  return kind == ProcessModelKind::kTruck ? truck.IsValid(error) : unicycle.IsValid(error);
}

}  // namespace mocap
