#include "mocap/model/state_model.h"

#include <utility>

#include "mocap/core/math.h"

namespace mocap {

bool InitialUncertainty::IsValid(std::string* error) const {
  return CheckAllPositive(
      {
          {"init_position_stddev_m", position_m},
          {"init_rotation_stddev_rad", rotation_rad},
          {"init_velocity_stddev_mps", velocity_mps},
          {"init_angular_velocity_stddev_radps", angular_velocity_radps},
      },
      "", error);
}

}  // namespace mocap
