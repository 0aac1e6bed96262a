// The options of one estimator of one model: the options the mode shares
// across models (EkfOptions, WindowOptions, BatchOptions), started from the
// model's defaults of that mode, plus the model's own (Model::Options).
// One template for every mode: EkfEstimatorOptions, WindowSmootherOptions
// and BatchSmootherOptions are its instances.
#pragma once

#include <string>

namespace mocap {

// Defaults(): the mode's shared options for the model.
template <class SharedOptions, class Model, SharedOptions (*Defaults)()>
struct ModelEstimatorOptions : SharedOptions {
  ModelEstimatorOptions() : SharedOptions(Defaults()) {}
  using ModelOptions = typename Model::Options;
  ModelOptions model;
  bool IsValid(std::string* error) const {
    return SharedOptions::IsValid(error) && model.IsValid(error);
  }
};

// The defaults of a mode whose shared options do not depend on the model.
template <class SharedOptions>
SharedOptions DefaultConstructedOptions() {
  return SharedOptions();
}

}  // namespace mocap
