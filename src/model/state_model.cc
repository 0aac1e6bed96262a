#include "mocap/model/state_model.h"

#include <utility>

#include "mocap/core/math.h"

namespace mocap {

bool InitialUncertainty::IsValid(std::string* error) const {
  const std::pair<const char*, double> stddevs[] = {
      {"init_position_stddev_m", position_m},
      {"init_rotation_stddev_rad", rotation_rad},
      {"init_velocity_stddev_mps", velocity_mps},
      {"init_angular_velocity_stddev_radps", angular_velocity_radps},
  };
  for (const auto& [name, value] : stddevs) {
    if (!Positive(value)) {
      *error = std::string(name) + " must be > 0, got " + std::to_string(value);
      return false;
    }
  }
  return true;
}

}  // namespace mocap
