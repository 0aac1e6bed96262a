// Checks every estimator of a state model makes of the body and the model's
// parameters before it starts (one definition for the EKF and the window).
#pragma once

#include <string>

#include <Eigen/Core>

#include "mocap/model/rigid_body.h"

namespace mocap {

// False with *error (prefixed by `who`) when the body has fewer markers than the
// model's pose fit needs, when two of its markers coincide in the layout, or
// when the model's persistent parameters (the truck's actuator model) are all
// zero (not fitted).
template <class Model>
bool CheckBodyAndModel(const std::string& who, const RigidBody& body,
                       const typename Model::Options& model, std::string* error) {
  if (body.num_markers() < Model::kMinMarkersForFit) {
    *error = who + " (" + Model::kName + ") needs a body with at least " +
             std::to_string(Model::kMinMarkersForFit) + " markers, got " +
             std::to_string(body.num_markers());
    return false;
  }
  for (int i = 0; i < body.num_markers(); ++i) {
    for (int j = i + 1; j < body.num_markers(); ++j) {
      if ((body.marker_body_m(i) - body.marker_body_m(j))
              .template head<Model::kMarkerDim>()
              .norm() < 1e-6) {
        *error = who + ": markers '" + body.labels()[i] + "' and '" + body.labels()[j] +
                 "' coincide in the body layout";
        return false;
      }
    }
  }
  if constexpr (Model::kParamSize > 0) {
    Eigen::Matrix<double, Model::kParamSize, 1> params;
    Model::InitialParams(model, params.data());
    if (params.isZero(0.0)) {
      *error = who + ": the " + Model::kName +
               " model needs its parameters (all zero: fit the actuator models first)";
      return false;
    }
  }
  return true;
}

}  // namespace mocap
